"""The stepping core: exact reproduction of simulate, reset by mask, the two action kinds, the control mask,
observations, rewards and bad input."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shepherding import Scenario, simulate
from shepherding.engine import observe
from shepherding.engine.grid import build_grid
from shepherding.engine.world import MODE_EXTERNAL, W_CELL
from shepherding.envs.core import HerdingCore
from shepherding.envs.observations import Observation
from shepherding.envs.policy import StrategyPolicy, evaluate
from shepherding.envs.rewards import DefaultReward, RewardParams, Transition
from shepherding.simulate import initial_state

SMALL = Scenario(n_sheep=12, max_steps=400)


def _run_expert(sc: Scenario, seeds: list[int]) -> HerdingCore:
    core = HerdingCore(sc, len(seeds))
    core.reset(seeds)
    while not core.ended.all():
        core.step(None)
    return core


@pytest.mark.parametrize(
    "sc",
    [
        Scenario(pattern="P1"),
        Scenario(pattern="P4"),
        Scenario(pattern="P1", n_dogs=3, density=0.03),
    ],
    ids=["P1-M1", "P4-M1", "P1-M3-3pct"],
)
def test_strategy_through_the_core_reproduces_simulate_run_for_run(sc):
    """The El-Fiqi dogs moved by the core (one step per call) make the very runs of simulate, on 30 seeds."""
    seeds = list(range(30))
    res = simulate(sc, seeds)
    table = evaluate(StrategyPolicy("elfiqi"), sc, seeds)
    assert table["steps"].tolist() == res.steps.tolist()
    assert table["success"].tolist() == res.success.tolist()
    assert res.success.sum() > 0  # the comparison covers successes ...
    if sc.n_dogs == 3:
        assert (~res.success).sum() > 0  # ... and, here, runs that hit the cap


def test_strombom_flock_through_the_core_reproduces_simulate():
    sc = Scenario(model="strombom", n_sheep=20, max_steps=1500)
    seeds = list(range(8))
    res = simulate(sc, seeds)
    core = _run_expert(sc, seeds)
    assert core.steps.tolist() == res.steps.tolist()
    assert core.success.tolist() == res.success.tolist()


def test_blocks_of_reused_buffers_reproduce_simulate_and_each_other():
    """advance_batch hands the environments out in blocks that share one set of buffers (cleared for each):
    whatever the block size, the strategy's runs are simulate's, and actions, a control mask and inactive
    environments give the same states bit for bit."""
    sc = Scenario(n_sheep=30, n_dogs=3, density=0.03, max_steps=300)
    seeds = list(range(7))
    res = simulate(sc, seeds)
    for block in (3, 7):
        core = HerdingCore(sc, len(seeds))
        core._block = block
        core.reset(seeds)
        while not core.ended.all():
            core.step(None)
        assert core.steps.tolist() == res.steps.tolist()
        assert core.success.tolist() == res.success.tolist()
    rng = np.random.default_rng(3)
    acts = rng.uniform(-1, 1, (25, 7, 3, 2))
    control = rng.random((25, 7, 3)) < 0.6
    active = rng.random((25, 7)) < 0.8
    states = []
    for block in (1, 2, 7):
        core = HerdingCore(sc, len(seeds))
        core._block = block
        core.reset(seeds)
        for t in range(25):
            core.step(acts[t], control[t], active=active[t])
        states.append((core.sheep, core.dogs, core.steps.copy(), core.collect.copy(), core.drive.copy()))
    for other in states[1:]:
        for a, b in zip(states[0], other, strict=True):
            np.testing.assert_array_equal(a, b)


def test_reset_by_mask_touches_only_the_masked_environments():
    core = HerdingCore(SMALL, 4)
    core.reset([1, 2, 3, 4])
    for _ in range(5):
        core.step(None)
    before = core.sheep
    mask = np.array([False, True, False, True])
    core.reset([7, 8], mask)
    after = core.sheep
    np.testing.assert_array_equal(after[~mask], before[~mask])
    assert core.steps.tolist() == [5, 0, 5, 0]
    assert core.seeds.tolist() == [1, 7, 3, 8]
    sheep, dogs, _, _, _ = initial_state(SMALL, 8)
    np.testing.assert_array_equal(after[3], sheep)
    np.testing.assert_array_equal(core.dogs[3], dogs)


def test_velocity_action_moves_the_dog_by_s_beta_times_the_action_clipped_to_the_unit_disc():
    core = HerdingCore(SMALL, 3)
    core.reset([0, 1, 2])
    start = core.dogs
    acts = np.array([[[0.3, -0.4]], [[3.0, 4.0]], [[0.0, 0.0]]])
    core.step(acts)
    moved = core.dogs - start
    s = SMALL.dog_speed
    np.testing.assert_allclose(moved[0, 0], [0.3 * s, -0.4 * s], atol=1e-12)
    np.testing.assert_allclose(moved[1, 0], [0.6 * s, 0.8 * s], atol=1e-12)  # (3, 4) scaled back to length 1
    np.testing.assert_allclose(moved[2, 0], [0.0, 0.0], atol=0)
    assert (core.last[:, 0, 2] == MODE_EXTERNAL).all()


def test_target_action_walks_at_s_beta_and_stops_on_the_target():
    core = HerdingCore(SMALL, 1, action="target")
    core.reset([0])
    size, s = SMALL.arena.size, SMALL.dog_speed
    dog = core.dogs[0, 0]
    goal = dog + np.array([0.5 * s, 0.0])  # within reach: lands on it
    core.step((goal / size - 0.5)[None, None])
    np.testing.assert_allclose(core.dogs[0, 0], goal, atol=1e-9)
    far = np.array([0.0, 0.0])  # the field's corner (-1/2, -1/2): one step of length S_beta towards it
    before = core.dogs[0, 0]
    core.step(np.array([[[-0.5, -0.5]]]))
    step = core.dogs[0, 0] - before
    assert math.isclose(np.linalg.norm(step), s, rel_tol=1e-9)
    np.testing.assert_allclose(step / s, (far - before) / np.linalg.norm(far - before), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(ax=st.floats(-1e6, 1e6), ay=st.floats(-1e6, 1e6))
def test_an_external_dog_never_steps_further_than_s_beta_nor_leaves_the_grown_field(ax, ay):
    core = _one_env()
    core.reset([3])
    start = core.dogs[0, 0]
    core.step(np.array([[[ax, ay]]]))
    end = core.dogs[0, 0]
    assert np.linalg.norm(end - start) <= SMALL.dog_speed * (1 + 1e-9)
    assert (end >= 0).all() and (end <= SMALL.arena.size).all()


@functools.cache
def _one_env() -> HerdingCore:
    return HerdingCore(SMALL, 1)


def test_control_mask_mixes_actions_and_the_strategy():
    """Dogs outside the mask move exactly where the strategy would have moved them (expert_positions)."""
    sc = Scenario(n_sheep=12, n_dogs=3, max_steps=400)
    core = HerdingCore(sc, 2)
    core.reset([5, 6])
    for _ in range(3):
        core.step(None)
    predicted = core.expert_positions()
    start = core.dogs
    control = np.array([[True, False, False], [False, False, True]])
    acts = np.zeros((2, 3, 2))
    acts[..., 0] = 1.0
    core.step(acts, control)
    now = core.dogs
    np.testing.assert_allclose(now[~control], predicted[~control], rtol=0, atol=1e-9)
    np.testing.assert_allclose(now[control] - start[control], [[sc.dog_speed, 0.0]] * 2, atol=1e-9)


def test_expert_positions_predict_the_next_strategy_step():
    core = HerdingCore(Scenario(n_sheep=30, n_dogs=2, density=0.03, max_steps=400), 3)
    core.reset([10, 11, 12])
    for _ in range(20):
        predicted = core.expert_positions()
        core.step(None)
        np.testing.assert_allclose(core.dogs, predicted, rtol=0, atol=1e-9)


def test_expert_velocity_actions_move_the_dog_where_the_strategy_would_within_s_beta():
    """Where the strategy's next step is no longer than S_beta, its velocity action, fed back, lands the dog on
    the strategy's position (to float32 precision: actions are float32); longer steps (the circular path puts a
    dog back on its circle) are scaled back to S_beta, in the strategy's direction."""
    sc = Scenario(n_sheep=10, max_steps=2000)
    core = HerdingCore(sc, 16)
    core.reset(list(range(16)))
    seen_short = seen_long = 0
    for _ in range(40):
        start, predicted, acts = core.dogs, core.expert_positions(), core.expert_actions()
        core.step(acts)
        want = predicted - start
        got = core.dogs - start
        length = np.linalg.norm(want, axis=-1)
        lo, hi = -sc.arena.size / 2, 1.5 * sc.arena.size  # an action never takes a dog beyond the grown field
        reach = start + want * np.minimum(1, sc.dog_speed / length)[..., None]
        inside = ((predicted > lo) & (predicted < hi) & (reach > lo) & (reach < hi)).all(axis=-1)
        short = (length <= sc.dog_speed) & inside
        np.testing.assert_allclose(got[short], want[short], atol=1e-5 * sc.dog_speed)
        long = (length > sc.dog_speed) & inside & ~core.ended[:, None]
        np.testing.assert_allclose(np.linalg.norm(got[long], axis=-1), sc.dog_speed, rtol=1e-5)
        np.testing.assert_allclose(got[long], want[long] * (sc.dog_speed / length[long])[:, None], atol=1e-5)
        seen_short += int(short.sum())
        seen_long += int(long.sum())
    assert seen_short > 0 and seen_long > 0


