"""The El-Fiqi et al. 2020 sheepdogs as a dog strategy (docs/model.md#single-dog, docs/model.md#multi-dog,
docs/model.md#dog-step, docs/model.md#circular-path): collect or drive, the task manager and formation for
several dogs, the dog force (Eq. 3) and the circular path. Its parameters are ``Scenario.dog`` and the
switches, so it takes no ``strategy_params``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shepherding.engine.contract import Strategy
from shepherding.engine.geometry import angdiff, box_jitter, m1_push, unit
from shepherding.engine.jit import fconst, njit
from shepherding.engine.world import MODE_COLLECT, W_GX, W_GY, W_K, W_R1, W_S_BETA

# --- the strategy's float slots (params) and int slots (flags) ---------------------------------------
R2, R3, R_BB, W_BB, W_EB, ETA_B, W_BO, R_BO, TOL, QSTEP, N_PARAMS = range(11)
OUTER, CIRC, WRAP, QUANT, SPACING, ROLES, JITTER, CLIP, N_FLAGS = range(9)


def pack(sc: Any, params: Any = None) -> tuple[list[float], list[int]]:
    """The strategy's rows for a scenario: ``dog`` parameters and the dogs' switches."""
    d, sw = sc.dog, sc.switches
    f = [0.0] * N_PARAMS
    f[R2] = d.r2
    f[R3] = d.r3
    f[R_BB] = d.avoidance_range
    f[W_BB] = d.w_avoidance
    f[W_EB] = d.w_jitter
    f[ETA_B] = d.jitter_amplitude
    f[W_BO] = d.w_obstacle if sw.dog_obstacle_repulsion else 0.0
    f[R_BO] = d.obstacle_range
    f[TOL] = d.bearing_tolerance
    f[QSTEP] = d.bearing_step
    i = [0] * N_FLAGS
    i[OUTER] = int(sw.outer_circle == "fixed")
    i[CIRC] = int(sw.circular_path)
    i[WRAP] = int(sw.angle_wrap)
    i[QUANT] = int(sw.bearing_quantised)
    i[SPACING] = int(sw.formation_spacing == "all")
    i[ROLES] = int(sw.formation_roles == "absolute")
    i[JITTER] = int(sw.jitter == "unit")
    i[CLIP] = int(sw.dog_step_clip)
    return f, i


@njit
def targets(world, params, flags, x, y, bx, by, cx, cy, far, out, drivers, tx, ty, mode, chased):
    """Collecting/driving points P*_j: docs/model.md#single-dog for one dog, the task manager of
    docs/model.md#multi-dog for several.

    ``out`` (N,) and ``drivers`` (M,) int are scratch. Writes targets ``tx, ty``, the mode per
    dog (0 collect, 1 + m for driving formation member d_m) and the chased sheep (-1 when driving).
    """
    n = x.shape[0]
    n_dogs = bx.shape[0]
    r1 = world[W_R1]
    r2 = params[R2]
    r1sq = r1 * r1
    n_out = 0
    for i in range(n):
        o = (x[i] - cx) ** 2 + (y[i] - cy) ** 2 > r1sq
        out[i] = o
        n_out += o
    dux, duy = unit(cx - world[W_GX], cy - world[W_GY])  # drive direction: from the goal through Gamma
    if n_dogs == 1:
        if n_out > 0:  # collect the sheep furthest from Gamma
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
    # Collecting assignment in ID order: each dog takes the out-of-flock sheep nearest to it (Eq. 6).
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
    # Driving formation (Eq. 10-13) around C, from the reference dogs' current positions.
    if flags[SPACING] == 1:
        theta_dist = fconst(r1, 0.5 * (22.0 / 7.0)) / fconst(r1, n_dogs)
    else:
        theta_dist = fconst(r1, math.pi) / fconst(r1, 2 * n_drv)
    absolute = flags[ROLES] == 1
    for m in range(n_drv):
        j = drivers[m]
        mode[j] = 1 + m
        chased[j] = -1
        if m == 0:
            tx[j] = cx + (r1 + r2) * dux
            ty[j] = cy + (r1 + r2) * duy
            continue
        if absolute and m >= 2:
            ref = j - 2  # the code: reference = dog ID-2, side by the parity of the (1-based) ID
            left = (j + 1) % 2 == 0
        else:
            ref = drivers[0] if m <= 2 else drivers[m - 2]
            left = m % 2 == 1
        rx = bx[ref] - cx
        ry = by[ref] - cy
        theta_ref = math.atan2(ry, rx)
        rho = math.sqrt(rx * rx + ry * ry)
        theta = theta_ref - theta_dist if left else theta_ref + theta_dist
        tx[j] = cx + rho * math.cos(theta)
        ty[j] = cy + rho * math.sin(theta)


@njit
def move(world, params, flags, bx, by, ox, oy, ud, tx, ty, nbx, nby):
    """Eq. 3 (+ dog-dog repulsion for M >= 2, + obstacles when switched on): b' = b + S_beta F_beta."""
    n_dogs = bx.shape[0]
    n_obs = ox.shape[0]
    zero = fconst(world[W_K], 0.0)
    k = world[W_K]
    s_beta = world[W_S_BETA]
    rbb = params[R_BB]
    rbb2 = rbb * rbb
    rbo = params[R_BO]
    rbo2 = rbo * rbo
    w_bo = params[W_BO]
    unit_noise = flags[JITTER] == 1
    for j in range(n_dogs):
        fx, fy = unit(tx[j] - bx[j], ty[j] - by[j])
        jx, jy = box_jitter(ud[j, 0], ud[j, 1], params[ETA_B], unit_noise)
        fx += params[W_EB] * jx
        fy += params[W_EB] * jy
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
            inv = params[W_BB] / math.sqrt(cnt)
            fx += inv * rx
            fy += inv * ry
        if w_bo > zero:
            for q in range(n_obs):
                dx = bx[j] - ox[q]
                dy = by[j] - oy[q]
                d2 = dx * dx + dy * dy
                if d2 < rbo2:
                    px, py = m1_push(dx, dy, d2, w_bo, k, rbo)
                    fx += px
                    fy += py
        sx = s_beta * fx
        sy = s_beta * fy
        if flags[CLIP] == 1:
            step = math.sqrt(sx * sx + sy * sy)
            if step > s_beta:
                sx *= s_beta / step
                sy *= s_beta / step
        nbx[j] = bx[j] + sx
        nby[j] = by[j] + sy


