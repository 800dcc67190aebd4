"""The PettingZoo environment: M dogs as M agents of one herding environment (docs/environments.md#pettingzoo).

:class:`HerdingParallelEnv` (``shepherding.envs.parallel_env(n_dogs=3, ...)``) is a
:class:`pettingzoo.ParallelEnv` over a one-environment :class:`~shepherding.envs.core.HerdingCore`: every
dog ``dog_0``, ``dog_1``, ... acts at once, each with its own action, and one kernel step moves them all. It
takes :class:`~shepherding.envs.gym.HerdingEnv`'s keywords and seeds the same way (``reset(seed=s)`` starts the
run ``simulate(scenario, s)`` starts), so a strategy's runs, a Gymnasium agent's and a PettingZoo team's can be
compared seed for seed.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from shepherding.envs.core import check_seed
from shepherding.envs.gym import RecordsEpisode, _Batch, _run_seed
from shepherding.envs.observations import Observation
from shepherding.envs.rewards import DefaultReward, evaluate_reward
from shepherding.scenario import Scenario

REWARD_MODES = ("team", "per_dog")


def agent_name(j: int) -> str:
    """The name of dog ``j`` as an agent."""
    return f"dog_{j}"


class HerdingParallelEnv(RecordsEpisode, ParallelEnv):
    """One herding environment with its M dogs as PettingZoo agents (docs/environments.md#pettingzoo).

    Args:
        scenario, observation, k_nearest, grid_size, action, reward, action_repeat, render_mode, dtype,
            threads, **fields: as for :class:`~shepherding.envs.gym.HerdingEnv` (``n_dogs=3``, ``n_sheep=20``,
            ``max_steps=500``, ...).
        reward_mode: ``"team"`` (every dog gets the team reward), ``"per_dog"`` (each dog its own: the default
            reward credits each sheep's progress to the dog nearest it, see :mod:`shepherding.envs.rewards`), or
            None (default): team, unless ``reward`` asks for per-dog rewards (``RewardParams(per_dog=True)``,
            ``{"per_dog": True}``, or a callable returning (1, M)).

    Each agent's action is a (2,) Box in [-1, 1] of the core's kind (``action``). Its observation is its own
    row (F,) of the ``features`` observation, or the whole shared ``positions`` / ``grid`` observation.
    ``infos[agent]`` holds the run's ``steps``, ``success`` and ``fraction_in_goal``. Every agent terminates on
    success and truncates at the step cap, together; ``agents`` is then empty until :meth:`reset`.

    :meth:`state` is the global state for a centralised critic (:attr:`state_space`, float32 in [-1, 1]):
    the ``positions`` observation (N + M + 1 rows of x, y, vx, vy: sheep, dogs, goal) flattened, then the K
    obstacles' normalised (x, y), then the fraction of the sheep in the goal and the fraction of the step cap
    used; length 4 (N + M + 1) + 2 K + 2.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "herding_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 30,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: Scenario | None = None,
        *,
        observation: Any = "features",
        k_nearest: int | None = None,
        grid_size: int | None = None,
        action: str = "velocity",
        reward: Any = None,
        reward_mode: str | None = None,
        action_repeat: int = 1,
        render_mode: str | None = None,
        dtype: str = "float64",
        threads: int | None = None,
        **fields: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} is not allowed; choose None or 'rgb_array'")
        if reward_mode is not None and reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode={reward_mode!r} is not allowed; choose 'team', 'per_dog' or None")
        self._b = _Batch(1, scenario, observation, k_nearest, grid_size, action, reward, action_repeat, dtype,
                         threads, fields, per_dog_rewards=True)  # fmt: skip
        self.scenario = self._b.scenario
        self.core = self._b.core
        self.render_mode = render_mode
        self._per_dog = self._reward_mode(reward_mode)
        m = self.core.n_dogs
        self.possible_agents: list[str] = [agent_name(j) for j in range(m)]
        self.agents: list[str] = self.possible_agents[:]
        self._index = {a: j for j, a in enumerate(self.possible_agents)}
        obs = self._b.observation
        shape = obs.shape(self.core)
        lo, hi = obs.bounds
        single = shape[1:] if obs.per_dog else shape
        # one space object per agent, returned as is (PettingZoo seeds an agent's space through it)
        self.observation_spaces = {a: spaces.Box(lo, hi, shape=single, dtype=obs.dtype) for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents}
        self._obs = np.zeros((1, *shape), dtype=obs.dtype)
        self._positions = Observation("positions")
        self._pos = np.zeros((1, *self._positions.shape(self.core)), dtype=np.float32)
        k = self.core.n_obstacles
        self.state_space = spaces.Box(-1.0, 1.0, shape=(self._pos[0].size + 2 * k + 2,), dtype=np.float32)
        self._np_random: np.random.Generator | None = None
        self._history: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def _reward_mode(self, mode: str | None) -> bool:
        """Whether rewards are per dog; a default reward is switched to per dog when ``mode`` asks for it."""
        fn = self._b.reward_fn
        if isinstance(fn, DefaultReward):
            if mode == "per_dog" and not fn.params.per_dog:
                self._b.reward_fn = DefaultReward(dataclasses.replace(fn.params, per_dog=True))
            elif mode == "team" and fn.params.per_dog:
                raise ValueError("reward_mode='team' contradicts reward per_dog=True; give one of them")
            return mode == "per_dog" or fn.params.per_dog
        # a callable: per dog unless told "team" (a (B,) result then reaches every dog, a (B, M) one is summed)
        return mode != "team"

    # --- spaces ------------------------------------------------------------------------------------------

    def _agent(self, agent: Any, name: str = "agent") -> int:
        j = self._index.get(agent) if isinstance(agent, str) else None
        if j is None:
            raise ValueError(
                f"{name} {agent!r} is not an agent of this environment ({', '.join(self.possible_agents)})"
            )
        return j

    def observation_space(self, agent: str) -> spaces.Box:
        """The observation space of ``agent`` (the same object on every call)."""
        self._agent(agent)
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The action space of ``agent`` (the same object on every call)."""
        self._agent(agent)
        return self.action_spaces[agent]

    @property
    def np_random(self) -> np.random.Generator:
        """The generator that draws a run seed for ``reset()`` without a seed (seeded by ``reset(seed=s)``)."""
        if self._np_random is None:
            self._np_random, _ = seeding.np_random()
        return self._np_random

    # --- reset and step ----------------------------------------------------------------------------------

    def _observations(self, agents: list[str]) -> dict[str, np.ndarray]:
        o = self._b.observation.compute(self.core, self._obs)[0]
        if self._b.observation.per_dog:
            return {a: o[self._index[a]].copy() for a in agents}
        return {a: o.copy() for a in agents}

    def _infos(self, agents: list[str]) -> dict[str, dict[str, Any]]:
        info = self._b.info()
        return {a: dict(info) for a in agents}

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode with every dog: from run seed ``seed`` (the run ``simulate(scenario, seed)`` makes),
        or, with no seed, from a run seed drawn from the environment's generator; ``options`` is not used."""
        if seed is not None:
            run_seed = check_seed("seed", seed)
            self._np_random, _ = seeding.np_random(run_seed)
        else:
            run_seed = _run_seed(self.np_random)
        self.core.reset([run_seed])
        self.agents = self.possible_agents[:]
        self._history = []
        if self.render_mode is not None:
            self._remember()
        return self._observations(self.agents), self._infos(self.agents)

    def _actions(self, actions: Any) -> np.ndarray:
        """The actions dict as the core's (1, M, 2); a ValueError names the agent or the argument at fault."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        for a in actions:
            j = self._agent(a, "actions: key")
            if self.possible_agents[j] not in self.agents:
                raise ValueError(f"actions: agent {a!r} is done (the episode ended); call reset()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: no action for agent(s) {', '.join(missing)}; every live dog needs one")
        out = np.zeros((1, self.core.n_dogs, 2))
        for a in self.agents:
            try:
                v = np.asarray(actions[a], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"actions[{a!r}] must be an array of 2 numbers") from None
            if v.shape != (2,):
                raise ValueError(f"actions[{a!r}] has shape {v.shape}; expected (2,)")
            if not np.isfinite(v).all():
                raise ValueError(f"actions[{a!r}] holds a value that is not finite (NaN or infinite): {v.tolist()}")
            out[0, self._index[a]] = v
        return out

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]]:
        """Move every live dog by its action (one ``step`` is ``action_repeat`` kernel steps)."""
        c = self.core
        if c.seeds[0] < 0:
            raise RuntimeError("call reset() before step()")
        acts = self._actions(actions)
        if not self.agents:  # the episode ended and nothing was asked of it (PettingZoo loops may do this)
            return {}, {}, {}, {}, {}
        agents = self.agents
        was = c.success.copy()
        taken = c.step(acts, repeat=self._b.action_repeat)
        r = evaluate_reward(self._b.reward_fn, self._b.transition(taken, c.success & ~was), per_dog=self._per_dog)
        r = r[0] if taken[0] > 0 else np.zeros_like(r[0])  # (M,) per dog or () team; 0 if it had already ended
        rewards = {a: float(r[self._index[a]] if self._per_dog else r) for a in agents}
        if self.render_mode is not None and taken[0] > 0:
            self._remember()
        terminated, truncated = bool(c.success[0]), bool(c.truncated[0])
        obs, infos = self._observations(agents), self._infos(agents)
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state (class docstring), float32 in [-1, 1], for centralised critics."""
        c = self.core
        pos = self._positions.compute(c, self._pos)[0].reshape(-1)
        obstacles = np.clip(c.obstacles[0].reshape(-1) / c.size - 0.5, -1.0, 1.0)
        progress = [float(c.fraction_in_goal[0]), min(1.0, float(c.steps[0]) / max(1, c.max_steps))]
        return np.concatenate([pos, obstacles, progress]).astype(np.float32)

    def expert_actions(self) -> dict[str, np.ndarray]:
        """Each live dog's action as the scenario's strategy would take it now (:meth:`HerdingCore.expert_actions`)."""
        if self.core.seeds[0] < 0:
            raise RuntimeError("call reset() before expert_actions()")
        a = self.core.expert_actions()[0]
        return {ag: a[self._index[ag]].copy() for ag in self.agents}

    def close(self) -> None:
        self._history = []


def parallel_env(**kwargs: Any) -> HerdingParallelEnv:
    """A :class:`HerdingParallelEnv` (PettingZoo's factory convention): ``parallel_env(n_dogs=3, n_sheep=20)``."""
    return HerdingParallelEnv(**kwargs)
