"""What each frame of a run shows, computed once from a :class:`Trajectory`.

The video writer and the HTML replay both draw from :func:`frames`, so they show the same flock centre,
circles, dog roles and colours. Frame ``f`` shows the state at time step ``steps[f]``, and each dog's mode,
target and chased sheep are the decision it took *from* that state (the last frame repeats the last decision:
nothing is decided after the run ends).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from shepherding.engine.world import MODE_EXTERNAL, role_name
from shepherding.results import Trajectory
from shepherding.scenario import Scenario
from shepherding.viz import palette

STEPS_PER_SECOND = 30  # real time: playback at 1x (the replay's speed 1x and the videos' default)
TRAIL_STEPS = 150  # dog trails cover the last 150 steps: long enough to see a collect-drive cycle
COLLECT_COLOUR = palette.COLLECT
ROLE_COLOURS = palette.ROLES  # driving dogs, by formation member: C, CL, CR, CLL, CRR, ... (cycled beyond eight)


def mode_colour(mode: int) -> str:
    """Colour of a dog in ``mode`` (0 collect, 1 + m driving as formation member m, -1 moved from outside)."""
    if mode == MODE_EXTERNAL:
        return palette.EXTERNAL
    return COLLECT_COLOUR if mode <= 0 else ROLE_COLOURS[(mode - 1) % len(ROLE_COLOURS)]


def mode_label(mode: int) -> str:
    """'collect', 'C', 'CL', 'CR', 'CLL', ..."""
    return role_name(int(mode))


def scenario_of(trajectory: Trajectory) -> Scenario:
    """The Scenario a trajectory was recorded under (``Trajectory.scenario`` holds ``Scenario.to_dict()``).

    A hand-built trajectory without one gets the defaults with its own N and M."""
    d = dict(trajectory.scenario)
    if not d:
        return Scenario(n_sheep=trajectory.sheep.shape[1], n_dogs=trajectory.dogs.shape[1])
    return Scenario.from_dict(d)


def frame_steps(steps: int, every: int = 1) -> np.ndarray:
    """Time steps shown for a run of ``steps`` steps: 0, every, 2 every, ... and always the final state."""
    if every < 1:
        raise ValueError(f"every={every} must be at least 1")
    shown = np.arange(0, steps + 1, every)
    return shown if shown[-1] == steps else np.append(shown, steps)


@dataclass(frozen=True)
class Circle:
    """A circle round the flock centre, one radius per frame."""

    label: str
    radii: np.ndarray  # (F,)


@dataclass(frozen=True)
class Frames:
    """Everything drawn, per frame f (F frames); the field, goal and obstacles are fixed."""

    steps: np.ndarray  # (F,) time step of each frame
    sheep: np.ndarray  # (F, N, 2)
    dogs: np.ndarray  # (F, M, 2)
    modes: np.ndarray  # (F, M) 0 collect, 1 + m driving as formation member m
    targets: np.ndarray  # (F, M, 2)
    chased: np.ndarray  # (F, M) sheep index being collected, or -1
    centres: np.ndarray  # (F, 2) flock centre of mass Gamma
    in_goal: np.ndarray  # (F,) sheep within the goal radius
    circles: tuple[Circle, ...]
    obstacles: np.ndarray  # (K, 2)
    field_size: float
    goal: tuple[float, float]
    goal_radius: float
    obstacle_radius: float
    view: tuple[float, float, float, float]  # (x0, x1, y0, y1), the same for every frame: see view_box
    n_steps: int
    success: bool

    @property
    def n_frames(self) -> int:
        return len(self.steps)


def flock_circles(scenario: Scenario, sheep: np.ndarray, centres: np.ndarray) -> tuple[Circle, ...]:
    """The circles the dogs' strategy draws round Gamma for each frame of ``sheep`` (F, N, 2): for the El-Fiqi
    dogs those of docs/model.md#circular-path, for Strömbom's shepherd its grouping radius f(N) and driving
    offset; none for a strategy without a ``circles`` hook."""
    strategy = scenario.dog_strategy
    if strategy.circles is None:
        return ()
    drawn = strategy.circles(scenario, scenario.strategy_params, sheep, centres)
    return tuple(Circle(str(label), np.broadcast_to(np.asarray(r, dtype=float), (len(centres),))) for label, r in drawn)


def frames(trajectory: Trajectory, every: int = 1) -> Frames:
    """Per-frame geometry of a run, every ``every`` steps (plus the final state)."""
    scenario = scenario_of(trajectory)
    shown = frame_steps(trajectory.steps, every)
    decision = np.minimum(shown, max(trajectory.steps - 1, 0))  # the final state repeats the last decision
    sheep = trajectory.sheep[shown]
    centres = sheep.mean(axis=1)
    arena = scenario.arena
    goal = np.array(arena.goal)
    in_goal = (np.linalg.norm(sheep - goal, axis=2) <= arena.goal_radius).sum(axis=1)
    return Frames(
        steps=shown,
        sheep=sheep,
        dogs=trajectory.dogs[shown],
        modes=trajectory.modes[decision].astype(np.int64),
        targets=trajectory.targets[decision],
        chased=trajectory.chased[decision].astype(np.int64),
        centres=centres,
        in_goal=in_goal,
        circles=flock_circles(scenario, sheep, centres),
        obstacles=np.asarray(trajectory.obstacles, dtype=np.float64).reshape(-1, 2),
        field_size=arena.size,
        goal=arena.goal,
        goal_radius=arena.goal_radius,
        obstacle_radius=arena.obstacle_radius,
        view=view_box(trajectory.sheep, trajectory.dogs, arena.size, arena.goal, arena.goal_radius),
        n_steps=int(trajectory.steps),
        success=bool(trajectory.success),
    )


def view_box(
    sheep: np.ndarray,
    dogs: np.ndarray,
    field_size: float,
    goal: tuple[float, float],
    goal_radius: float,
    margin: float = 2.0,
) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) framing the field, the whole goal disc (half of it lies south of the field) and every
    place the sheep and dogs went, but no more than one field width beyond the field (a lost sheep would
    shrink everything else to dots)."""
    gx, gy = goal
    points = np.concatenate([sheep.reshape(-1, 2), dogs.reshape(-1, 2)])
    lo = np.minimum(points.min(axis=0), [min(0.0, gx - goal_radius), min(0.0, gy - goal_radius)])
    hi = np.maximum(points.max(axis=0), [max(field_size, gx + goal_radius), max(field_size, gy + goal_radius)])
    lo, hi = np.maximum(lo, -field_size) - margin, np.minimum(hi, 2 * field_size) + margin
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def status_text(f: Frames, i: int) -> str:
    """'in goal 37/100' while the run goes on; the outcome on its final frame."""
    n = f.sheep.shape[1]
    if f.steps[i] < f.n_steps:
        return f"in goal {f.in_goal[i]}/{n}"
    if f.success:
        return f"success at step {f.n_steps}"
    return f"failed: {f.in_goal[i]}/{n} in goal"


def summary(trajectory: Trajectory) -> dict[str, Any]:
    """The run's summary: scenario, seed, outcome and the steps the dogs spent collecting and driving."""
    sc = scenario_of(trajectory)
    modes = np.asarray(trajectory.modes)
    return {
        "model": sc.model,
        "profile": sc.profile,
        "N": sc.n_sheep,
        "M": sc.n_dogs,
        "speed ratio": sc.speed_ratio,
        "pattern": sc.pattern_name,
        "density": sc.density,
        "obstacles": int(np.asarray(trajectory.obstacles).reshape(-1, 2).shape[0]),
        "seed": int(trajectory.seed),
        "success": bool(trajectory.success),
        "steps": int(trajectory.steps),
        "collect steps": int((modes == 0).sum()),
        "drive steps": int((modes > 0).sum()),
    }


def distinct_modes(f: Frames) -> list[int]:
    """Modes that occur in the run, collect first, then the formation members in order."""
    return sorted({int(m) for m in np.unique(f.modes)} | {0})