@njit
def circular_path(world, params, flags, bx, by, nbx, nby, tx, ty, cx, cy, max_dist):
    """docs/model.md#circular-path: a dog may enter the outer circle only near its target's bearing (seen from Gamma);
    otherwise its proposed position is put back on a circle of radius min(R_out, |b-Gamma| + S_beta)."""
    if flags[CIRC] == 0:
        return
    r1 = world[W_R1]
    base = max_dist if (flags[OUTER] == 0 and max_dist > r1) else r1
    r_out = base + params[R2] + params[R3]
    tol = params[TOL]
    wrap = flags[WRAP] == 1
    quantised = flags[QUANT] == 1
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
            # The code walks from the current bearing in bearing_step increments until it passes
            # the proposed one (both mapped to [0, 2pi)).
            step = params[QSTEP]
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
    """One step of the El-Fiqi dogs: targets P*_j (collect/drive, task manager, formation), Eq. 3, circular path."""
    targets(world, params, flags, x, y, bx, by, cx, cy, far, iscratch[0], iscratch[1], tx, ty, mode, chased)
    move(world, params, flags, bx, by, ox, oy, draws, tx, ty, nbx, nby)
    circular_path(world, params, flags, bx, by, nbx, nby, tx, ty, cx, cy, spread)


@njit
def walk(world, params, flags, x, y, bx, by, ox, oy, cx, cy, spread, draws, tx, ty, nbx, nby):
    """The dogs' step towards given targets P*: Eq. 3 and the circular path, as :func:`step` moves them towards
    the targets it chooses (the environments' ``waypoint`` actions)."""
    move(world, params, flags, bx, by, ox, oy, draws, tx, ty, nbx, nby)
    circular_path(world, params, flags, bx, by, nbx, nby, tx, ty, cx, cy, spread)


def circles(sc: Any, params: Any, sheep: np.ndarray, centres: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The circles of docs/model.md#circular-path round Gamma: R1 (flock radius), R1+R2 (the banned zone; the
    driving point lies on it) and the outer circle the dogs travel on: max(furthest sheep, R1) + R2 + R3
    (``outer_circle="furthest"``) or R1+R2+R3 (``"fixed"``)."""
    frames = len(centres)
    r1, r2, r3 = sc.r1, sc.dog.r2, sc.dog.r3
    if sc.switches.outer_circle == "furthest":
        furthest = np.linalg.norm(sheep - centres[:, None, :], axis=2).max(axis=1)
        outer = np.maximum(furthest, r1) + r2 + r3
    else:
        outer = np.full(frames, r1 + r2 + r3)
    return [("R1", np.full(frames, r1)), ("R1+R2", np.full(frames, r1 + r2)), ("outer", outer)]


def _reference(sc: Any, params: Any, state: Any, ud: np.ndarray):
    from shepherding.models.elfiqi.reference import dogs_step

    return dogs_step(sc, state, ud)


STRATEGY = Strategy(
    name="elfiqi",
    step=step,
    pack=pack,
    reference=_reference,
    draws=2,
    scratch=0,
    iscratch=2,
    walk=walk,
    circles=circles,
    description="the paper's dogs: collect/drive, task manager and formation, circular path (docs/model.md#elfiqi)",
)