def test_waypoint_actions_move_the_dogs_as_the_strategy_moves_them_towards_their_targets():
    """A waypoint action at the strategy's own target P* lands each dog where the strategy would move it (Eq. 3
    and the circular path, with the step's own draws) up to the rounding of the normalisation, for every dog
    under control (the others follow the strategy), including the steps longer than S_beta that a straight
    walk cannot make."""
    sc = Scenario(n_sheep=20, n_dogs=3, density=0.03, max_steps=400)
    core = HerdingCore(sc, 4, action="waypoint")
    core.reset([3, 4, 5, 6])
    control = np.array([[True, True, True], [True, False, True], [False, True, False], [True, True, True]])
    lo, hi = -sc.arena.size / 2, 1.5 * sc.arena.size
    longer = 0
    for _ in range(60):
        start, predicted = core.dogs, core.expert_positions()
        waypoints = core.expert_targets() / core.size - 0.5
        core.step(waypoints, control)
        inside = ((predicted > lo) & (predicted < hi)).all(axis=-1) & ~core.ended[:, None]
        np.testing.assert_allclose(core.dogs[inside], predicted[inside], rtol=0, atol=1e-9)
        assert (core.last[..., 2][control] == MODE_EXTERNAL).all()
        longer += int((np.linalg.norm(predicted - start, axis=-1)[control & inside] > 1.05 * sc.dog_speed).sum())
    assert longer > 0


