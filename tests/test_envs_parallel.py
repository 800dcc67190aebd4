"""The PettingZoo environment (shepherding.envs.parallel): PettingZoo's own API and seed tests for 1, 3 and 10
dogs, the team and per-dog rewards, the global state, the errors, and the strategy as an expert.

Every environment here is the default El-Fiqi model and strategy (one compiled kernel) with a few sheep and a
short step cap, so episodes end inside the tests.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from shepherding.envs import HerdingEnv, HerdingParallelEnv, RewardParams, parallel_env

SMALL = {"n_sheep": 12, "max_steps": 60, "threads": 1}
BONUS, COST = RewardParams().success_bonus, RewardParams().step_cost


def make(n_dogs: int = 3, **kw) -> HerdingParallelEnv:
    return parallel_env(**{**SMALL, "n_dogs": n_dogs, **kw})


def pettingzoo_warnings(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if "pettingzoo" in w.filename]


@pytest.mark.parametrize("n_dogs", [1, 3, 10])
def test_pettingzoo_api_and_seed_tests(n_dogs: int) -> None:
    env = make(n_dogs)
    assert env.possible_agents == [f"dog_{j}" for j in range(n_dogs)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=100)  # > max_steps: every episode runs to its truncation
        parallel_seed_test(lambda: make(n_dogs), num_cycles=100)
    assert pettingzoo_warnings(caught) == []
    assert env.agents == []  # the last episode was truncated at the cap


def test_pettingzoo_api_with_waypoint_actions() -> None:
    """The third action kind behind the same API (three dogs, the El-Fiqi walk with dog-dog repulsion)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(make(3, action="waypoint"), num_cycles=100)
        parallel_seed_test(lambda: make(3, action="waypoint"), num_cycles=100)
    assert pettingzoo_warnings(caught) == []


def test_spaces_observations_and_truncation() -> None:
    env = make(3)
    obs, infos = env.reset(seed=1)
    for a in env.possible_agents:
        assert env.observation_space(a) is env.observation_space(a)
        assert env.action_space(a).shape == (2,) and env.action_space(a).dtype == np.float32
        assert env.observation_space(a).contains(obs[a])
        assert set(infos[a]) == {"steps", "success", "fraction_in_goal"} and infos[a]["steps"] == 0
    # features: each dog its own row
    assert not np.array_equal(obs["dog_0"], obs["dog_1"])
    zero = {a: np.zeros(2, dtype=np.float32) for a in env.agents}
    for t in range(1, SMALL["max_steps"] + 1):
        obs, rew, term, trunc, infos = env.step(zero)
        assert set(obs) == set(rew) == set(term) == set(trunc) == set(infos) == set(env.possible_agents)
        assert infos["dog_2"]["steps"] == t
        assert all(v == (t == SMALL["max_steps"]) for v in trunc.values()) and not any(term.values())
    assert env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})  # nothing asked of an ended episode
    with pytest.raises(ValueError, match=r"dog_0.*done"):
        env.step(zero)


@pytest.mark.parametrize("kind", ["positions", "grid"])
def test_shared_observations(kind: str) -> None:
    env = make(3, observation=kind, grid_size=16)
    obs, _ = env.reset(seed=2)
    whole = env.observation_space("dog_0").shape
    assert whole == ((12 + 3 + 1, 4) if kind == "positions" else (16, 16, 4))
    for a in env.agents:
        assert obs[a].shape == whole and np.array_equal(obs[a], obs["dog_0"])
        assert env.observation_space(a).contains(obs[a])


def test_seeds_are_run_seeds_like_herding_env() -> None:
    env, single = make(3), HerdingEnv(**{**SMALL, "n_dogs": 3})
    env.reset(seed=11)
    single.reset(seed=11)
    assert env.core.seeds[0] == single.core.seeds[0] == 11
    np.testing.assert_array_equal(env.core.sheep, single.core.sheep)
    env.reset()
    single.reset()  # no seed: a run seed drawn from the generator reset(seed=11) seeded
    assert env.core.seeds[0] == single.core.seeds[0]


