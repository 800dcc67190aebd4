"""Instance families (docs/instances.md): counts, bounds, seeds, the paper's defaults draw for draw, the wall's
gaps, the goal at a bearing, errors, run identity, and every way in (Python, TOML, --set, environments)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from shepherding import ArenaParams, Scenario, simulate
from shepherding.engine.rng import seed_states
from shepherding.experiments.spec import canonical_params, load_toml
from shepherding.init import dog_positions, obstacle_positions, sheep_positions
from shepherding.init.families import (
    InstanceParams,
    bearing_goal,
    clear_width,
    clustered_obstacles,
    gap_run,
    group_starts,
    obstacle_layout,
    start_positions,
    wall_obstacles,
    wall_slots,
)
from shepherding.simulate import initial_state

ARTIFACTS = Path(os.environ.get("SHEPHERDING_TEST_ARTIFACTS", Path(__file__).parent / "artifacts"))  # as conftest
FAST = dict(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SMALL = Scenario(n_sheep=12, max_steps=60)
WALL = {"instance.obstacles": "wall", "instance.gap_width": 4.0}  # narrow gaps: the geometry below assumes 4
GROUPS = {"instance.start": "groups"}
FAMILIES = {
    "uniform": {"density": 0.01},
    "clustered": {"density": 0.01, "instance.obstacles": "clustered"},
    "wall": {"density": 0.002, **WALL},
    "groups": {"instance.start": "groups", "instance.groups": 3},
    "bearing": {"instance.goal": "bearing", "instance.goal_bearing": 60.0},
}


def start(changes: dict, seed: int = 0, base: Scenario = SMALL):
    sc = base.replace(**changes)
    sheep, dogs, obstacles, _, _ = initial_state(sc, seed)
    return sc, sheep, dogs, obstacles


def wall_xs(obstacles: np.ndarray, wall_y: float) -> np.ndarray:
    return np.sort(obstacles[obstacles[:, 1] == wall_y, 0])


# --- counts --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "count"),
    [
        ({"density": 0.01}, 25),
        ({"density": 0.01, "instance.obstacles": "clustered"}, 25),
        ({"density": 0.01, **WALL}, 25 + 50 - 5),  # 50 wall points, 5 removed for a 4-wide gap
        ({"density": 0.0, **WALL, "instance.gaps": 3}, 50 - 15),
        ({"density": 0.0, **WALL, "instance.wall_spacing": 2.0}, 25 - 2),  # flanks 6 apart: 6 - 2 >= 4
    ],
)
def test_n_obstacles_counts_every_obstacle_of_each_layout(changes, count):
    sc, _, _, obstacles = start(changes)
    assert sc.n_obstacles == count == len(obstacles)
    assert sc.shape_key[-1] == count  # batches group by the total


@given(n=st.integers(1, 40), groups=st.integers(1, 4), seed=st.integers(0, 2**32))
@settings(**FAST)
def test_groups_split_the_sheep_round_robin_into_discs(n, groups, seed):
    sc, sheep, _, _ = start({**GROUPS, "instance.groups": groups}, seed, SMALL.replace(n_sheep=n))
    inst, box = sc.instance, (25.0, 25.0)
    member = np.arange(n) % groups
    assert np.bincount(member, minlength=groups).tolist() == [len(range(g, n, groups)) for g in range(groups)]
    # every sheep lies within group_radius of a centre on the circle of radius group_distance round the box
    r = np.hypot(sheep[:, 0] - box[0], sheep[:, 1] - box[1])
    assert np.all(np.abs(r - inst.group_distance) <= inst.group_radius + 1e-9)
    for g in range(min(groups, n)):
        pts = sheep[member == g]
        spread = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1)).max()
        assert spread <= 2 * inst.group_radius + 1e-9
    if groups > 1 and n >= groups:  # the centres are 2 pi / groups apart
        angle = np.arctan2(sheep[:, 1] - box[1], sheep[:, 0] - box[0])
        first = [np.angle(np.exp(1j * angle[member == g]).mean()) for g in range(groups)]
        off = np.angle(np.exp(1j * (np.diff(first) - 2 * math.pi / groups)))  # wrapped to (-pi, pi]
        spread = math.asin(inst.group_radius / inst.group_distance)
        assert np.all(np.abs(off) <= 2 * spread + 1e-9)


# --- bounds --------------------------------------------------------------------------------------------------


@given(
    count=st.integers(0, 200),
    clusters=st.integers(1, 6),
    radius=st.floats(0.0, 60.0),
    seed=st.integers(0, 2**32),
)
@settings(**FAST)
def test_clustered_obstacles_stay_in_the_field(count, clusters, radius, seed):
    arena = ArenaParams()
    pts = clustered_obstacles(np.random.default_rng(seed), count, clusters, radius, arena)
    assert pts.shape == (count, 2)
    assert np.all((pts >= 0) & (pts <= arena.size))


def test_clustered_obstacles_gather_in_discs():
    sc, _, _, obstacles = start({"density": 0.04, "instance.obstacles": "clustered", "instance.clusters": 1})
    centre = obstacles.mean(axis=0)
    assert np.hypot(*(obstacles - centre).T).max() <= 2 * sc.instance.cluster_radius
    assert not np.all(obstacles == np.round(obstacles))  # continuous, even with the lattice switch on


@given(wall_y=st.floats(0.0, 50.0), spacing=st.floats(0.3, 3.0), seed=st.integers(0, 2**32))
@settings(**FAST)
def test_wall_points_lie_on_the_wall_inside_the_field(wall_y, spacing, seed):
    try:
        sc = SMALL.replace(**WALL, **{"instance.wall_y": wall_y, "instance.wall_spacing": spacing})
    except ValueError:
        assume(False)
    _, _, obstacles, _, _ = initial_state(sc, seed)
    assert np.all(obstacles[:, 1] == wall_y)
    assert np.all((obstacles[:, 0] > 0) & (obstacles[:, 0] < sc.arena.size))
    slots = spacing * (np.arange(wall_slots(50.0, spacing)) + 0.5)
    assert np.isin(obstacles[:, 0], slots).all()


# --- seeds ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("family", list(FAMILIES))
def test_same_seed_same_start_other_seed_another(family):
    a = start(FAMILIES[family], 5)[1:]
    b = start(FAMILIES[family], 5)[1:]
    c = start(FAMILIES[family], 6)[1:]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])  # the sheep
    if family in ("uniform", "clustered", "wall"):
        assert not np.array_equal(a[2], c[2])  # the obstacles (a wall's gaps move with the seed)


def test_the_gaps_move_with_the_seed():
    layouts = {tuple(wall_xs(start(WALL, seed)[3], 37.0)) for seed in range(8)}
    assert len(layouts) > 1


# --- the paper's instances, draw for draw -----------------------------------------------------------------


@pytest.mark.parametrize(
    "sc",
    [
        Scenario(n_sheep=30, density=0.02, pattern="P3", n_dogs=3),
        Scenario(n_sheep=7, density=0.01, pattern=(0, 24), dog_start="box").replace(
            **{"switches.obstacle_lattice": False}
        ),
        Scenario(n_sheep=5, profile="paper-text", density=0.05),
    ],
)
@pytest.mark.parametrize("seed", [0, 17, 2**40])
def test_default_instance_draws_exactly_as_the_old_generators(sc, seed):
    gen = seed_states(seed)[0]
    sheep = sheep_positions(gen, sc.n_sheep, sc.cells, sc.arena)
    dogs = dog_positions(gen, sc.n_dogs, sc.dog_start, sc.arena)
    obstacles = obstacle_positions(gen, sc.n_obstacles, sc.switches.obstacle_lattice, sc.arena)
    for old, new in zip((sheep, dogs, obstacles), initial_state(sc, seed)[:3], strict=True):
        np.testing.assert_array_equal(old, new)
    gen = seed_states(seed)[0]
    np.testing.assert_array_equal(start_positions(gen, sc.n_sheep, sc.cells, InstanceParams(), sc.arena), sheep)
    gen = seed_states(seed)[0]
    sheep_positions(gen, sc.n_sheep, sc.cells, sc.arena)
    dog_positions(gen, sc.n_dogs, sc.dog_start, sc.arena)
    layout = obstacle_layout(gen, sc.n_obstacles, sc.switches.obstacle_lattice, InstanceParams(), sc.arena)
    np.testing.assert_array_equal(layout, obstacles)
    assert sc.instance == InstanceParams() and sc.arena.goal == (25.0, 50.0)


def test_generators_are_pure_functions_of_the_generator_and_parameters():
    arena = ArenaParams()
    calls = [
        lambda rng: group_starts(rng, 9, 3, 10.0, 2.5, arena),
        lambda rng: wall_obstacles(rng, 37.0, 1.0, 2, 4.0, arena),
        lambda rng: clustered_obstacles(rng, 20, 3, 4.0, arena),
    ]
    for call in calls:
        np.testing.assert_array_equal(call(np.random.default_rng(1)), call(np.random.default_rng(1)))
        assert not np.array_equal(call(np.random.default_rng(1)), call(np.random.default_rng(2)))
    assert wall_obstacles(np.random.default_rng(0), 37.0, 1.0, 2, 4.0, arena).shape == (40, 2)


def test_wall_scatters_the_same_obstacles_as_uniform():
    """The density's obstacles under a wall are the uniform layout's, draw for draw; the wall comes after."""
    uniform = start({"density": 0.02}, 3)[3]
    walled = start({"density": 0.02, **WALL}, 3)[3]
    np.testing.assert_array_equal(walled[: len(uniform)], uniform)


# --- the wall's gaps -----------------------------------------------------------------------------------------


@given(
    spacing=st.floats(0.25, 3.0),
    gap_width=st.floats(0.8, 12.0),
    gaps=st.integers(1, 4),
    radius=st.floats(0.1, 2.0),
    seed=st.integers(0, 2**32),
)
@settings(**FAST)
def test_every_gap_is_clear_enough_for_a_sheep(spacing, gap_width, gaps, radius, seed):
    changes = {**WALL, "instance.wall_spacing": spacing, "instance.gap_width": gap_width, "instance.gaps": gaps}
    try:
        sc = SMALL.replace(**changes, **{"arena.obstacle_radius": radius})
    except ValueError:
        assume(False)
    xs = wall_xs(initial_state(sc, seed)[2], sc.instance.wall_y)
    slots = wall_slots(sc.arena.size, spacing)
    assert xs[0] == pytest.approx(0.5 * spacing) and xs[-1] == pytest.approx(spacing * (slots - 0.5))  # ends kept
    steps = np.diff(xs)
    found = steps[steps > 1.5 * spacing]
    assert len(found) == gaps  # never touching: two gaps would read as one
    clear = found - 2 * radius  # the definition of clear_width: between the flanking drawn discs
    assert np.all(clear >= gap_width - 1e-9)
    assert np.all(clear >= 2 * sc.sheep.avoidance_range - 1e-9)
    run = gap_run(gap_width, spacing, radius)
    assert clear_width(run, spacing, radius) >= gap_width - 1e-9
    assert run == 1 or clear_width(run - 1, spacing, radius) < gap_width  # the fewest points that clear it


def test_a_wall_run_simulates_with_the_obstacles_the_generator_placed():
    sc = Scenario(n_sheep=15, n_dogs=2, density=0.002, max_steps=150).replace(**WALL, **{"instance.gaps": 2})
    seeds = [4, 9]
    res = simulate(sc, seeds, record=True)
    assert res.errors == [None, None]
    for seed, traj in zip(seeds, res.trajectories, strict=True):
        obstacles = initial_state(sc, seed)[2]
        np.testing.assert_array_equal(traj.obstacles, obstacles)
        assert len(wall_xs(obstacles, 37.0)) == 50 - 10
        assert np.all(np.isfinite(traj.sheep))


def test_sheep_walk_through_a_gap():
    """Dynamic passability: sheep started just north of the only gap, herded south by a dog behind them. The
    sheep feel obstacles within sheep.obstacle_range = 5 of their centres, so a gap they are driven through, not
    only fit through, clears about 2 (5 - r) = 8 or more (docs/instances.md#limits); 12 leaves a margin."""
    base = Scenario(n_sheep=6, max_steps=120, dog_start="fixed")
    sc = base.replace(**{**WALL, "instance.gap_width": 12.0})
    obstacles = initial_state(sc, 0)[2]
    xs = wall_xs(obstacles, 37.0)
    gap = xs[np.argmax(np.diff(xs))] + np.max(np.diff(xs)) / 2
    # start the flock over the gap and the dog north of it
    sc = sc.replace(**{"arena.sheep_box_x": gap - 1.0, "arena.sheep_box_y": 31.0, "arena.sheep_box_size": 2.0,
                       "arena.dog_start_x": gap, "arena.dog_start_y": 26.0, "arena.goal_x": gap})  # fmt: skip
    traj = simulate(sc, [0], record=True).trajectories[0]
    np.testing.assert_array_equal(traj.obstacles, initial_state(sc, 0)[2])
    assert (traj.sheep[-1, :, 1] > 37.0).all(), "a sheep did not cross the wall's line"
    crossing = traj.sheep[:, :, 0][np.abs(traj.sheep[:, :, 1] - 37.0) < 0.5]
    assert np.all(np.abs(crossing - gap) < 6.0)  # through the gap, not round the wall's ends


# --- the goal at a bearing -----------------------------------------------------------------------------------


def test_bearing_zero_at_25_is_the_papers_goal_exactly():
    sc = Scenario().replace(**{"instance.goal": "bearing", "instance.goal_bearing": 0.0, "instance.goal_distance": 25})
    assert sc.arena.goal == (25.0, 50.0) and bearing_goal(0.0, 25.0, ArenaParams()) == (25.0, 50.0)


@pytest.mark.parametrize(("bearing", "goal"), [(90.0, (50.0, 25.0)), (-90.0, (0.0, 25.0)), (180.0, (25.0, 0.0))])
def test_bearing_turns_from_south_towards_east(bearing, goal):
    sc = Scenario().replace(**{"instance.goal": "bearing", "instance.goal_bearing": bearing})
    assert sc.arena.goal == pytest.approx(goal, abs=1e-12)
    # the goal fields are derived: given ones are overwritten, and leaving "bearing" restores the arena's own
    assert sc.replace(**{"arena.goal_x": 3.0}).arena.goal == sc.arena.goal
    assert sc.replace(**{"instance.goal": "arena"}).arena.goal == (25.0, 50.0)
    assert Scenario.from_dict(sc.to_dict()) == sc


# --- errors --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"instance.obstacles": "maze"}, ["instance.obstacles='maze'", "'wall'"]),
        ({"instance.start": "line"}, ["instance.start='line'", "'groups'"]),
        ({"instance.goal": "north"}, ["instance.goal='north'", "'bearing'"]),
        ({"instance.clusters": 0}, ["instance.clusters=0", "[1, 100,000]"]),
        ({"instance.clusters": 2.5}, ["instance.clusters=2.5", "integer"]),
        ({"instance.groups": 0}, ["instance.groups=0", "[1, "]),
        ({"instance.gaps": 0}, ["instance.gaps=0", "[1, "]),
        ({"instance.cluster_radius": -1.0}, ["instance.cluster_radius=-1.0", "[0, 10,000]"]),
        ({"instance.group_radius": math.nan}, ["instance.group_radius=nan"]),
        ({"instance.goal_bearing": 400.0}, ["instance.goal_bearing=400.0", "[-360, 360]"]),
        ({"instance.wall_spacing": 0.0}, ["instance.wall_spacing=0.0", "[0.001, 10,000]"]),
        ({"instance.gap_width": 0.0}, ["instance.gap_width=0.0", "(0, 10,000]"]),
        ({**WALL, "instance.gap_width": 0.5}, ["instance.gap_width=0.5", "[0.8, 47]", "sheep.avoidance_range"]),
        ({**WALL, "sheep.avoidance_range": 3.0}, ["instance.gap_width=4.0", "[6, 47]"]),
        ({**WALL, "instance.gap_width": 60.0}, ["instance.gap_width=60.0", "[0.8, 47]"]),
        ({**WALL, "instance.gaps": 9}, ["instance.gaps=9", "[1, 8]"]),
        ({**WALL, "instance.wall_y": 51.0}, ["instance.wall_y=51.0", "[0, 50]"]),
        ({"instance.goal": "bearing", "instance.goal_distance": 1e5}, ["instance.goal_distance=100000.0"]),
        ({"instance.nonsense": 1}, ["instance.nonsense"]),
    ],
)
def test_bad_values_raise_naming_the_field_and_range(changes, words):
    with pytest.raises(ValueError) as info:
        Scenario().replace(**changes)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_settings_the_wall_ignores_are_not_checked_against_it():
    sc = Scenario().replace(**{"sheep.avoidance_range": 3.0, "instance.gaps": 99})  # uniform: no wall to fit
    assert sc.n_obstacles == 0