def test_waypoint_expert_herds_as_the_model_and_far_better_than_through_velocity_actions():
    """Its float32 waypoint actions round the targets, so runs part from simulate's after a while, but the
    expert herds as the model does: on 30 seeds of 10 sheep (P1, ratio 1.5) within 3 runs of simulate's
    successes, while through velocity actions (held to S_beta) it loses most runs (docs/environments.md#actions)."""
    sc = Scenario(n_sheep=10, speed_ratio=1.5, pattern="P1", max_steps=2000)
    seeds = list(range(30))
    model = int(simulate(sc, seeds).success.sum())
    rates = {}
    for action in ("waypoint", "velocity"):
        core = HerdingCore(sc, len(seeds), action=action)
        core.reset(seeds)
        while not core.ended.all():
            core.step(core.expert_actions())
        rates[action] = int(core.success.sum())
    assert model >= 25
    assert abs(rates["waypoint"] - model) <= 3
    assert rates["velocity"] <= model - 10


def test_waypoint_of_a_strategy_without_a_walk_is_a_straight_walk():
    """Strömbom's shepherd defines no walk: its waypoint actions move the dog as target actions do."""
    sc = Scenario(n_sheep=12, strategy="strombom", max_steps=400)
    cores = {kind: HerdingCore(sc, 3, action=kind) for kind in ("target", "waypoint")}
    rng = np.random.default_rng(0)
    for core in cores.values():
        core.reset([0, 1, 2])
    for _ in range(30):
        acts = rng.uniform(-1, 1, size=(3, 1, 2))
        for core in cores.values():
            core.step(acts)
        np.testing.assert_array_equal(cores["target"].dogs, cores["waypoint"].dogs)
        np.testing.assert_array_equal(cores["target"].sheep, cores["waypoint"].sheep)