def test_expert_actions_reach_success_and_per_dog_rewards_add_up() -> None:
    """The strategy's actions driven through step move the dogs and herd the flock (seed 0 succeeds); a per-dog
    env given the same actions from the same seed stays in step, and its rewards add up to the team reward plus
    (M - 1) times the bonus and the step cost (rewards.py)."""
    kw = {"max_steps": 200}
    team, per = make(3, **kw), make(3, reward_mode="per_dog", **kw)
    team.reset(seed=0)
    per.reset(seed=0)
    start = team.core.dogs.copy()
    m = team.core.n_dogs
    while team.agents:
        acts = team.expert_actions()
        assert set(acts) == set(team.agents) and all(a.shape == (2,) and a.dtype == np.float32 for a in acts.values())
        _, r_team, term, trunc, infos = team.step(acts)
        _, r_per, term_p, _, _ = per.step(acts)
        assert term == term_p
        assert len(set(r_team.values())) == 1  # one team reward for every dog
        extra = (m - 1) * (BONUS * term["dog_0"] - COST)
        assert sum(r_per.values()) == pytest.approx(r_team["dog_0"] + extra, abs=1e-9)
    assert not np.allclose(team.core.dogs, start)
    assert all(term.values()) and not any(trunc.values())
    assert infos["dog_1"]["success"] and infos["dog_1"]["fraction_in_goal"] == 1.0
    assert r_team["dog_0"] > BONUS - 1
    assert team.agents == per.agents == []


def test_reward_options() -> None:
    env = make(3, reward={"per_dog": True})
    assert env._per_dog
    assert make(3, reward=RewardParams(per_dog=True))._per_dog
    with pytest.raises(ValueError, match="reward_mode"):
        make(3, reward={"per_dog": True}, reward_mode="team")
    with pytest.raises(ValueError, match="reward_mode"):
        make(3, reward_mode="each")
    acts = {f"dog_{j}": np.full(2, 0.5) for j in range(3)}
    own = make(3, reward=lambda t: np.arange(3.0)[None, :] + t.steps_taken[:, None])
    own.reset(seed=3)
    assert own.step(acts)[1] == {"dog_0": 1.0, "dog_1": 2.0, "dog_2": 3.0}
    summed = make(3, reward=lambda t: np.arange(3.0)[None, :], reward_mode="team")
    summed.reset(seed=3)
    assert summed.step(acts)[1] == dict.fromkeys(acts, 3.0)
    shared = make(3, reward=lambda t: np.full(1, 7.0))
    shared.reset(seed=3)
    assert shared.step(acts)[1] == dict.fromkeys(acts, 7.0)


def test_state() -> None:
    env = make(3, density=0.02)
    k = env.core.n_obstacles
    assert k > 0
    assert env.state_space.shape == (4 * (12 + 3 + 1) + 2 * k + 2,)
    env.reset(seed=4)
    s0 = env.state()
    assert s0.dtype == np.float32 and env.state_space.contains(s0)
    assert s0[-1] == 0.0  # no step of the cap used yet
    rng = np.random.default_rng(0)
    for _ in range(10):
        env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    s = env.state()
    assert env.state_space.contains(s) and s[-1] == pytest.approx(10 / SMALL["max_steps"])
    np.testing.assert_array_equal(s[4 * 16 : 4 * 16 + 2 * k], s0[4 * 16 : 4 * 16 + 2 * k])  # obstacles stay
    assert not np.array_equal(s, s0)


def test_bad_inputs_name_the_agent_or_argument() -> None:
    env = make(3)
    good = {f"dog_{j}": np.zeros(2) for j in range(3)}
    with pytest.raises(RuntimeError, match="reset"):
        env.step(good)
    env.reset(seed=5)
    with pytest.raises(ValueError, match=r"actions\['dog_1'\] has shape \(3,\)"):
        env.step({**good, "dog_1": np.zeros(3)})
    with pytest.raises(ValueError, match=r"actions\['dog_0'\].*not finite"):
        env.step({**good, "dog_0": [np.nan, 0.0]})
    with pytest.raises(ValueError, match=r"actions\['dog_2'\] must be an array"):
        env.step({**good, "dog_2": "left"})
    with pytest.raises(ValueError, match="'dog_9' is not an agent"):
        env.step({**good, "dog_9": np.zeros(2)})
    with pytest.raises(ValueError, match=r"no action for agent.*dog_2"):
        env.step({a: v for a, v in good.items() if a != "dog_2"})
    with pytest.raises(ValueError, match="actions must be a dict"):
        env.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="agent 'cat'"):
        env.observation_space("cat")
    with pytest.raises(ValueError, match="seed=-1"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="render_mode"):
        make(3, render_mode="human")
    with pytest.raises(TypeError, match="colour"):
        make(3, colour="red")
    assert env.core.steps[0] == 0  # nothing refused was stepped


def test_render() -> None:
    env = make(3, render_mode="rgb_array")
    env.reset(seed=6)
    for _ in range(3):
        env.step(env.expert_actions())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert env.trajectory().steps == 3
    with pytest.warns(UserWarning, match="render_mode"):
        assert make(3).render() is None
