"""Rewards (docs/environments.md#reward): the default, and the contract of a user's reward function.

The default rewards the sheep's progress towards the goal, with a bonus on success and a cost per step::

    r = progress * (D_before - D_after) / S_pi + success_bonus * [succeeded in this step] - step_cost * steps

where D is the mean over the sheep of the distance to the goal's edge (0 inside the goal, and at most
``distance_cap`` times the field's side L: a sheep that wanders off costs at most that much, so a lost sheep
does not drown the rest of the episode's signal) and ``steps`` the kernel steps the call took (the action
repeat). Per dog (``per_dog``), each sheep's progress is credited to the
dog nearest it at the start of the step, and each dog gets the bonus and the cost: the dogs' rewards add up to
the team reward plus (M - 1) times the bonus and the cost.

A user reward is any callable ``reward(t: Transition) -> array`` of shape (B,) (team) or (B, M) (per dog).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from shepherding.engine.observe import goal_progress, nearest_dog, sheep_goal_distances
from shepherding.envs.core import HerdingCore
from shepherding.params import Validated, param


@dataclass(frozen=True)
class Transition:
    """What a reward function sees of one call of the stepping core, for the whole batch.

    ``core`` is the :class:`HerdingCore` after the step (its ``scenario``, ``goal``, ``goal_radius``,
    ``sheep_speed``, ``dog_speed``, state arrays); ``steps_taken`` (B,) the kernel steps each environment took
    (0: it had ended and did not move); ``succeeded`` (B,) whether it succeeded in this call; ``prev_x, prev_y``
    (B, N) and ``prev_bx, prev_by`` (B, M) the sheep and dogs before it; ``prev_goal_distance`` and
    ``goal_distance`` (B,) the mean distance of the sheep to the goal's edge before and after.
    """

    core: HerdingCore
    steps_taken: np.ndarray
    succeeded: np.ndarray
    prev_x: np.ndarray
    prev_y: np.ndarray
    prev_bx: np.ndarray
    prev_by: np.ndarray
    prev_goal_distance: np.ndarray
    goal_distance: np.ndarray

    @property
    def sheep_before(self) -> np.ndarray:
        return np.stack([self.prev_x, self.prev_y], axis=-1).astype(np.float64)

    @property
    def dogs_before(self) -> np.ndarray:
        return np.stack([self.prev_bx, self.prev_by], axis=-1).astype(np.float64)


@dataclass(frozen=True)
class RewardParams(Validated):
    """The default reward's weights."""

    progress: float = param(1.0, doc="per S_pi of the sheep's mean progress towards the goal's edge")
    success_bonus: float = param(10.0, doc="once, in the step the last sheep enters the goal")
    step_cost: float = param(0.01, doc="per kernel step")
    distance_cap: float = param(1.0, lo_open=True, doc="a sheep's distance to the goal counts at most this times L")
    per_dog: bool = False


class DefaultReward:
    """The default reward (module docstring) with its :class:`RewardParams`."""

    def __init__(self, params: RewardParams | None = None, **weights: Any) -> None:
        if params is not None and weights:
            raise ValueError("reward: give RewardParams or weights, not both")
        self.params = params if params is not None else RewardParams(**weights)

    def __call__(self, t: Transition) -> np.ndarray:
        with t.core.using_threads():
            return self._reward(t)

    def _reward(self, t: Transition) -> np.ndarray:
        p = self.params
        core = t.core
        gx, gy = core.goal
        cap = p.distance_cap * core.size
        moved = t.steps_taken > 0
        bonus = p.success_bonus * t.succeeded - p.step_cost * t.steps_taken
        if not p.per_dog:
            gain = np.empty(core.num_envs)
            goal_progress(t.prev_x, t.prev_y, core.x, core.y, gx, gy, core.goal_radius, cap, gain)
            return np.where(moved, p.progress * (gain / core.sheep_speed) + bonus, 0.0)
        before = np.empty(t.prev_x.shape)
        after = np.empty(t.prev_x.shape)
        owner = np.empty(t.prev_x.shape, dtype=np.int64)
        sheep_goal_distances(t.prev_x, t.prev_y, gx, gy, core.goal_radius, cap, before)
        sheep_goal_distances(core.x, core.y, gx, gy, core.goal_radius, cap, after)
        nearest_dog(t.prev_x, t.prev_y, t.prev_bx, t.prev_by, owner)
        b, m = core.num_envs, core.n_dogs
        gain = (before - after) / (core.sheep_speed * core.n_sheep)
        flat = owner + m * np.arange(b)[:, None]
        per = np.bincount(flat.ravel(), weights=gain.ravel(), minlength=b * m).reshape(b, m)
        return np.where(moved[:, None], p.progress * per + bonus[:, None], 0.0)


RewardFn = Callable[[Transition], np.ndarray]


def reward_function(reward: Any) -> RewardFn:
    """A reward callable from None (the default), a dict of :class:`RewardParams` fields, a RewardParams, or a
    callable ``reward(t: Transition) -> (B,) or (B, M)``."""
    if reward is None:
        return DefaultReward()
    if isinstance(reward, RewardParams):
        return DefaultReward(reward)
    if isinstance(reward, dict):
        return DefaultReward(**reward)
    if callable(reward):
        return reward
    raise ValueError(f"reward must be None, a dict of RewardParams fields or a callable, got {type(reward).__name__}")


def evaluate_reward(fn: RewardFn, t: Transition, per_dog: bool) -> np.ndarray:
    """Call a reward function and check what it returns: (B,) float64 for a team, (B, M) per dog (a team reward
    is given to every dog)."""
    core = t.core
    try:
        r = np.asarray(fn(t), dtype=np.float64)
    except Exception as e:
        raise type(e)(f"reward function {getattr(fn, '__name__', fn)!r} failed: {e}") from e
    b, m = core.num_envs, core.n_dogs
    if r.shape not in ((b,), (b, m)):
        raise ValueError(f"the reward function returned shape {r.shape}; expected ({b},) or ({b}, {m})")
    if per_dog and r.shape == (b,):
        r = np.repeat(r[:, None], m, axis=1)
    if not per_dog and r.shape == (b, m):
        r = r.sum(axis=1)
    return r
