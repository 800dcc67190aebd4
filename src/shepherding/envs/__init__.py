"""Dogs driven from outside: the stepping core and the Gymnasium and PettingZoo environments on it
(docs/environments.md).

- :class:`HerdingCore`: B environments stepped together in the kernel; actions (B, M, 2) or the strategy.
- :class:`HerdingEnv` / :class:`HerdingVectorEnv`: ``gymnasium.make("shepherding/Herding-v0", ...)`` and
  ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``.
- :class:`HerdingParallelEnv` (:func:`parallel_env`): PettingZoo, M dogs ``dog_0``, ``dog_1``, ...
- :class:`StrategyPolicy` and :func:`evaluate`: the built-in and plug-in strategies as policies, and a policy's
  success rate and completion times on given seeds.
"""

from __future__ import annotations

import importlib
from typing import Any

from shepherding.envs.registration import ENV_ID, register_envs

_LAZY = {
    "HerdingCore": "shepherding.envs.core",
    "ACTIONS": "shepherding.envs.core",
    "Observation": "shepherding.envs.observations",
    "RewardParams": "shepherding.envs.rewards",
    "DefaultReward": "shepherding.envs.rewards",
    "Transition": "shepherding.envs.rewards",
    "HerdingEnv": "shepherding.envs.gym",
    "HerdingVectorEnv": "shepherding.envs.gym",
    "HerdingParallelEnv": "shepherding.envs.parallel",
    "parallel_env": "shepherding.envs.parallel",
    "StrategyPolicy": "shepherding.envs.policy",
    "evaluate": "shepherding.envs.policy",
}


def __getattr__(name: str) -> Any:  # the environments import Gymnasium and the kernels: only when asked for
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'shepherding.envs' has no attribute {name!r}")


__all__ = ["ENV_ID", *_LAZY, "register_envs"]
