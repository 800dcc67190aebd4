"""Strategies as policies, and evaluating a policy on given seeds (docs/environments.md#policies).

A :class:`StrategyPolicy` is a dog strategy (built-in or plug-in, anything ``Scenario.strategy`` accepts) used
as a policy over the stepping core. Two uses:

- as an expert, for imitation learning: ``policy.predict(obs)`` (Stable-Baselines3's signature) gives the
  actions the strategy would take now in an environment made with that strategy, computed with the very random
  draws of the next step;
- as a baseline: :func:`evaluate` runs it in the kernel (the strategy moves the dogs, no actions), which
  reproduces :func:`shepherding.simulate` run for run.

:func:`evaluate` runs any policy (a ``StrategyPolicy``, a callable ``obs -> actions`` on batches, or a model with
a ``predict`` method such as a trained Stable-Baselines3 PPO) for one episode per seed on the native vector
environment's core and tabulates steps, success and the fraction in the goal.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import pandas as pd

from shepherding.envs.core import HerdingCore, check_seed
from shepherding.envs.gym import scenario_from
from shepherding.envs.observations import observation as make_observation
from shepherding.params import check_integer
from shepherding.scenario import Scenario


class StrategyPolicy:
    """A dog strategy as a policy.

    Args:
        strategy: the strategy (``"elfiqi"``, ``"strombom"``, ``"path/file.py:Name"``, ...); default ``"auto"``,
            the scenario's own.
        params: its ``strategy_params``.
        env: for :meth:`predict`: the environment (single, vector or PettingZoo) whose state it reads; it must
            have been made with this strategy (its expert).
    """

    def __init__(self, strategy: str = "auto", params: Any = None, env: Any = None) -> None:
        self.strategy = strategy
        self.params = params
        self.env = env

    def scenario(self, base: Scenario) -> Scenario:
        """``base`` with this strategy."""
        if self.strategy == "auto" and self.params is None:
            return base
        strategy = base.model if self.strategy == "auto" else self.strategy
        return dataclasses.replace(base, strategy=strategy, strategy_params=self.params)

    def predict(
        self, observation: Any = None, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """The expert's actions for the environment's current state (the observation is not needed)."""
        if self.env is None:
            raise ValueError("StrategyPolicy.predict needs the environment: StrategyPolicy(..., env=env)")
        env = getattr(self.env, "unwrapped", self.env)
        for name in ("expert_actions", "expert_action"):
            if hasattr(env, name):
                return getattr(env, name)(), None
        raise ValueError(f"{type(env).__name__} has no expert actions (make it with shepherding.envs)")

    def __repr__(self) -> str:
        return f"StrategyPolicy({self.strategy!r})"


def _as_callable(policy: Any) -> Callable[[np.ndarray], np.ndarray]:
    if hasattr(policy, "predict"):
        return lambda obs: policy.predict(obs, deterministic=True)[0]
    if callable(policy):
        return policy
    raise ValueError(f"policy must be a StrategyPolicy, a callable obs -> actions or a model with predict(), "
                     f"got {type(policy).__name__}")  # fmt: skip


def evaluate(
    policy: Any,
    scenario: Scenario | None = None,
    seeds: Iterable[int] = range(100),
    *,
    num_envs: int | None = None,
    observation: Any = "features",
    k_nearest: int | None = None,
    grid_size: int | None = None,
    action: str = "velocity",
    action_repeat: int = 1,
    dtype: str = "float64",
    progress: Callable[[int, int], None] | None = None,
    **fields: Any,
) -> pd.DataFrame:
    """One episode per seed under ``policy``; a table with ``seed, steps, success, fraction_in_goal, policy``.

    Args:
        policy: a :class:`StrategyPolicy` (run in the kernel, exactly as ``simulate``), ``"expert"`` (the
            scenario's own strategy), a callable ``obs (B, ...) -> actions (B, ...)``, or a model with
            ``predict(obs, deterministic=True)`` (Stable-Baselines3).
        scenario, **fields: the environments' scenario, as for :class:`~shepherding.envs.gym.HerdingEnv`.
        seeds: run seeds (episode i starts as ``simulate(scenario, seeds[i])`` does).
        num_envs: environments stepped together (default: all seeds, at most 1,024).
        observation, k_nearest, grid_size, action, action_repeat: as the policy was trained with.
        progress: called as ``progress(episodes_done, episodes)`` after each batch.
    """
    seed_list = [check_seed("seeds", s) for s in seeds]
    if not seed_list:
        raise ValueError("seeds is empty: give at least one seed")
    sc = scenario_from(scenario, fields)
    expert = isinstance(policy, StrategyPolicy) or (isinstance(policy, str) and policy == "expert")
    if isinstance(policy, str) and not expert:
        raise ValueError(f"policy={policy!r}: the only policy name is 'expert'; use StrategyPolicy(name) for others")
    if isinstance(policy, StrategyPolicy):
        sc = policy.scenario(sc)
    act = None if expert else _as_callable(policy)
    b = check_integer("num_envs", num_envs if num_envs is not None else min(len(seed_list), 1024), 1, 1 << 20)
    obs_kind = make_observation(observation, k_nearest=k_nearest, grid_size=grid_size)
    repeat = check_integer("action_repeat", action_repeat, 1, 1000)
    rows = []
    for lo in range(0, len(seed_list), b):
        chunk = seed_list[lo : lo + b]
        core = HerdingCore(sc, len(chunk), action=action, dtype=dtype)
        core.reset(chunk)
        started = time.perf_counter()
        if expert:
            while not core.ended.all():
                core.step(None, repeat=max(1, min(256, core.max_steps)))
        else:
            squeeze = core.n_dogs == 1
            buf = np.zeros((core.num_envs, *obs_kind.shape(core)), dtype=obs_kind.dtype)
            while not core.ended.all():
                obs = obs_kind.compute(core, buf)
                obs = obs[:, 0] if squeeze and obs_kind.per_dog else obs
                a = np.asarray(act(obs.copy()), dtype=np.float64).reshape(core.num_envs, core.n_dogs, 2)
                core.step(np.clip(a, -1.0, 1.0), repeat=repeat)
        wall = time.perf_counter() - started
        for e, seed in enumerate(chunk):
            rows.append(
                {
                    "seed": seed,
                    "steps": int(core.steps[e]),
                    "success": bool(core.success[e]),
                    "fraction_in_goal": float(core.fraction_in_goal[e]),
                    "wall_time": wall / len(chunk),
                }
            )
        if progress is not None:
            progress(len(rows), len(seed_list))
    out = pd.DataFrame(rows)
    out["policy"] = repr(policy) if not expert or not isinstance(policy, str) else f"expert ({sc.strategy})"
    return out
