"""The El-Fiqi et al. 2020 dogs, re-implemented in one file through the public strategy contract only.

The paper's rules (docs/model.md#single-dog, #multi-dog, #formation, #dog-step, #circular-path), with every
reading of the switches as a parameter (defaults: the ``paper`` profile's): collect the sheep furthest from
the flock centre Gamma while any sheep is outside R1, else drive from R1 + R2 behind Gamma; with several dogs
the task manager hands each dog, in ID order, the outside sheep nearest to it, and the rest drive in
formation; each dog steps S_beta along its unit pull plus jitter and dog-dog repulsion, and the circular path
keeps it off the flock. Its runs are identical, run for run, to the built-in ``elfiqi`` strategy under the
paper profile (tests/test_strategies.py checks this on Exp 1 quick and on Exp 2 quick with three dogs). The
code follows the built-in's branch for branch on purpose: with fastmath, LLVM may fuse or reorder
floating-point operations differently in differently shaped code, and a chaotic run then ends differently.

    shepherding run --strategy examples/strategies/elfiqi_dogs.py:ElFiqiDogs
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from shepherding.strategies import (
    MODE_COLLECT,
    W_GX,
    W_GY,
    W_K,
    W_R1,
    W_S_BETA,
    Strategy,
    Validated,
    angdiff,
    box_jitter,
    choice,
    fconst,
    m1_push,
    njit,
    param,
    slots,
    unit,
)


@dataclass(frozen=True)
class Params(Validated):
    """The dogs' parameters and readings, with the paper profile's values (DogParams and the switches)."""

    r2: float = param(4.0, doc="R2: the collecting stand-off behind a sheep")
    r3: float = param(10.0, lo_open=True, doc="R3: the dog's influence length")
    avoidance_range: float = param(2.0, lo_open=True, doc="R_beta_beta")
    w_avoidance: float = param(0.5, doc="W_beta_beta")
    w_jitter: float = param(0.3, doc="W_e_beta")
    jitter_amplitude: float = param(0.05, doc="eta")
    w_obstacle: float = param(0.0, doc="W_beta_o: obstacle repulsion (0 = off, as in the paper profile)")
    obstacle_range: float = param(5.0, lo_open=True, doc="dog obstacle range")
    bearing_tolerance: float = param(0.2, hi=math.pi, doc="circular path: bearing test, rad")
    bearing_step: float = param(0.1, lo_open=True, hi=math.pi, doc="circular path: bearing step, rad")
    circular_path: bool = choice(True, (True, False), "keep off the flock on the outer circle")
    furthest_outer: bool = choice(True, (True, False), "outer circle from the furthest sheep (else from R1)")
    angle_wrap: bool = choice(True, (True, False), "wrapped bearing difference (else the raw one)")
    quantised: bool = choice(True, (True, False), "walk round the circle in bearing steps (else exactly)")
    spacing_all: bool = choice(False, (True, False), "formation spacing (22/7)/(2M) (else pi/(2 M_driving))")
    absolute_roles: bool = choice(False, (True, False), "formation references by dog ID (else by role)")
    unit_jitter: bool = choice(False, (True, False), "jitter as a random unit vector (else U(-eta, eta)^2)")
    clip: bool = choice(False, (True, False), "clip each step to S_beta")


P = slots(Params)


@njit
def targets(world, params, x, y, bx, by, cx, cy, far, out, drivers, tx, ty, mode, chased):
    """P*_j for every dog: the collecting points, then the formation of the driving dogs."""
    n = x.shape[0]
    n_dogs = bx.shape[0]
    r1 = world[W_R1]
    r2 = params[P.r2]
    r1sq = r1 * r1
    n_out = 0
    for i in range(n):
        o = (x[i] - cx) ** 2 + (y[i] - cy) ** 2 > r1sq
        out[i] = o
        n_out += o
    dux, duy = unit(cx - world[W_GX], cy - world[W_GY])
    if n_dogs == 1:
        if n_out > 0:
            ux, uy = unit(x[far] - cx, y[far] - cy)
            tx[0] = x[far] + r2 * ux
            ty[0] = y[far] + r2 * uy
            mode[0] = MODE_COLLECT
            chased[0] = far
        else:
            tx[0] = cx + (r1 + r2) * dux
            ty[0] = cy + (r1 + r2) * duy
            mode[0] = 1
            chased[0] = -1
        return
    n_drv = 0
    for j in range(n_dogs):
        if n_out > 0:
            best = -1
            best_d2 = fconst(r1, 0.0)
            for i in range(n):
                if out[i]:
                    d2 = (bx[j] - x[i]) ** 2 + (by[j] - y[i]) ** 2
                    if best < 0 or d2 < best_d2:
                        best = i
                        best_d2 = d2
            out[best] = False
            n_out -= 1
            ux, uy = unit(x[best] - cx, y[best] - cy)
            tx[j] = x[best] + r2 * ux
            ty[j] = y[best] + r2 * uy
            mode[j] = MODE_COLLECT
            chased[j] = best
        else:
            drivers[n_drv] = j
            n_drv += 1
    if n_drv == 0:
        return
    if params[P.spacing_all] > 0.5:
        spacing = fconst(r1, 0.5 * (22.0 / 7.0)) / fconst(r1, n_dogs)
    else:
        spacing = fconst(r1, math.pi) / fconst(r1, 2 * n_drv)
    absolute = params[P.absolute_roles] > 0.5
    for m in range(n_drv):
        j = drivers[m]
        mode[j] = 1 + m
        chased[j] = -1
        if m == 0:  # C, the centre of the formation
            tx[j] = cx + (r1 + r2) * dux
            ty[j] = cy + (r1 + r2) * duy
            continue
        if absolute and m >= 2:
            ref = j - 2
            left = (j + 1) % 2 == 0
        else:  # CL and CR beside C, then outwards
            ref = drivers[0] if m <= 2 else drivers[m - 2]
            left = m % 2 == 1
        rx = bx[ref] - cx
        ry = by[ref] - cy
        theta_ref = math.atan2(ry, rx)
        rho = math.sqrt(rx * rx + ry * ry)
        theta = theta_ref - spacing if left else theta_ref + spacing
        tx[j] = cx + rho * math.cos(theta)
        ty[j] = cy + rho * math.sin(theta)


@njit
def move(world, params, bx, by, ox, oy, draws, tx, ty, nbx, nby):
    """Eq. 3: b' = b + S_beta (unit(P* - b) + W_e jitter + W_beta_beta dog-dog repulsion + obstacle repulsion)."""
    n_dogs = bx.shape[0]
    zero = fconst(world[W_K], 0.0)
    k = world[W_K]
    s_beta = world[W_S_BETA]
    rbb = params[P.avoidance_range]
    rbb2 = rbb * rbb
    rbo = params[P.obstacle_range]
    rbo2 = rbo * rbo
    w_bo = params[P.w_obstacle]
    unit_noise = params[P.unit_jitter] > 0.5
    for j in range(n_dogs):
        fx, fy = unit(tx[j] - bx[j], ty[j] - by[j])
        jx, jy = box_jitter(draws[j, 0], draws[j, 1], params[P.jitter_amplitude], unit_noise)
        fx += params[P.w_jitter] * jx
        fy += params[P.w_jitter] * jy
        rx = zero
        ry = zero
        cnt = zero
        for m in range(n_dogs):
            if m == j:
                continue
            dx = bx[j] - bx[m]
            dy = by[j] - by[m]
            d2 = dx * dx + dy * dy
            if d2 < rbb2:
                px, py = m1_push(dx, dy, d2, fconst(zero, 1.0), k, rbb)
                rx += px
                ry += py
                cnt += fconst(zero, 1.0)
        if cnt > zero:
            inv = params[P.w_avoidance] / math.sqrt(cnt)
            fx += inv * rx
            fy += inv * ry
        if w_bo > zero:
            for q in range(ox.shape[0]):
                dx = bx[j] - ox[q]
                dy = by[j] - oy[q]
                d2 = dx * dx + dy * dy
                if d2 < rbo2:
                    px, py = m1_push(dx, dy, d2, w_bo, k, rbo)
                    fx += px
                    fy += py
        sx = s_beta * fx
        sy = s_beta * fy
        if params[P.clip] > 0.5:
            length = math.sqrt(sx * sx + sy * sy)
            if length > s_beta:
                sx *= s_beta / length
                sy *= s_beta / length
        nbx[j] = bx[j] + sx
        nby[j] = by[j] + sy