def test_repeat_holds_the_action_and_stops_at_the_end_of_an_episode():
    core = HerdingCore(Scenario(n_sheep=10, max_steps=7), 2)
    core.reset([0, 1])
    taken = core.step(np.zeros((2, 1, 2)), repeat=5)
    assert taken.tolist() == [5, 5]
    taken = core.step(np.zeros((2, 1, 2)), repeat=5)
    assert taken.tolist() == [2, 2]
    assert core.truncated.all() and not core.terminated.any()
    assert core.step(np.zeros((2, 1, 2))).tolist() == [0, 0]  # an ended episode waits for its reset


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda c: c.step(np.zeros((2, 2))), "actions has shape"),
        (lambda c: c.step(np.full((2, 1, 2), np.nan)), "not finite"),
        (lambda c: c.step(np.zeros((2, 1, 2)), control=np.ones((2, 2), bool)), "control must be"),
        (lambda c: c.step(None, control=np.ones((2, 1), bool)), "control without actions"),
        (lambda c: c.step(np.zeros((2, 1, 2)), repeat=0), "repeat"),
        (lambda c: c.reset([1]), "seeds: 1 seeds for 2"),
        (lambda c: c.reset([1, -1]), "seeds=-1"),
        (lambda c: c.reset([1], np.array([1, 0])), "mask must be a bool array"),
    ],
)
def test_bad_input_names_the_argument(call, match):
    core = HerdingCore(SMALL, 2)
    core.reset([0, 1])
    with pytest.raises(ValueError, match=match):
        call(core)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"action": "force"}, "action='force'"),
        ({"dtype": "float16"}, "dtype"),
        ({"threads": 0}, "threads"),
    ],
)
def test_bad_core_settings_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HerdingCore(SMALL, **kwargs)


def test_bad_observation_settings_name_the_argument():
    with pytest.raises(ValueError, match="observation='pixels'"):
        Observation("pixels")
    with pytest.raises(ValueError, match="k_nearest"):
        Observation("features", k_nearest=0)
    with pytest.raises(ValueError, match="grid_size"):
        Observation("grid", grid_size=2)


# --- observations -------------------------------------------------------------------------------------------


def test_features_have_a_size_independent_of_n_and_say_what_they_claim():
    shapes = set()
    for n in (3, 10, 50):
        core = HerdingCore(Scenario(n_sheep=n, n_dogs=2, max_steps=100), 1)
        core.reset([4])
        obs = Observation("features", k_nearest=5).compute(core)
        shapes.add(obs.shape)
        assert obs.dtype == np.float32 and (np.abs(obs) <= 1).all()
    assert shapes == {(1, 2, observe.feature_size(5, 2))}
    # the last core (N = 50): check the slots against the state
    size = core.size
    row = obs[0, 0]
    dog = core.dogs[0, 0]
    sheep = core.sheep[0]
    centre = sheep.mean(axis=0)
    np.testing.assert_allclose(row[observe.F_X : observe.F_Y + 1], dog / size - 0.5, atol=1e-6)
    np.testing.assert_allclose(row[observe.F_CX : observe.F_CY + 1], (centre - dog) / size, atol=1e-6)
    np.testing.assert_allclose(row[observe.F_GX : observe.F_GY + 1], (np.array(core.goal) - dog) / size, atol=1e-6)
    near = np.argsort(np.linalg.norm(sheep - dog, axis=1), kind="stable")[:5]
    got = row[observe.N_FIXED : observe.N_FIXED + 10].reshape(5, 2)
    np.testing.assert_allclose(got, (sheep[near] - dog) / size, atol=1e-6)
    other = row[observe.N_FIXED + 10 :]
    np.testing.assert_allclose(other, (core.dogs[0, 1] - dog) / size, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 40),
    k=st.integers(1, 12),
    n_dogs=st.integers(1, 3),
    seed=st.integers(0, 2**32 - 1),
)
def test_features_nearest_sheep_are_a_stable_sort_of_the_distances(n, k, n_dogs, seed):
    # integer positions on a small lattice: exact squared distances, and many ties, which go by sheep index
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 6, (2, n)).astype(np.float64)
    y = rng.integers(0, 6, (2, n)).astype(np.float64)
    bx = rng.integers(0, 6, (2, n_dogs)).astype(np.float64)
    by = rng.integers(0, 6, (2, n_dogs)).astype(np.float64)
    out = np.zeros((2, n_dogs, observe.feature_size(k, n_dogs)), dtype=np.float32)
    size = 8.0
    observe.features(x, y, bx, by, bx, by, size, 1.5, 4.0, 4.0, 1.0, k, out)
    for e in range(2):
        for j in range(n_dogs):
            d2 = (x[e] - bx[e, j]) ** 2 + (y[e] - by[e, j]) ** 2
            near = np.argsort(d2, kind="stable")[:k]
            near = np.concatenate([near, np.repeat(near[-1:], k - len(near))])
            want = np.stack([x[e, near] - bx[e, j], y[e, near] - by[e, j]], axis=-1) / size
            got = out[e, j, observe.N_FIXED : observe.N_FIXED + 2 * k].reshape(k, 2)
            np.testing.assert_array_equal(got, want.astype(np.float32))