@pytest.mark.parametrize("changes", [WALL, GROUPS, {"instance.goal": "bearing"}, {"instance.clusters": 3}])
def test_the_shared_stream_refuses_other_instances(changes):
    field = next(iter(changes))
    with pytest.raises(ValueError, match=rf"{field}=.*init_stream='shared'"):
        Scenario(profile="authors-code").replace(**changes)
    with pytest.raises(ValueError, match=field):
        Scenario().replace(**changes).replace(**{"switches.init_stream": "shared"})


# --- run identity and the store ----------------------------------------------------------------------------


def test_default_instance_leaves_run_identity_alone():
    from shepherding.experiments.store import SCHEMA

    sc = Scenario(n_sheep=40, density=0.01)
    assert "instance" not in canonical_params(sc) and "instance" not in canonical_params(sc, normalise=False)
    spelled = sc.replace(**{"instance.obstacles": "uniform", "instance.gap_width": 10, "instance.groups": 2})
    assert canonical_params(spelled) == canonical_params(sc)
    other = canonical_params(sc.replace(**{"instance.clusters": 5}))
    assert other != canonical_params(sc) and '"instance.clusters":5' in other
    assert {"instance.obstacles", "instance.gap_width", "instance.goal"} <= set(SCHEMA.names)


# --- every way in --------------------------------------------------------------------------------------------


