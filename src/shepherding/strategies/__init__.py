"""Writing a dog strategy: everything a plug-in needs, in one import (docs/model.md#strategy-contract).

A strategy is a Python file with an ``@njit`` step function of the contract's signature
(:data:`STRATEGY_ARGS`), optionally a frozen dataclass of parameters, and one :class:`Strategy` object::

    from dataclasses import dataclass
    from shepherding.strategies import MODE_COLLECT, W_GX, W_GY, W_S_BETA, Strategy, njit, param, slots, unit

    @dataclass(frozen=True)
    class Params:
        offset: float = param(6.0, doc="how far behind the flock centre the dog stands")

    P = slots(Params)  # P.offset is the index of 'offset' in the packed row

    @njit
    def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, draws, scratch,
             iscratch, tx, ty, mode, chased, nbx, nby):
        ux, uy = unit(cx - world[W_GX], cy - world[W_GY])
        for j in range(bx.shape[0]):
            tx[j] = cx + params[P.offset] * ux
            ty[j] = cy + params[P.offset] * uy
            mode[j] = 1
            chased[j] = -1
            sx, sy = unit(tx[j] - bx[j], ty[j] - by[j])
            nbx[j] = bx[j] + world[W_S_BETA] * sx
            nby[j] = by[j] + world[W_S_BETA] * sy

    Behind = Strategy(name="behind", step=step, params=Params)

Run it with ``Scenario(strategy="path/to/file.py:Behind")`` or ``shepherding run --strategy path/to/file.py:Behind``;
register it by name with :func:`register`, or from an installed package with an entry point in the group
``shepherding.strategies``. ``examples/strategies/`` holds two complete ones.
"""

from __future__ import annotations

from shepherding.engine.contract import FLOCK_ARGS, STRATEGY_ARGS, Strategy, StrategyError, slots
from shepherding.engine.geometry import angdiff, box_jitter, flock_stats, m1_push, unit
from shepherding.engine.jit import fconst, njit
from shepherding.engine.world import (
    MODE_COLLECT,
    N_WORLD,
    W_CELL,
    W_DQ_R,
    W_GR,
    W_GX,
    W_GY,
    W_K,
    W_R1,
    W_S_BETA,
    W_S_PI,
    W_SIZE,
    role_name,
)
from shepherding.params import Validated, choice, param
from shepherding.registry import available, register, strategy

__all__ = [
    "FLOCK_ARGS",
    "MODE_COLLECT",
    "N_WORLD",
    "STRATEGY_ARGS",
    "W_CELL",
    "W_DQ_R",
    "W_GR",
    "W_GX",
    "W_GY",
    "W_K",
    "W_R1",
    "W_SIZE",
    "W_S_BETA",
    "W_S_PI",
    "Strategy",
    "StrategyError",
    "Validated",
    "angdiff",
    "available",
    "box_jitter",
    "choice",
    "fconst",
    "flock_stats",
    "m1_push",
    "njit",
    "param",
    "register",
    "role_name",
    "slots",
    "strategy",
    "unit",
]
