"""Gymnasium environments on the stepping core (docs/environments.md#gymnasium).

- :class:`HerdingEnv`: one environment, ``gymnasium.make("shepherding/Herding-v0", n_sheep=..., ...)``.
- :class:`HerdingVectorEnv`: a native :class:`gymnasium.vector.VectorEnv` stepping all B environments in one
  kernel call, ``gymnasium.make_vec("shepherding/Herding-v0", num_envs=1024,
  vectorization_mode="vector_entry_point")``; autoreset next-step (default) or same-step.

Both take the same keywords: any :class:`~shepherding.scenario.Scenario` field (``n_sheep``, ``n_dogs``,
``speed_ratio``, ``pattern``, ``density``, ``max_steps``, ``model``, ``strategy``, ``profile``, ...) or a whole
``scenario=``, and ``observation``, ``k_nearest``, ``grid_size``, ``action``, ``reward``, ``action_repeat``,
``dtype``, ``threads``. Seeds are run seeds: ``reset(seed=s)`` starts the very run ``simulate(scenario, s)``
starts, and in a vector env, environment i starts from ``s + i``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from shepherding.envs.core import HerdingCore
from shepherding.envs.observations import Observation, observation
from shepherding.envs.rewards import Transition, evaluate_reward, reward_function
from shepherding.limits import MAX_SEED
from shepherding.params import check_integer
from shepherding.scenario import Scenario

ENV_ID = "shepherding/Herding-v0"
_SCENARIO_FIELDS = {f.name for f in dataclasses.fields(Scenario)}
MAX_ACTION_REPEAT = 1000


def scenario_from(scenario: Scenario | None, fields: dict[str, Any]) -> Scenario:
    """The environment's scenario: ``scenario`` (default ``Scenario()``) with ``fields`` replaced; unknown
    keywords are refused by name."""
    unknown = sorted(set(fields) - _SCENARIO_FIELDS)
    if unknown:
        raise TypeError(
            f"unknown keyword argument(s) {', '.join(unknown)}: an environment takes Scenario fields "
            f"({', '.join(sorted(_SCENARIO_FIELDS))}) and observation, k_nearest, grid_size, action, reward, "
            "action_repeat, render_mode, dtype, threads (a vector env also num_envs and autoreset_mode, the "
            "PettingZoo env reward_mode)"
        )
    if scenario is not None and not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    base = scenario if scenario is not None else Scenario()
    return dataclasses.replace(base, **fields) if fields else base


def action_space(core: HerdingCore, squeeze: bool) -> spaces.Box:
    shape = (2,) if squeeze else (core.n_dogs, 2)
    return spaces.Box(-1.0, 1.0, shape=shape, dtype=np.float32)


def observation_space(obs: Observation, core: HerdingCore, squeeze: bool) -> spaces.Box:
    shape = obs.shape(core)
    if squeeze and obs.per_dog:
        shape = shape[1:]
    lo, hi = obs.bounds
    return spaces.Box(lo, hi, shape=shape, dtype=obs.dtype)


def _run_seed(gen: np.random.Generator) -> int:
    return int(gen.integers(0, MAX_SEED, endpoint=True))


class _Batch:
    """What both environments share: the core, the observation, the reward, and their settings."""

    def __init__(
        self,
        num_envs: int,
        scenario: Scenario | None,
        observation_kind: Any,
        k_nearest: int | None,
        grid_size: int | None,
        action: str,
        reward: Any,
        action_repeat: int,
        dtype: str,
        threads: int | None,
        fields: dict[str, Any],
        per_dog_rewards: bool = False,
    ) -> None:
        self.scenario = scenario_from(scenario, fields)
        self.observation = observation(observation_kind, k_nearest=k_nearest, grid_size=grid_size)
        self.reward_fn = reward_function(reward)
        if not per_dog_rewards and getattr(getattr(self.reward_fn, "params", None), "per_dog", False):
            raise ValueError(
                "reward: per_dog rewards give each dog its own reward; this environment has one reward per "
                "environment (use the PettingZoo environment, shepherding.envs.parallel_env, for rewards per dog)"
            )
        self.action_repeat = check_integer("action_repeat", action_repeat, 1, MAX_ACTION_REPEAT)
        self.core = HerdingCore(self.scenario, num_envs, action=action, dtype=dtype, threads=threads)
        self.squeeze = self.core.n_dogs == 1

    def actions(self, action: Any, batched: bool) -> np.ndarray:
        """An action (one env) or a batch of them, as the core's (B, M, 2); errors name ``action(s)``."""
        core = self.core
        name = "actions" if batched else "action"
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be an array of numbers") from None
        single = (2,) if self.squeeze else (core.n_dogs, 2)
        want = (core.num_envs, *single) if batched else single
        if a.shape != want:
            raise ValueError(
                f"{name} has shape {a.shape}; expected {want}"
                + (f" (n_dogs={core.n_dogs}: one (x, y) per dog)" if core.n_dogs > 1 or a.size % 2 == 0 else "")
            )
        return core.check_actions(a.reshape(core.num_envs, core.n_dogs, 2), name)

    def transition(self, taken: np.ndarray, succeeded: np.ndarray) -> Transition:
        c = self.core
        return Transition(c, taken, succeeded, c.prev_x, c.prev_y, c.prev_bx, c.prev_by,
                          c.prev_goal_distance.copy(), c.goal_distance.copy())  # fmt: skip

    def rewards(self, taken: np.ndarray, succeeded: np.ndarray) -> np.ndarray:
        r = evaluate_reward(self.reward_fn, self.transition(taken, succeeded), per_dog=False)
        return np.where(taken > 0, r, 0.0)

    def infos(self) -> dict[str, np.ndarray]:
        c = self.core
        return {"steps": c.steps.copy(), "success": c.success.copy(), "fraction_in_goal": c.fraction_in_goal}

    def info(self, e: int = 0) -> dict[str, Any]:
        """Environment ``e``'s run metrics as Python numbers (a single env's ``info``)."""
        return {k: v[e].item() for k, v in self.infos().items()}


