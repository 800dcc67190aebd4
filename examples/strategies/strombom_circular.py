"""A strategy that is in neither paper: Strömbom's shepherd that walks round the flock on a circular path.

Strömbom et al. 2014 choose the target: while the flock's furthest sheep is more than f(N) = r_a N^(2/3) from
the flock centre Gamma, collect it from r_a behind; otherwise drive from r_a sqrt(N) behind Gamma, away from
the goal. Their shepherd then walks straight at the target, through the flock if that is the shortest way,
and stops near any sheep. This one never cuts through: like the El-Fiqi dogs (docs/model.md#circular-path),
a step that would enter the circle of radius (distance of the furthest sheep) + ``margin`` round Gamma is
taken round that circle instead, unless the target lies within ``tolerance`` of the dog's bearing. It does
not stall. Every dog runs the same rule (with one dog, it is a single shepherd).

    shepherding run --strategy examples/strategies/strombom_circular.py:StrombomCircular \\
        --set strategy_params.margin=8
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from shepherding.strategies import (
    MODE_COLLECT,
    W_GX,
    W_GY,
    W_S_BETA,
    Strategy,
    Validated,
    angdiff,
    box_jitter,
    fconst,
    njit,
    param,
    slots,
    unit,
)


@dataclass(frozen=True)
class Params(Validated):
    interaction_range: float = param(2.0, lo_open=True, doc="r_a: sets f(N) and the two offsets")
    margin: float = param(6.0, doc="the path's radius beyond the furthest sheep")
    tolerance: float = param(0.3, hi=math.pi, doc="bearing within which the dog may head straight in, rad")
    w_jitter: float = param(0.3, doc="jitter weight")
    jitter_amplitude: float = param(0.05, doc="jitter amplitude, U(-eta, eta) per axis")


P = slots(Params)


@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, draws, scratch, iscratch,
         tx, ty, mode, chased, nbx, nby):  # fmt: skip
    n = x.shape[0]
    ra = params[P.interaction_range]
    s_beta = world[W_S_BETA]
    grouped = spread <= ra * fconst(ra, n) ** fconst(ra, 2.0 / 3.0)
    if grouped:  # drive: r_a sqrt(N) behind Gamma, on the far side from the goal
        ux, uy = unit(cx - world[W_GX], cy - world[W_GY])
        px = cx + ra * math.sqrt(fconst(ra, n)) * ux
        py = cy + ra * math.sqrt(fconst(ra, n)) * uy
    else:  # collect: r_a behind the furthest sheep
        ux, uy = unit(x[far] - cx, y[far] - cy)
        px = x[far] + ra * ux
        py = y[far] + ra * uy
    r_path = spread + params[P.margin]
    for j in range(bx.shape[0]):
        tx[j] = px
        ty[j] = py
        mode[j] = 1 if grouped else MODE_COLLECT
        chased[j] = -1 if grouped else far
        hx, hy = unit(px - bx[j], py - by[j])
        jx, jy = box_jitter(draws[j, 0], draws[j, 1], params[P.jitter_amplitude], False)
        sx = bx[j] + s_beta * (hx + params[P.w_jitter] * jx)
        sy = by[j] + s_beta * (hy + params[P.w_jitter] * jy)
        qx = sx - cx
        qy = sy - cy
        if qx * qx + qy * qy < r_path * r_path:
            bearing = math.atan2(qy, qx)
            wanted = math.atan2(py - cy, px - cx)
            if angdiff(bearing, wanted, True) > params[P.tolerance]:
                # round the circle, one step's worth of angle towards the target's bearing
                own = math.atan2(by[j] - cy, bx[j] - cx)
                turn = (wanted - own + fconst(ra, math.pi)) % fconst(ra, 2.0 * math.pi) - fconst(ra, math.pi)
                radius = max(r_path, fconst(ra, 1e-9))
                dtheta = min(abs(turn), s_beta / radius)
                theta = own + (dtheta if turn > 0 else -dtheta)
                sx = cx + radius * math.cos(theta)
                sy = cy + radius * math.sin(theta)
        nbx[j] = sx
        nby[j] = sy


def circles(scenario, params, sheep, centres):
    """The path the dog keeps to, round Gamma, and Strömbom's grouping radius f(N)."""
    import numpy as np

    furthest = np.linalg.norm(sheep - centres[:, None, :], axis=2).max(axis=1)
    n = sheep.shape[1]
    return [
        ("path", furthest + params.margin),
        ("f(N)", np.full(len(centres), params.interaction_range * n ** (2 / 3))),
    ]


StrombomCircular = Strategy(
    name="strombom-circular",
    step=step,
    params=Params,
    draws=2,
    scratch=0,
    iscratch=0,
    circles=circles,
    description="Strömbom's targets, walked to round the flock on a circular path, never through it",
)