def test_features_repeat_the_last_sheep_when_n_is_below_k():
    core = HerdingCore(Scenario(n_sheep=2, max_steps=100), 1)
    core.reset([0])
    row = Observation("features", k_nearest=4).compute(core)[0, 0]
    near = row[observe.N_FIXED :].reshape(4, 2)
    np.testing.assert_array_equal(near[2], near[1])
    np.testing.assert_array_equal(near[3], near[1])


def test_positions_hold_every_agent_and_the_goal():
    sc = Scenario(n_sheep=7, n_dogs=2, max_steps=100)
    core = HerdingCore(sc, 2)
    core.reset([0, 1])
    obs = Observation("positions").compute(core)
    assert obs.shape == (2, 7 + 2 + 1, 4)
    np.testing.assert_allclose(obs[:, :7, :2], core.sheep / sc.arena.size - 0.5, atol=1e-6)
    np.testing.assert_allclose(obs[:, 7:9, :2], core.dogs / sc.arena.size - 0.5, atol=1e-6)
    np.testing.assert_allclose(obs[:, 9, 2], sc.arena.goal_radius / sc.arena.size, atol=1e-6)


def test_grid_draws_sheep_dogs_obstacles_and_goal_where_they_are():
    sc = Scenario(n_sheep=20, density=0.02, max_steps=100)
    core = HerdingCore(sc, 1)
    core.reset([2])
    img = Observation("grid", grid_size=50).compute(core)[0]  # one cell per unit of the 50 x 50 field
    assert img.shape == (50, 50, 4) and img.dtype == np.uint8
    cells = np.floor(core.sheep[0]).astype(int)
    assert ((cells >= 0) & (cells < 50)).all()  # at the start every sheep is on the field
    count = np.zeros((50, 50), dtype=int)
    np.add.at(count, (cells[:, 1], cells[:, 0]), 1)
    np.testing.assert_array_equal(img[..., observe.G_SHEEP], np.minimum(255, 64 * count))
    dx, dy = np.floor(core.dogs[0, 0]).astype(int)
    assert img[dy, dx, observe.G_DOGS] == 255
    obstacles = np.floor(core.obstacles[0]).astype(int)
    on_field = obstacles[((obstacles >= 0) & (obstacles < 50)).all(axis=1)]
    assert len(on_field) > 0
    drawn = np.zeros((50, 50), dtype=bool)
    drawn[on_field[:, 1], on_field[:, 0]] = True
    np.testing.assert_array_equal(img[..., observe.G_OBSTACLES] == 255, drawn)
    goal_cells = int((img[..., observe.G_GOAL] == 255).sum())
    half_disc = math.pi * sc.arena.goal_radius**2 / 2  # the goal sits on the field's edge: half of it is inside
    assert abs(goal_cells - half_disc) < 0.1 * half_disc


# --- rewards -------------------------------------------------------------------------------------------------


def _transition(core: HerdingCore, taken: np.ndarray, was: np.ndarray) -> Transition:
    return Transition(core, taken, core.success & ~was, core.prev_x, core.prev_y, core.prev_bx, core.prev_by,
                      core.prev_goal_distance.copy(), core.goal_distance.copy())  # fmt: skip


def _mean_goal_distance(sheep: np.ndarray, goal, radius: float, cap: float) -> np.ndarray:
    return np.clip(np.linalg.norm(sheep - np.asarray(goal), axis=-1) - radius, 0, cap).mean(axis=-1)