class RecordsEpisode:
    """Recording and drawing of a one-environment core (``self.core``, ``self.scenario``, ``self.render_mode``):
    :class:`HerdingEnv` and the PettingZoo environment render the same way."""

    core: HerdingCore
    scenario: Scenario
    render_mode: str | None
    _history: list[tuple[np.ndarray, np.ndarray, np.ndarray]]

    def _remember(self) -> None:
        c = self.core
        self._history.append((c.sheep[0], c.dogs[0], c.last[0].copy()))

    def trajectory(self) -> Any:
        """The episode so far as a :class:`~shepherding.results.Trajectory` (with ``render_mode="rgb_array"``)."""
        from shepherding.results import Trajectory

        if not self._history:
            raise RuntimeError("no episode recorded: make the environment with render_mode='rgb_array' and reset it")
        c = self.core
        sheep = np.stack([h[0] for h in self._history])
        dogs = np.stack([h[1] for h in self._history])
        # before the first step, one decision row with no target (the viewer draws a frame's decision)
        last = (
            np.stack([h[2] for h in self._history[1:]]) if len(self._history) > 1 else np.full((1, c.n_dogs, 4), np.nan)
        )
        moved = dogs[1:] if len(self._history) > 1 else dogs
        return Trajectory(
            sheep=sheep,
            dogs=dogs,
            modes=np.nan_to_num(last[..., 2], nan=-1).astype(np.int8),
            targets=np.where(np.isnan(last[..., :2]), moved, last[..., :2]),
            chased=np.nan_to_num(last[..., 3], nan=-1).astype(np.int32),
            obstacles=c.obstacles[0],
            seed=int(c.seeds[0]),
            success=bool(c.success[0]),
            steps=len(self._history) - 1,
            scenario=self.scenario.to_dict(),
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the environment with render_mode='rgb_array'")
            return None
        from shepherding.viz.video import frame_image

        return frame_image(self.trajectory(), -1)


class HerdingEnv(RecordsEpisode, gym.Env):
    """One herding environment for Gymnasium (docs/environments.md#gymnasium).

    Args:
        scenario: the base :class:`Scenario` (default: the paper's defaults, 100 sheep, one dog).
        observation: ``"features"`` (default), ``"positions"`` or ``"grid"`` (docs/environments.md#observations).
        k_nearest: features: how many nearest sheep each dog sees (default 5).
        grid_size: grid: the image's side in cells (default 64).
        action: ``"velocity"`` (default), ``"target"`` or ``"waypoint"`` (docs/environments.md#actions).
        reward: None (the default reward), a dict of :class:`~shepherding.envs.rewards.RewardParams` fields, or
            ``fn(transition) -> (1,)``.
        action_repeat: kernel steps per ``step()``, holding the action (default 1).
        render_mode: None or ``"rgb_array"`` (the frames of ``shepherding animate``).
        dtype, threads: the kernel's float type and Numba threads.
        **fields: Scenario fields to replace (``n_sheep=10``, ``speed_ratio=1.5``, ``pattern="P1"``, ...).

    With one dog the action is (2,) and a features observation (F,); with M dogs, (M, 2) and (M, F).
    ``info`` holds the run's ``steps``, ``success`` and ``fraction_in_goal``.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        scenario: Scenario | None = None,
        *,
        observation: Any = "features",
        k_nearest: int | None = None,
        grid_size: int | None = None,
        action: str = "velocity",
        reward: Any = None,
        action_repeat: int = 1,
        render_mode: str | None = None,
        dtype: str = "float64",
        threads: int | None = None,
        **fields: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} is not allowed; choose None or 'rgb_array'")
        self._b = _Batch(1, scenario, observation, k_nearest, grid_size, action, reward, action_repeat, dtype,
                         threads, fields)  # fmt: skip
        self.scenario = self._b.scenario
        self.core = self._b.core
        self.render_mode = render_mode
        self.action_space = action_space(self.core, self._b.squeeze)
        self.observation_space = observation_space(self._b.observation, self.core, self._b.squeeze)
        self._obs = np.zeros((1, *self._b.observation.shape(self.core)), dtype=self._b.observation.dtype)
        self._history: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def _observe(self) -> np.ndarray:
        o = self._b.observation.compute(self.core, self._obs)[0]
        return (o[0] if self._b.squeeze and self._b.observation.per_dog else o).copy()

    def _info(self) -> dict[str, Any]:
        return self._b.info()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode: from run seed ``seed`` (the run ``simulate(scenario, seed)`` makes), or, with no
        seed, from a run seed drawn from the environment's generator."""
        super().reset(seed=seed)
        run_seed = int(seed) if seed is not None else _run_seed(self.np_random)
        self.core.reset([run_seed])
        self._history = []
        if self.render_mode is not None:
            self._remember()
        return self._observe(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        c = self.core
        if c.seeds[0] < 0:
            raise RuntimeError("call reset() before step()")
        acts = self._b.actions(action, batched=False)
        was = c.success.copy()
        taken = c.step(acts, repeat=self._b.action_repeat)
        reward = float(self._b.rewards(taken, c.success & ~was)[0])
        if self.render_mode is not None and taken[0] > 0:
            self._remember()
        return self._observe(), reward, bool(c.success[0]), bool(c.truncated[0]), self._info()

    def expert_action(self) -> np.ndarray:
        """The action the scenario's strategy would take now (:meth:`HerdingCore.expert_actions`)."""
        a = self.core.expert_actions()[0]
        return a[0] if self._b.squeeze else a


_AUTORESET = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


def _autoreset_mode(mode: Any) -> AutoresetMode:
    """``AutoresetMode.NEXT_STEP``/``SAME_STEP``, their values ("NextStep", "SameStep") or "next_step"/"same_step"."""
    if isinstance(mode, AutoresetMode) and mode in _AUTORESET.values():
        return mode
    if isinstance(mode, str):
        key = mode.lower().replace("-", "_")
        key = {"nextstep": "next_step", "samestep": "same_step"}.get(key, key)
        if key in _AUTORESET:
            return _AUTORESET[key]
    raise ValueError(f"autoreset_mode={mode!r} is not allowed; choose 'next_step' (default) or 'same_step'")


class HerdingVectorEnv(VectorEnv):
    """B herding environments stepped together in one kernel call: a native Gymnasium vector env.

    Takes :class:`HerdingEnv`'s keywords, plus ``num_envs`` and ``autoreset_mode`` (``"next_step"``, the
    default, or ``"same_step"``, with ``final_obs``/``final_info`` in ``info``). It behaves step for step as
    ``SyncVectorEnv`` over :class:`HerdingEnv` does (tests/test_envs_gym.py checks it), only faster.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: Scenario | None = None,
        *,
        observation: Any = "features",
        k_nearest: int | None = None,
        grid_size: int | None = None,
        action: str = "velocity",
        reward: Any = None,
        action_repeat: int = 1,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        dtype: str = "float64",
        threads: int | None = None,
        **fields: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: the vector environment does not render (use HerdingEnv)")
        mode = _autoreset_mode(autoreset_mode)
        self._b = _Batch(num_envs, scenario, observation, k_nearest, grid_size, action, reward, action_repeat,
                         dtype, threads, fields)  # fmt: skip
        self.core = self._b.core
        self.scenario = self._b.scenario
        self.num_envs = self.core.num_envs
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.single_action_space = action_space(self.core, self._b.squeeze)
        self.single_observation_space = observation_space(self._b.observation, self.core, self._b.squeeze)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.num_envs, *self.single_action_space.shape),
                                       dtype=np.float32)  # fmt: skip
        lo, hi = self._b.observation.bounds
        self.observation_space = spaces.Box(lo, hi, shape=(self.num_envs, *self.single_observation_space.shape),
                                            dtype=self._b.observation.dtype)  # fmt: skip
        self._gens: list[np.random.Generator] = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._obs = np.zeros((self.num_envs, *self._b.observation.shape(self.core)), dtype=self._b.observation.dtype)

    def _observe(self) -> np.ndarray:
        o = self._b.observation.compute(self.core, self._obs)
        return (o[:, 0] if self._b.squeeze and self._b.observation.per_dog else o).copy()

    def _seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: {len(seeds)} seeds for num_envs={self.num_envs}; give one each (or an int)")
        return seeds

    def _reset_envs(self, idx: np.ndarray, seeds: list[int | None]) -> None:
        run = []
        for e, s in zip(idx, seeds, strict=True):
            if s is not None:
                self._gens[e], _ = seeding.np_random(int(s))
                run.append(int(s))
            else:
                run.append(_run_seed(self._gens[e]))
        mask = np.zeros(self.num_envs, dtype=np.bool_)
        mask[idx] = True
        self.core.reset(run, mask)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every environment, or those of ``options["reset_mask"]`` ((B,) bool); ``seed``: None, an int
        (environment i gets ``seed + i``) or one seed per environment."""
        seeds = self._seeds(seed)
        mask = None if options is None else options.get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), not all False"
                )
            idx = np.flatnonzero(mask)
        else:
            idx = np.arange(self.num_envs)
        self._reset_envs(idx, [seeds[e] for e in idx])
        self._autoreset[idx] = False
        info = self._b.infos()
        masks = np.zeros(self.num_envs, dtype=np.bool_)
        masks[idx] = True
        return self._observe(), self._masked(info, masks)

    @staticmethod
    def _masked(info: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        everyone = bool(mask.all())
        for k, v in info.items():  # the values are the core's copies: an environment's own, or zero if masked
            out[k] = v if everyone else np.where(mask, v, np.zeros_like(v))
            out[f"_{k}"] = mask.copy()
        return out

    def step(self, actions: Any):
        c = self.core
        if (c.seeds < 0).any():
            raise RuntimeError("call reset() before step()")
        acts = self._b.actions(actions, batched=True)
        resetting = self._autoreset.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
        if resetting is not None and resetting.any():
            self._reset_envs(np.flatnonzero(resetting), [None] * int(resetting.sum()))
        was = c.success.copy()
        active = ~resetting if resetting is not None else None
        taken = c.step(acts, repeat=self._b.action_repeat, active=active)
        rewards = self._b.rewards(taken, c.success & ~was)
        stepped = taken > 0
        terminated = c.success & stepped
        truncated = c.truncated & stepped
        obs = self._observe()
        everyone = np.ones(self.num_envs, dtype=np.bool_)
        info = self._masked(self._b.infos(), everyone)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            final_info: dict[str, Any] = {}
            single = {k: v for k, v in info.items() if not k.startswith("_")}
            for e in idx:
                final_obs[e] = obs[e].copy()
                final_info = self._add_info(final_info, {k: v[e].item() for k, v in single.items()}, int(e))
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
            self._reset_envs(idx, [None] * len(idx))
            obs = self._observe()
            fresh = self._b.infos()
            for k, v in fresh.items():
                info[k] = np.where(done, v, info[k])
        else:
            self._autoreset = done
        return obs, rewards, terminated, truncated, info

    def expert_actions(self) -> np.ndarray:
        """The actions the scenario's strategy would take now, (B, *single_action_space.shape)."""
        a = self.core.expert_actions()
        return a[:, 0] if self._b.squeeze else a
