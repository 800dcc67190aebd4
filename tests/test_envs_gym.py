"""The Gymnasium environments: the official checkers, the native vector env against SyncVectorEnv, autoreset
modes, seeds, rendering and bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.utils.env_match import check_environments_match
from gymnasium.vector import AutoresetMode, VectorEnv

import shepherding  # noqa: F401  (registers shepherding/Herding-v0)
from shepherding import Scenario, simulate
from shepherding.envs import ENV_ID, HerdingEnv, HerdingVectorEnv
from shepherding.simulate import initial_state

SMALL = dict(n_sheep=10, max_steps=40)


@pytest.mark.parametrize("observation", ["features", "positions", "grid"])
@pytest.mark.parametrize("action", ["velocity", "target", "waypoint"])
def test_gymnasium_check_env_passes(observation, action):
    env = gym.make(ENV_ID, observation=observation, action=action, render_mode="rgb_array", **SMALL)
    check_env(env.unwrapped)


def test_make_vec_vector_entry_point_is_a_native_vector_env():
    env = gym.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", **SMALL)
    assert isinstance(env.unwrapped, HerdingVectorEnv) and isinstance(env, VectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = env.reset(seed=3)
    assert obs.shape == (8, 24) and env.observation_space.contains(obs)
    assert info["steps"].tolist() == [0] * 8 and info["_steps"].all()
    same = gym.make_vec(
        ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", autoreset_mode="same_step", **SMALL
    )
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
@pytest.mark.parametrize("observation", ["features", "grid"])
def test_environments_match_sync_vector_env(mode, observation):
    kw = dict(SMALL, max_steps=25, observation=observation)
    native = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    sync = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kw)
    check_environments_match(native, sync, num_steps=120, seed=11, info_comparison="equivalence")


@pytest.mark.parametrize("action", ["target", "waypoint"])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_native_vector_env_steps_as_sync_vector_env_does_with_many_envs(mode, action):
    """check_environments_match needs one environment (it tests ``terminated`` as a truth value); with eight,
    compare every output of every step, through episodes that end (success and the cap) and autoresets."""
    kw = dict(n_sheep=10, max_steps=80, action=action)
    native = gym.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    sync = gym.make_vec(ENV_ID, num_envs=8, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kw)
    a, b = native.reset(seed=5), sync.reset(seed=5)
    assert data_equivalence(a, b)
    native.action_space.seed(1)
    ended = 0
    for _ in range(200):
        act = native.action_space.sample()
        out_a, out_b = native.step(act), sync.step(act)
        for x, y in zip(out_a, out_b, strict=True):
            assert data_equivalence(x, y)
        ended += int(out_a[2].sum() + out_a[3].sum())
    assert ended >= 8


def test_expert_driven_vector_env_succeeds_and_reports_success():
    env = HerdingVectorEnv(num_envs=4, n_sheep=10, max_steps=2000, action="target")
    env.reset(seed=0)
    succeeded = np.zeros(4, dtype=bool)
    for _ in range(600):
        _, _, terminated, _, info = env.step(env.expert_actions())
        succeeded |= terminated
        assert (info["success"] == terminated).all() or not terminated.any()
    assert succeeded.any()


def test_reset_seed_is_the_run_seed_of_simulate():
    env = HerdingEnv(n_sheep=10, observation="positions")
    env.reset(seed=42)
    sheep, dogs, _, _, _ = initial_state(env.scenario, 42)
    np.testing.assert_array_equal(env.core.sheep[0], sheep)
    np.testing.assert_array_equal(env.core.dogs[0], dogs)
    vec = HerdingVectorEnv(num_envs=3, n_sheep=10)
    vec.reset(seed=40)
    assert vec.core.seeds.tolist() == [40, 41, 42]
    np.testing.assert_array_equal(vec.core.sheep[2], sheep)


def test_reset_mask_resets_only_those_environments():
    env = HerdingVectorEnv(num_envs=4, **SMALL)
    env.reset(seed=0)
    env.step(np.zeros((4, 2), dtype=np.float32))
    mask = np.array([True, False, False, True])
    _, info = env.reset(seed=[7, None, None, 9], options={"reset_mask": mask})
    assert env.core.steps.tolist() == [0, 1, 1, 0]
    assert env.core.seeds.tolist() == [7, 1, 2, 9]
    assert info["_steps"].tolist() == mask.tolist()


def test_info_holds_the_run_metrics_and_the_episode_ends_at_the_cap():
    env = HerdingEnv(n_sheep=10, max_steps=12, action_repeat=5)
    env.reset(seed=0)
    steps = []
    while True:
        _, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        steps.append(info["steps"])
        assert isinstance(reward, float) and 0.0 <= info["fraction_in_goal"] <= 1.0
        if terminated or truncated:
            break
    assert steps == [5, 10, 12] and truncated and not info["success"]


def test_render_draws_the_frames_of_animate():
    from shepherding.viz.video import frame_image

    env = HerdingEnv(n_sheep=10, render_mode="rgb_array")
    env.reset(seed=1)
    first = env.render()
    for _ in range(10):
        env.step(env.expert_action())
    frame = env.render()
    assert frame.shape == (640, 800, 3) and frame.dtype == np.uint8
    assert not np.array_equal(first, frame)
    traj = env.unwrapped.trajectory()
    assert traj.steps == 10 and traj.sheep.shape == (11, 10, 2)
    np.testing.assert_array_equal(frame, frame_image(traj, -1))
    # the same run recorded by simulate draws the same first frame
    recorded = simulate(Scenario(n_sheep=10), [1], record=True).trajectories[0]
    np.testing.assert_array_equal(first, frame_image(_first(recorded), 0))


def _first(traj):
    """A recorded run cut to its start, before any decision (no target, no chased sheep)."""
    from dataclasses import replace

    return replace(traj, sheep=traj.sheep[:1], dogs=traj.dogs[:1], modes=np.full((1, 1), -1, np.int8),
                   targets=traj.dogs[:1], chased=np.full((1, 1), -1, np.int32), steps=0, success=False)  # fmt: skip


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: HerdingEnv(observation="pixels", **SMALL), "observation='pixels'"),
        (lambda: HerdingEnv(action="force", **SMALL), "action='force'"),
        (lambda: HerdingEnv(render_mode="human", **SMALL), "render_mode"),
        (lambda: HerdingEnv(reward="big", **SMALL), "reward must be"),
        (lambda: HerdingEnv(reward={"per_dog": True}, **SMALL), "per_dog"),
        (lambda: HerdingEnv(action_repeat=0, **SMALL), "action_repeat"),
        (lambda: HerdingVectorEnv(num_envs=0, **SMALL), "num_envs"),
        (lambda: HerdingVectorEnv(num_envs=2, autoreset_mode="disabled", **SMALL), "autoreset_mode"),
        (lambda: HerdingEnv(n_sheep=0), "n_sheep"),
    ],
)
def test_bad_settings_raise_a_clear_error(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_unknown_keyword_is_named():
    with pytest.raises(TypeError, match="n_sheeps"):
        HerdingEnv(n_sheeps=10)


def test_bad_actions_name_the_argument():
    env = HerdingEnv(**SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action has shape \(3,\); expected \(2,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="action holds a value that is not finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="action must be an array of numbers"):
        env.step("left")
    multi = HerdingEnv(n_dogs=3, **SMALL)
    multi.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected \(3, 2\) \(n_dogs=3"):
        multi.step(np.zeros(2))
    vec = HerdingVectorEnv(num_envs=4, **SMALL)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions has shape \(3, 2\); expected \(4, 2\)"):
        vec.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="not finite"):
        vec.step(np.full((4, 2), np.inf))


def test_a_user_reward_function_replaces_the_default():
    def spread(t):  # reward keeping the flock tight: minus the mean distance to its centre
        sheep = t.core.sheep
        return -np.linalg.norm(sheep - sheep.mean(axis=1, keepdims=True), axis=-1).mean(axis=1)

    env = HerdingVectorEnv(num_envs=2, reward=spread, **SMALL)
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros((2, 2), dtype=np.float32))
    sheep = env.core.sheep
    np.testing.assert_allclose(reward, -np.linalg.norm(sheep - sheep.mean(1, keepdims=True), axis=-1).mean(1))
    bad = HerdingVectorEnv(num_envs=2, reward=lambda t: np.zeros(5), **SMALL)
    bad.reset(seed=0)
    with pytest.raises(ValueError, match=r"returned shape \(5,\)"):
        bad.step(np.zeros((2, 2), dtype=np.float32))
