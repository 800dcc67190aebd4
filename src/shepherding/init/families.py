"""Instance families beyond the paper's: obstacle layouts, grouped sheep starts and a goal at a bearing
(docs/instances.md, docs/model.md#instance-families).

``Scenario.instance`` (an :class:`InstanceParams`) picks one family per part of the start. Its defaults are the
paper's instances, drawn exactly as before, so every existing run is unchanged. Every generator here is a pure
function of the run's init generator, the counts, its own parameters and the arena; :func:`start_positions` and
:func:`obstacle_layout` are what ``simulate.initial_state`` calls, in the paper's order (sheep, dogs, obstacles).

Field map (``instance.<field>``):

=================  ==========================================================================================
field              meaning
=================  ==========================================================================================
``obstacles``      layout: ``uniform`` (the paper's), ``clustered`` or ``wall``
``clusters``       clustered: number of cluster centres, uniform over the field
``cluster_radius`` clustered: radius of the disc around its centre in which each obstacle lies
``wall_y``         wall: y of the horizontal wall (+y points south, towards the paper's goal)
``wall_spacing``   wall: distance between neighbouring wall points, at x = spacing (i + 1/2)
``gaps``           wall: number of gaps in the wall
``gap_width``      wall: the least clear width of each gap (see :func:`clear_width`)
``start``          sheep start: ``pattern`` (the paper's P1-P6 / cells) or ``groups``
``groups``         groups: number of groups; sheep i joins group i mod groups
``group_distance`` groups: distance of the group centres from the sheep box centre
``group_radius``   groups: radius of the disc around its centre in which each sheep starts
``goal``           goal: ``arena`` (``arena.goal_x/goal_y``, the paper's (25, 50)) or ``bearing``
``goal_bearing``   bearing: degrees from south (+y) towards east (+x), seen from the sheep box centre
``goal_distance``  bearing: distance of the goal centre from the sheep box centre
=================  ==========================================================================================
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shepherding.init.obstacles import obstacle_positions
from shepherding.init.patterns import sheep_positions
from shepherding.params import COORD, ArenaParams, _choice, _num, _range_text, _Validated

OBSTACLE_LAYOUTS = ("uniform", "clustered", "wall")
STARTS = ("pattern", "groups")
GOALS = ("arena", "bearing")
# Guards ceil()/floor() against 50/0.1 = 499.99999...
_EPS = 1e-9


@dataclass(frozen=True)
class InstanceParams(_Validated):
    """Which family each part of a run's start comes from (docs/instances.md); the defaults are the paper's.

    Fields (``instance.<field>``): ``obstacles`` the layout (``uniform``: the paper's, from ``Scenario.density``;
    ``clustered``: the same count in ``clusters`` discs of radius ``cluster_radius``; ``wall``: a wall at
    y = ``wall_y`` of points ``wall_spacing`` apart with ``gaps`` gaps each at least ``gap_width`` clear, plus the
    density's uniform obstacles); ``start`` the sheep start (``pattern``: ``Scenario.pattern``; ``groups``:
    ``groups`` discs of radius ``group_radius`` on a circle of radius ``group_distance`` around the sheep box
    centre); ``goal`` the goal (``arena``: ``arena.goal_x/goal_y``; ``bearing``: ``goal_distance`` from the
    sheep box centre at ``goal_bearing`` degrees from south towards east, written into the arena's goal fields).
    """

    _prefix = "instance."
    obstacles: str = _choice("uniform", OBSTACLE_LAYOUTS, "obstacle layout: uniform (the paper's), clustered, wall")
    clusters: int = _num(4, lo=1, hi=100_000, doc="clustered: number of cluster centres")
    cluster_radius: float = _num(4.0, doc="clustered: radius of each cluster's disc")
    wall_y: float = _num(37.0, **COORD, doc="wall: y of the wall, within the field [0, L]")
    # A floor on the spacing keeps the wall's point count finite (at most L / 0.001).
    wall_spacing: float = _num(1.0, lo=0.001, doc="wall: distance between neighbouring wall points")
    gaps: int = _num(1, lo=1, hi=100_000, doc="wall: number of gaps")
    gap_width: float = _num(10.0, lo_open=True, doc="wall: least clear width of a gap (>= 2 sheep.avoidance_range)")
    start: str = _choice("pattern", STARTS, "sheep start: pattern (the paper's P1-P6 / cells) or groups")
    groups: int = _num(2, lo=1, hi=100_000, doc="groups: number of sheep groups")
    group_distance: float = _num(10.0, doc="groups: distance of the group centres from the sheep box centre")
    group_radius: float = _num(2.5, doc="groups: radius of each group's disc")
    goal: str = _choice("arena", GOALS, "goal: arena (arena.goal_x/goal_y) or bearing")
    goal_bearing: float = _num(0.0, lo=-360.0, hi=360.0, doc="bearing: degrees from south (+y) towards east (+x)")
    goal_distance: float = _num(25.0, doc="bearing: distance of the goal from the sheep box centre")

    @property
    def is_default(self) -> bool:
        return self == InstanceParams()


# --- the wall's geometry (a function of the parameters only) ------------------------------------------------


def wall_slots(size: float, spacing: float) -> int:
    """Points of a gapless wall across a field of side ``size``: x = spacing (i + 1/2), i = 0..floor(L/spacing)-1."""
    return int(math.floor(size / spacing + _EPS))


def gap_run(gap_width: float, spacing: float, obstacle_radius: float) -> int:
    """Consecutive wall points one gap removes: the fewest (at least 1) whose :func:`clear_width` is ``gap_width``
    or more."""
    return max(1, int(math.ceil((gap_width + 2.0 * obstacle_radius) / spacing - 1.0 - _EPS)))


def clear_width(run: int, spacing: float, obstacle_radius: float) -> float:
    """A gap's clear width: the distance between the centres of the two wall points that flank it, spacing
    (run + 1), less the drawn disc (``arena.obstacle_radius``) of each, i.e. the free width between the discs."""
    return spacing * (run + 1) - 2.0 * obstacle_radius


def wall_count(instance: InstanceParams, arena: ArenaParams) -> int:
    """Wall points left once the gaps are cut (the scattered obstacles come on top)."""
    run = gap_run(instance.gap_width, instance.wall_spacing, arena.obstacle_radius)
    return wall_slots(arena.size, instance.wall_spacing) - instance.gaps * run


def obstacle_total(instance: InstanceParams, density_count: int, arena: ArenaParams) -> int:
    """Obstacles of a run: the density's count, plus the wall's points under ``wall``."""
    return density_count + (wall_count(instance, arena) if instance.obstacles == "wall" else 0)


def check_instance(instance: InstanceParams, arena: ArenaParams, avoidance_range: float) -> None:
    """The checks that need the arena and the sheep: ``ValueError`` naming the field and its allowed range."""
    if instance.obstacles != "wall":
        return
    if not 0.0 <= instance.wall_y <= arena.size:
        raise ValueError(f"instance.wall_y={instance.wall_y!r} is outside the field; allowed range "
                         f"{_range_text(0.0, arena.size, False)} (arena.size)")  # fmt: skip
    s, r = instance.wall_spacing, arena.obstacle_radius
    slots = wall_slots(arena.size, s)
    # the widest single gap keeps one point at each end of the wall
    widest = clear_width(slots - 2, s, r) if slots >= 3 else -math.inf
    least = 2.0 * avoidance_range
    if not least <= instance.gap_width <= widest:
        allowed = _range_text(least, widest, False) if widest >= least else "none on this wall"
        raise ValueError(
            f"instance.gap_width={instance.gap_width!r} is out of range; allowed range {allowed} (at least "
            f"2 * sheep.avoidance_range so a sheep fits, at most what one gap in the wall's {slots} points can clear)"
        )
    run = gap_run(instance.gap_width, s, r)
    most = (slots - 1) // (run + 1)  # every gap needs a point after it, and the wall one at its start
    if instance.gaps > most:
        raise ValueError(
            f"instance.gaps={instance.gaps!r} does not fit on the wall; allowed range [1, {most}] "
            f"({slots} points, {run} removed per gap of instance.gap_width={instance.gap_width!r})"
        )


# --- generators ----------------------------------------------------------------------------------------------


def _in_discs(rng: np.random.Generator, centres: np.ndarray, radius: float) -> np.ndarray:
    """A uniform point in the disc of ``radius`` around each row of ``centres``."""
    u = rng.random((len(centres), 2))
    rho = radius * np.sqrt(u[:, 0])  # sqrt: uniform over the area, not the radius
    theta = 2.0 * math.pi * u[:, 1]
    return centres + np.stack([rho * np.cos(theta), rho * np.sin(theta)], axis=1)


def clustered_obstacles(
    rng: np.random.Generator, count: int, clusters: int, cluster_radius: float, arena: ArenaParams
) -> np.ndarray:
    """(count, 2) centres: ``clusters`` centres uniform over [0, L]^2, each obstacle in a uniformly drawn
    cluster's disc of ``cluster_radius``, clipped to the field. Draws: the centres, the clusters, the points."""
    centres = rng.random((clusters, 2)) * arena.size
    which = rng.integers(0, clusters, size=count)
    return np.clip(_in_discs(rng, centres[which], cluster_radius), 0.0, arena.size)


def wall_obstacles(
    rng: np.random.Generator, wall_y: float, spacing: float, gaps: int, gap_width: float, arena: ArenaParams
) -> np.ndarray:
    """(wall_count, 2) points of a horizontal wall at y = ``wall_y``, at x = spacing (i + 1/2), with ``gaps``
    runs of :func:`gap_run` points removed. The gaps fall uniformly (one draw) among the places that keep at
    least one point between two gaps and at each end of the wall; the caller has checked that they fit."""
    slots = wall_slots(arena.size, spacing)
    run = gap_run(gap_width, spacing, arena.obstacle_radius)
    kept = slots - gaps * run
    # a gap goes into one of the kept-1 spaces between kept points, at most one per space
    spaces = np.sort(rng.choice(kept - 1, size=gaps, replace=False))
    keep = np.ones(slots, dtype=bool)
    for j, space in enumerate(spaces):
        start = int(space) + 1 + j * run
        keep[start : start + run] = False
    x = spacing * (np.flatnonzero(keep) + 0.5)
    return np.stack([x, np.full(len(x), float(wall_y))], axis=1)


def group_starts(
    rng: np.random.Generator, n_sheep: int, groups: int, group_distance: float, group_radius: float, arena: ArenaParams
) -> np.ndarray:
    """(n_sheep, 2) starts: sheep i in group i mod ``groups``; group g's centre at ``group_distance`` from the
    sheep box centre at angle phi0 + 2 pi g / groups (phi0 one uniform draw), each sheep uniform in its group's
    disc of ``group_radius``. Draws: phi0, then the points."""
    half = arena.sheep_box_size / 2.0
    cx, cy = arena.sheep_box_x + half, arena.sheep_box_y + half
    phi = rng.random() * 2.0 * math.pi + 2.0 * math.pi * np.arange(groups) / groups
    centres = np.stack([cx + group_distance * np.cos(phi), cy + group_distance * np.sin(phi)], axis=1)
    return _in_discs(rng, centres[np.arange(n_sheep) % groups], group_radius)


def bearing_goal(bearing: float, distance: float, arena: ArenaParams) -> tuple[float, float]:
    """The goal centre ``distance`` from the sheep box centre at ``bearing`` degrees from south (+y, the paper's
    goal direction) towards east (+x): centre + d (sin b, cos b). Bearing 0 at 25 is the paper's (25, 50)."""
    half = arena.sheep_box_size / 2.0
    b = math.radians(bearing)
    return (arena.sheep_box_x + half + distance * math.sin(b), arena.sheep_box_y + half + distance * math.cos(b))


def resolve_goal(instance: InstanceParams, arena: ArenaParams) -> ArenaParams:
    """The arena with its goal fields derived from ``instance`` (unchanged under ``goal="arena"``)."""
    if instance.goal == "arena":
        return arena
    gx, gy = bearing_goal(instance.goal_bearing, instance.goal_distance, arena)
    if (gx, gy) == arena.goal:
        return arena
    try:
        return dataclasses.replace(arena, goal_x=gx, goal_y=gy)
    except ValueError as e:
        raise ValueError(f"instance.goal_distance={instance.goal_distance!r} puts the goal outside the allowed "
                         f"positions: {e}") from None  # fmt: skip


# --- what initial_state calls --------------------------------------------------------------------------------


def start_positions(
    rng: np.random.Generator, n_sheep: int, cells: Sequence[int], instance: InstanceParams, arena: ArenaParams
) -> np.ndarray:
    """(n_sheep, 2) sheep starts of ``instance.start``; ``pattern`` is :func:`sheep_positions`, draw for draw."""
    if instance.start == "pattern":
        return sheep_positions(rng, n_sheep, cells, arena)
    return group_starts(rng, n_sheep, instance.groups, instance.group_distance, instance.group_radius, arena)


def obstacle_layout(
    rng: np.random.Generator, density_count: int, lattice: bool, instance: InstanceParams, arena: ArenaParams
) -> np.ndarray:
    """(K, 2) obstacles of ``instance.obstacles``; ``uniform`` is :func:`obstacle_positions`, draw for draw.

    ``wall``: the density's uniform obstacles first (the same as ``uniform`` would place), then the wall.
    The lattice switch applies to the uniform (scattered) obstacles only; clusters and walls are continuous."""
    if instance.obstacles == "clustered":
        return clustered_obstacles(rng, density_count, instance.clusters, instance.cluster_radius, arena)
    scattered = obstacle_positions(rng, density_count, lattice, arena)
    if instance.obstacles == "uniform":
        return scattered
    wall = wall_obstacles(rng, instance.wall_y, instance.wall_spacing, instance.gaps, instance.gap_width, arena)
    return np.concatenate([scattered, wall])
