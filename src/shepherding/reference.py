"""The NumPy reference of one step of a scenario: its flock's reference and its strategy's, put together.

Each model keeps its own reference beside its Numba code (``models/<name>/reference.py``); this reads the
registry, as the kernel does, so the tests hold every (flock, strategy) pair's kernel against it.
Random draws are given: ``us`` (N, flock draws), ``ud`` (M, strategy draws), ``ug`` (N, flock late draws).
"""

from __future__ import annotations

import numpy as np

from shepherding import registry
from shepherding.engine.contract import StrategyError
from shepherding.engine.reference import EnvState, StepInfo
from shepherding.scenario import Scenario


def reference_step(
    sc: Scenario, st: EnvState, us: np.ndarray, ud: np.ndarray, ug: np.ndarray | None = None
) -> tuple[EnvState, StepInfo]:
    """One synchronous step (docs/model.md#step-summary, steps 1-6): every new position from the state at t."""
    flock = registry.flock(sc.model)
    strategy = sc.dog_strategy
    if strategy.reference is None:
        raise StrategyError(f"strategy {strategy.name!r} has no NumPy reference")
    if ug is None:
        ug = np.ones((st.sheep.shape[0], flock.late_draws))
    ug = np.asarray(ug).reshape(st.sheep.shape[0], flock.late_draws)
    sheep, heading = flock.reference(sc, st, us, ug[:, 0] if flock.late_draws == 1 else ug)
    result = strategy.reference(sc, sc.strategy_params, st, ud)
    if isinstance(result[1], StepInfo):
        dogs, info = result
    else:
        dogs, targets, modes = result
        info = StepInfo(np.asarray(targets, dtype=float), np.asarray(modes, dtype=np.int64))
    return EnvState(sheep, heading, dogs, st.obstacles), info


def in_goal(sc: Scenario, sheep: np.ndarray) -> np.ndarray:
    """Per-sheep |p_i - P_G| <= D (docs/model.md#step-summary, step 7)."""
    return np.linalg.norm(sheep - np.array(sc.arena.goal), axis=1) <= sc.arena.goal_radius
