"""Stable-Baselines3 on the native vector environment: :class:`SB3VecEnv` (docs/environments.md#gymnasium).

Stable-Baselines3 takes its own ``VecEnv``, not a Gymnasium ``VectorEnv``; ``SB3VecEnv`` wraps a
:class:`~shepherding.envs.gym.HerdingVectorEnv` (all B environments stepped in one kernel call) as one::

    import gymnasium, shepherding
    from shepherding.envs.sb3 import SB3VecEnv
    from stable_baselines3 import PPO

    venv = gymnasium.make_vec("shepherding/Herding-v0", num_envs=16, vectorization_mode="vector_entry_point",
                              autoreset_mode="same_step", n_sheep=10, speed_ratio=1.5, pattern="P1")
    model = PPO("MlpPolicy", SB3VecEnv(venv)).learn(100_000)

Stable-Baselines3 resets an environment in the step that ends it and hands over the last observation in
``infos[i]["terminal_observation"]``: the vector environment must use ``autoreset_mode="same_step"`` (one made
with the default next-step autoreset is refused). Each ``infos[i]`` holds the run's ``steps``, ``success`` and
``fraction_in_goal`` (at an episode's end: of the episode that ended), and at an episode's end also
``TimeLimit.truncated`` (it hit the step cap), ``is_success`` (which Stable-Baselines3 logs as
``rollout/success_rate``) and ``terminal_observation``.

Stable-Baselines3 is the optional extra ``rl`` (``pip install shepherding[rl]``): only this module imports it,
and ``shepherding`` and ``shepherding.envs`` do not import this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as e:  # the optional extra
    raise ImportError(
        "shepherding.envs.sb3 needs Stable-Baselines3: pip install 'shepherding[rl]' (stable-baselines3, torch)"
    ) from e

_INFO_KEYS = ("steps", "success", "fraction_in_goal")


class SB3VecEnv(VecEnv):
    """A :class:`~shepherding.envs.gym.HerdingVectorEnv` (``autoreset_mode="same_step"``, bare or from
    ``gymnasium.make_vec``) as a Stable-Baselines3 ``VecEnv`` (module docstring). ``seed(s)`` makes
    environment i start from run seed ``s + i`` at the next ``reset()``; after that each environment draws its
    run seeds from its own generator."""

    def __init__(self, venv: Any) -> None:
        env = getattr(venv, "unwrapped", venv)
        mode = getattr(env, "autoreset_mode", None)
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnv needs a vector environment with autoreset_mode='same_step' (got {mode}): "
                "Stable-Baselines3 resets an environment in the step that ends it"
            )
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, env.single_observation_space, env.single_action_space)

    # --- VecEnv --------------------------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        seeds = list(self._seeds)
        options = self._options[0] if self._options and self._options[0] else None
        obs, info = self.venv.reset(seed=None if all(s is None for s in seeds) else seeds, options=options)
        self.reset_infos = self._infos(info, np.zeros(self.num_envs, dtype=np.bool_))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = np.asarray(terminated) | np.asarray(truncated)
        infos = self._infos(info, dones)
        if dones.any():
            final_obs = info["final_obs"]
            for e in np.flatnonzero(dones):
                infos[e]["terminal_observation"] = final_obs[e]
                infos[e]["TimeLimit.truncated"] = bool(truncated[e] and not terminated[e])
                infos[e]["is_success"] = bool(terminated[e])
        return obs, np.asarray(rewards, dtype=np.float32), dones, infos

    def _infos(self, info: dict[str, Any], dones: np.ndarray) -> list[dict[str, Any]]:
        """Per-environment dicts; where an episode ended, of the episode that ended (``final_info``)."""
        final = info.get("final_info", {})
        out: list[dict[str, Any]] = []
        for e in range(self.num_envs):
            src = final if dones[e] and final else info
            out.append({k: np.asarray(src[k])[e].item() for k in _INFO_KEYS if k in src})
        return out

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return list(indices)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The vector environment's attribute (shared by all its environments), once per index."""
        value = getattr(self.venv.unwrapped, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        if indices is not None and list(self._indices(indices)) != list(range(self.num_envs)):
            raise ValueError("SB3VecEnv.set_attr: the environments share one vector env; set all or none")
        setattr(self.venv.unwrapped, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        """Call the vector environment's method once and give its result for every index."""
        result = getattr(self.venv.unwrapped, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


__all__ = ["SB3VecEnv"]