TOML = """
[experiment]
name = "corridor"
replicates = 2

[base]
n_sheep = 10
max_steps = 50
{instance}

[axes]
"instance.gaps" = [1, 2]
"""


@pytest.mark.parametrize(
    "instance",
    ['instance.obstacles = "wall"\ninstance.start = "groups"', '[base.instance]\nobstacles = "wall"\nstart = "groups"'],
)
def test_toml_experiments_take_instance_settings(tmp_path, instance):
    path = tmp_path / "corridor.toml"
    path.write_text(TOML.format(instance=instance), encoding="utf-8")
    runs = list(load_toml(path).runs())
    assert len(runs) == 4
    assert {r.scenario.instance.gaps for r in runs} == {1, 2}
    assert all(r.scenario.instance.obstacles == "wall" and r.scenario.instance.start == "groups" for r in runs)
    assert [r.scenario.n_obstacles for r in runs] == [39, 39, 28, 28]
    assert len({r.run_id for r in runs}) == 4


def test_toml_names_a_bad_instance_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[experiment]\nname = "x"\n[base.instance]\ngaps = 0\n', encoding="utf-8")
    with pytest.raises(ValueError, match=r"instance\.gaps=0"):
        load_toml(path)


def test_cli_set_reaches_the_instance(capsys):
    from shepherding.cli import main

    args = ["run", "--sheep", "10", "--seeds", "2", "--max-steps", "40", "--json"]
    assert main([*args, "--set", "instance.obstacles=wall", "--set", "instance.gaps=2"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["n_obstacles"] for r in rows] == [28, 28] and all(r["error"] is None for r in rows)
    assert main([*args, "--set", "instance.gaps=0", "--set", "instance.obstacles=wall"]) == 2
    assert "instance.gaps=0" in capsys.readouterr().err


def test_an_environment_resets_into_the_family():
    from shepherding.envs.gym import HerdingEnv

    sc = SMALL.replace(**WALL, **GROUPS, **{"instance.goal": "bearing", "instance.goal_bearing": 30.0})
    env = HerdingEnv(sc)
    env.reset(seed=11)
    sheep, _, obstacles, _, _ = initial_state(sc, 11)
    np.testing.assert_array_equal(env.core.ox[0], obstacles[:, 0])
    np.testing.assert_array_equal(env.core.oy[0], obstacles[:, 1])
    np.testing.assert_array_equal(env.core.x[0], sheep[:, 0])
    env.step(np.zeros(2))
    env.close()


# --- drawn in a test image -----------------------------------------------------------------------------------


def _obstacle_mask(image: np.ndarray) -> np.ndarray:
    """Pixels inside the field of the obstacles' fill or edge (greys from #a0a0a0 to #d0d0d0, antialiased).

    Outside the field, antialiased text on white is grey too, so only the field's bounding box counts."""
    from shepherding.viz import palette

    rgb = image.astype(int)
    field = np.all(rgb == [int(palette.FIELD[i : i + 2], 16) for i in (1, 3, 5)], axis=2)
    rows, cols = np.flatnonzero(field.any(axis=1)), np.flatnonzero(field.any(axis=0))
    inside = np.zeros(field.shape, dtype=bool)
    inside[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] = True
    return inside & (np.ptp(rgb, axis=2) <= 2) & (rgb[..., 0] >= 0x9C) & (rgb[..., 0] <= 0xD4)


def test_each_family_drawn_in_one_image():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from shepherding.viz.video import frame_image

    base = Scenario(n_sheep=40, max_steps=1)
    frames = {}
    for name, changes in FAMILIES.items():
        traj = simulate(base.replace(**changes), [2], record=True).trajectories[0]
        frames[name] = frame_image(traj, 0, dpi=60)  # the start, as the videos draw it
    fig = Figure(figsize=(15, 8), dpi=80)
    fig.subplots_adjust(0.01, 0.01, 0.99, 0.96, 0.02, 0.08)
    for i, (name, image) in enumerate(frames.items()):
        ax = fig.add_subplot(2, 3, i + 1)
        ax.imshow(image)
        ax.set_title(f"{name}: {', '.join(f'{k}={v}' for k, v in FAMILIES[name].items())}", fontsize=8)
        ax.set_axis_off()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / "instance_families.png"
    FigureCanvasAgg(fig).print_png(str(path))
    assert path.stat().st_size > 10_000
    rows = {name: _obstacle_mask(img).sum(axis=1) for name, img in frames.items()}
    # the wall is a band of obstacle pixels across the field: far more in its widest row than any scatter has
    assert rows["wall"].max() > 3 * max(rows["uniform"].max(), 1)
    band = _obstacle_mask(frames["wall"])[int(np.argmax(rows["wall"]))]
    runs = np.flatnonzero(np.diff(band.astype(int)) == 1)
    assert len(runs) >= 2, "the wall's row should break at its gap"
    assert rows["groups"].max() == 0 and rows["bearing"].max() == 0  # no obstacles drawn where there are none
    for name in ("groups", "bearing"):
        assert not np.array_equal(frames[name], frames["uniform"])


def test_the_instances_page_names_every_field():
    page = (Path(__file__).resolve().parent.parent / "docs" / "instances.md").read_text(encoding="utf-8")
    missing = [f.name for f in dataclasses.fields(InstanceParams) if f"`instance.{f.name}`" not in page]
    assert not missing, f"docs/instances.md does not describe: {missing}"
    anchors = set(re.findall(r'<a id="([^"]+)"></a>', page))
    broken = sorted({t for t in re.findall(r"\]\(#([^)]+)\)", page) if t not in anchors})
    assert not broken, f"links to missing anchors: {broken}"