def test_default_reward_is_progress_plus_bonus_minus_step_cost():
    sc = Scenario(n_sheep=10, n_dogs=2, max_steps=2000)
    core = HerdingCore(sc, 4)
    core.reset([0, 1, 2, 3])
    params = RewardParams(progress=2.0, success_bonus=5.0, step_cost=0.1, distance_cap=0.3)
    team = DefaultReward(params)
    per_dog = DefaultReward(RewardParams(2.0, 5.0, 0.1, distance_cap=0.3, per_dog=True))
    cap = 0.3 * sc.arena.size
    seen_success = False
    while not core.ended.all():
        before = _mean_goal_distance(core.sheep, core.goal, core.goal_radius, cap)
        was = core.success.copy()
        taken = core.step(None, repeat=3)
        after = _mean_goal_distance(core.sheep, core.goal, core.goal_radius, cap)
        t = _transition(core, taken, was)
        want = 2.0 * (before - after) / sc.sheep.speed + 5.0 * (core.success & ~was) - 0.1 * taken
        want = np.where(taken > 0, want, 0.0)
        np.testing.assert_allclose(team(t), want, atol=1e-9)
        dogs = per_dog(t)
        assert dogs.shape == (4, 2)
        bonus = np.where(taken > 0, 5.0 * (core.success & ~was) - 0.1 * taken, 0.0)
        np.testing.assert_allclose(dogs.sum(axis=1) - 2 * bonus, want - bonus, atol=1e-9)
        seen_success |= bool((core.success & ~was).any())
    assert seen_success


def test_a_step_records_the_sheep_before_it_and_the_goal_distances_for_every_environment():
    """prev_x, prev_y are the sheep before the call (not before its last repeat), for the environments that moved
    and for those held back or ended; goal_distance is measured after the call, prev_goal_distance before it."""
    sc = Scenario(n_sheep=12, max_steps=40)
    core = HerdingCore(sc, 5)
    core.reset([0, 1, 2, 3, 4])
    core.step(None, repeat=38, active=np.array([True, True, True, True, False]))  # 0-3 near their cap, 4 fresh
    rng = np.random.default_rng(1)
    for repeat in (1, 3, 1):
        before = core.sheep.copy()
        gd_before = _mean_goal_distance(before, core.goal, core.goal_radius, np.inf)
        active = np.array([True, False, True, True, True])
        taken = core.step(rng.uniform(-1, 1, (5, 1, 2)), repeat=repeat, active=active)
        np.testing.assert_array_equal(np.stack([core.prev_x, core.prev_y], axis=-1), before)
        np.testing.assert_allclose(core.prev_goal_distance, gd_before, rtol=1e-12)
        np.testing.assert_allclose(
            core.goal_distance, _mean_goal_distance(core.sheep, core.goal, core.goal_radius, np.inf), rtol=1e-12
        )
        assert taken[1] == 0 and (taken[[0, 2, 3, 4]] > 0).any()
    assert core.ended[[0, 2, 3]].all()  # past their cap: they stopped, and were still recorded


def test_reward_params_are_validated():
    with pytest.raises(ValueError, match="step_cost"):
        RewardParams(step_cost=-1.0)


def test_set_scenario_and_set_obstacles_keep_the_state_and_reproduce_simulate_when_unchanged():
    """Setting the very scenario and obstacles again between steps changes nothing: still simulate, bit for bit."""
    sc = Scenario(n_sheep=25, n_dogs=2, density=0.02, dog_start="box", max_steps=300)
    ref = simulate(sc, [3, 4])
    core = HerdingCore(sc, 2)
    core.reset([3, 4])
    while not core.ended.all():
        core.set_scenario(sc.replace(speed_ratio=sc.speed_ratio))
        core.set_obstacles(core.obstacles)
        core.step()
    np.testing.assert_array_equal(core.steps, ref.steps)
    np.testing.assert_array_equal(core.success, ref.success)


def test_set_scenario_applies_from_the_next_step_and_refuses_a_new_shape():
    sc = Scenario(n_sheep=20, max_steps=500)
    core = HerdingCore(sc, 1)
    core.reset(0)
    core.step(repeat=5)
    before = core.sheep.copy()
    core.set_scenario(sc.replace(**{"speed_ratio": 4.0, "arena.goal_x": 5.0, "arena.goal_y": 5.0}))
    np.testing.assert_array_equal(core.sheep, before)  # the state is kept
    assert core.dog_speed == 4.0 and core.goal == (5.0, 5.0) and core.steps[0] == 5
    assert core.goal_distance[0] == pytest.approx(
        np.maximum(np.hypot(before[0, :, 0] - 5, before[0, :, 1] - 5) - 10, 0).mean()
    )
    core.set_scenario(sc.replace(max_steps=3))  # a cap below the present step ends the episode, truncated
    assert core.truncated[0] and core.step()[0] == 0
    for change in ({"n_sheep": 21}, {"n_dogs": 2}, {"model": "strombom"}, {"strategy": "strombom"}):
        with pytest.raises(ValueError, match="make a new HerdingCore"):
            core.set_scenario(sc.replace(**change))