@njit
def keep_off(world, params, bx, by, nbx, nby, tx, ty, cx, cy, spread):
    """The circular path: a dog may cross the outer circle only near its target's bearing; otherwise its step
    is put back on the circle, at its proposed bearing or (quantised) walking from its own bearing."""
    if params[P.circular_path] < 0.5:
        return
    r1 = world[W_R1]
    base = spread if (params[P.furthest_outer] > 0.5 and spread > r1) else r1
    r_out = base + params[P.r2] + params[P.r3]
    tol = params[P.bearing_tolerance]
    wrap = params[P.angle_wrap] > 0.5
    quantised = params[P.quantised] > 0.5
    two_pi = fconst(r1, 2.0 * math.pi)
    for j in range(bx.shape[0]):
        px = nbx[j] - cx
        py = nby[j] - cy
        if px * px + py * py >= r_out * r_out:
            continue
        theta_p = math.atan2(py, px)
        theta_t = math.atan2(ty[j] - cy, tx[j] - cx)
        if angdiff(theta_p, theta_t, wrap) <= tol:
            continue
        qx = bx[j] - cx
        qy = by[j] - cy
        r = min(r_out, math.sqrt(qx * qx + qy * qy) + world[W_S_BETA])
        theta = theta_p
        if quantised:
            step = params[P.bearing_step]
            sp = math.atan2(qy, qx) % two_pi
            tp = theta_p % two_pi
            diff = sp - tp
            if diff > 0 and diff < fconst(r1, math.pi):
                theta = sp - step * math.ceil(diff / step)
            else:
                theta = sp + step * math.ceil(((tp - sp) % two_pi) / step)
        nbx[j] = cx + r * math.cos(theta)
        nby[j] = cy + r * math.sin(theta)


@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, cx, cy, far, spread, draws, scratch, iscratch,
         tx, ty, mode, chased, nbx, nby):  # fmt: skip
    targets(world, params, x, y, bx, by, cx, cy, far, iscratch[0], iscratch[1], tx, ty, mode, chased)
    move(world, params, bx, by, ox, oy, draws, tx, ty, nbx, nby)
    keep_off(world, params, bx, by, nbx, nby, tx, ty, cx, cy, spread)


ElFiqiDogs = Strategy(
    name="elfiqi-dogs",
    step=step,
    params=Params,
    draws=2,
    scratch=0,
    iscratch=2,
    description="the paper's dogs re-implemented through the public contract (examples/strategies)",
)