def _assert_grids_are_built_from_the_obstacles(core: HerdingCore) -> None:
    for e in range(core.num_envs):
        x0, y0, ncx, ncy, start, gx, gy = build_grid(core.ox[e], core.oy[e], core.rows.world[e, W_CELL])
        assert (core.grid_origin[e].tolist(), core.grid_shape[e].tolist()) == ([x0, y0], [ncx, ncy]), e
        np.testing.assert_array_equal(core.grid_start[e, : start.shape[0]], start)
        np.testing.assert_array_equal(core.grid_x[e], gx)
        np.testing.assert_array_equal(core.grid_y[e], gy)


def test_the_kept_obstacle_grids_follow_every_change_of_the_obstacles():
    """The core keeps each environment's grid (built once, not at every step): it must be the grid of the
    obstacles as they are after a reset (of all, or of some), set_obstacles (a new count, one set needing far
    more cells than the others) and set_scenario (a new obstacle range, so a new cell)."""
    sc = Scenario(n_sheep=20, density=0.02)
    core = HerdingCore(sc, 3)
    core.reset([0, 1, 2])
    _assert_grids_are_built_from_the_obstacles(core)
    core.step()
    core.reset([7], mask=np.array([False, True, False]))
    _assert_grids_are_built_from_the_obstacles(core)
    spread = np.array([[[10.0, 10.0], [12.0, 11.0]], [[0.0, 0.0], [240.0, 230.0]], [[50.0, 60.0], [50.5, 60.5]]])
    core.set_obstacles(spread)
    assert core.grid_start.shape[1] > 100  # widened for the environment whose obstacles lie far apart
    _assert_grids_are_built_from_the_obstacles(core)
    core.set_obstacles(np.zeros((0, 2)))
    _assert_grids_are_built_from_the_obstacles(core)
    core.reset([0, 1, 2])
    core.set_scenario(sc.replace(**{"sheep.obstacle_range": 7.0}))
    _assert_grids_are_built_from_the_obstacles(core)


def test_grids_too_large_to_keep_are_built_at_every_step_with_the_same_runs(monkeypatch):
    """Past the kept grids' memory limit the core keeps none and each step builds its grid, as run_env does:
    the very same runs."""
    sc = Scenario(n_sheep=30, n_dogs=2, density=0.03, max_steps=150)
    kept = HerdingCore(sc, 3)
    kept.reset([5, 6, 7])
    monkeypatch.setattr("shepherding.envs.core.MAX_KEPT_GRID_BYTES", 0)
    built = HerdingCore(sc, 3)
    built.reset([5, 6, 7])
    assert kept.kept_grids and not built.kept_grids
    while not kept.ended.all():
        kept.step()
        built.step()
    ref = simulate(sc, [5, 6, 7])
    for core in (kept, built):
        np.testing.assert_array_equal(core.steps, ref.steps)
        np.testing.assert_array_equal(core.success, ref.success)
    np.testing.assert_array_equal(kept.sheep, built.sheep)
    monkeypatch.setattr("shepherding.envs.core.MAX_KEPT_GRID_BYTES", 1 << 30)
    built.reset([8], mask=np.array([False, True, False]))  # within the limit again: every grid is kept
    assert built.kept_grids
    _assert_grids_are_built_from_the_obstacles(built)


def test_set_obstacles_changes_the_count_and_reset_restores_the_scenario_s():
    sc = Scenario(n_sheep=20, density=0.01)
    core = HerdingCore(sc, 2)
    core.reset([0, 1])
    core.set_obstacles([[20.0, 20.0]])
    assert core.n_obstacles == 1 and core.obstacles.shape == (2, 1, 2)
    core.step()
    with pytest.raises(ValueError, match="reset every environment at once"):
        core.reset([5], mask=np.array([True, False]))
    core.reset([0, 1])
    assert core.n_obstacles == sc.n_obstacles == 25
    for bad, match in (([[1.0, 2.0, 3.0]], "expected"), ([[np.nan, 1.0]], "not finite"), ([[1e7, 0.0]], "within")):
        with pytest.raises(ValueError, match=match):
            core.set_obstacles(bad)
