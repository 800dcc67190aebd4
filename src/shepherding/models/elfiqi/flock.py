"""The El-Fiqi et al. 2020 sheep (docs/model.md#sheep-forces): Eq. 2, one environment, as a Numba flock step.

Arrays are one environment's: sheep ``x, y`` (N,), headings ``vx, vy`` (N,), dogs ``bx, by`` (M,), obstacle
centres ``ox, oy`` (K,). Random draws arrive as U[0,1) arrays (``us`` (N,2)), so the kernel and the NumPy
reference (:mod:`.reference`) can be fed the same numbers. All quantities are read at time t and the new state
is written to separate arrays (synchronous update).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shepherding.engine.bits import less_mask8, trailing_zeros
from shepherding.engine.exp64 import EXP_LIMIT, kernel_exp
from shepherding.engine.geometry import box_jitter, m1_push, unit
from shepherding.engine.jit import fconst, njit
from shepherding.engine.world import W_CELL, W_K, W_S_BETA, W_S_PI

# --- the flock's float slots (params) and int slots (flags) ------------------------------------------
R_PB, R_S, R_A, R_PO, W_L, W_PP, W_PB, W_PO, W_V, W_EP, ETA_P, R3, N_PARAMS = range(13)
M2N, JITTER, N_FLAGS = range(3)


def pack(sc: Any) -> tuple[list[float], list[int]]:
    """The flock's rows for a scenario: ``sheep`` parameters, R3 (the dog's influence length) and two switches."""
    s, sw = sc.sheep, sc.switches
    f = [0.0] * N_PARAMS
    f[R_PB] = s.dog_sensing_range
    f[R_S] = s.cohesion_range
    f[R_A] = s.avoidance_range
    f[R_PO] = s.obstacle_range
    f[W_L] = s.w_cohesion
    f[W_PP] = s.w_avoidance
    f[W_PB] = s.w_dog
    f[W_PO] = s.w_obstacle
    f[W_V] = s.w_inertia
    f[W_EP] = s.w_jitter
    f[ETA_P] = s.jitter_amplitude
    f[R3] = sc.dog.r3
    i = [0] * N_FLAGS
    i[M2N] = int(sw.m2_normaliser == "N")
    i[JITTER] = int(sw.jitter == "unit")
    return f, i


@njit(inline="always")
def neighbours(xi, yi, x, y, rs2, ra2, d2s):
    """Cohesion and the avoidance count of one sheep in one masked (vectorisable) pass over the flock: the sum
    of the offsets to the sheep inside R^s_pi_pi and the count inside R^a_pi_pi. The sheep itself adds a zero
    offset and counts once, so the sum points from p_i to its neighbours' mean. ``d2s`` receives the squared
    distances."""
    zero = fconst(xi, 0.0)
    sx = zero
    sy = zero
    close = zero
    for j in range(x.shape[0]):
        dx = x[j] - xi
        dy = y[j] - yi
        d2 = dx * dx + dy * dy
        d2s[j] = d2
        inr = d2 < rs2
        sx += dx if inr else zero
        sy += dy if inr else zero
        close += fconst(zero, 1.0) if d2 < ra2 else zero
    return sx, sy, close


@njit(inline="always")
def avoidance(i, xi, yi, x, y, d2s, ra, ra2, k, norm, near_w, near_x, near_y, vector_exp):
    """M2 of one sheep that has a neighbour inside R^a_pi_pi: the sum of exp(-k d / R^a) unit pushes away
    from its neighbours there, over ``norm`` (docs/model.md#sheep-forces).

    The neighbours are found 64 at a time (docs/performance.md#neighbour-masks): a pass over the squared distances
    ``d2s`` of the sheep-sheep pass turns ``d2 < R^a^2`` into a bit mask, 8 lanes a vector compare
    (:func:`~shepherding.engine.bits.less_mask8`), and the set bits are walked in increasing order, a branch per
    neighbour rather than one per sheep of the flock. As each neighbour is found its weight exp(-k d / R^a) is
    computed, with exp inlined when ``vector_exp`` (:func:`kernel_exp`, glibc's bits), and its weight and position
    are copied out (``near_w``, ``near_x``, ``near_y``), so the sum below reads them in order, not by gathers. The
    sum's loop is the one the kernel has always had, with exp(-k d / R^a) written exp(d (-k / R^a)) as LLVM computed
    it and now read from ``near_w``: LLVM vectorises it (16 terms at a time, then 4, then one by one), and that
    fixes the order of its additions, so changing the loop changes the bits of the result
    (docs/performance.md#exactness); calling exp inside it, even inlined, changes LLVM's choice
    (docs/performance.md#vectorised-exp).
    """
    zero = fconst(xi, 0.0)
    avx = zero
    avy = zero
    n = x.shape[0]
    one = np.uint64(1)
    n_close = 0
    c0 = -k / ra
    for lo in range(0, n, 64):
        hi = min(lo + 64, n)
        # d2 < R^a^2 as bits (written out here: as a function of its own, inlined, Numba wraps each call in
        # a reference count on d2s, two atomic calls per block, 10% of the flock step's instructions)
        mask = np.uint64(0)
        b = lo
        while b + 8 <= hi:  # 8 lanes a compare
            mask |= less_mask8(d2s, b, ra2) << np.uint64(b - lo)
            b += 8
        if b < hi and hi >= 8:  # the last lanes: the 8 that end at hi, shifted past those already seen
            mask |= (less_mask8(d2s, hi - 8, ra2) >> np.uint64(8 - (hi - b))) << np.uint64(b - lo)
        else:  # a flock of under 8 sheep: one at a time
            while b < hi:
                mask |= np.uint64(d2s[b] < ra2) << np.uint64(b - lo)
                b += 1
        if lo <= i < hi:
            mask &= ~(one << np.uint64(i - lo))
        while mask != 0:
            j = lo + np.int64(trailing_zeros(mask))
            if vector_exp:
                near_w[n_close] = kernel_exp(math.sqrt(d2s[j]) * c0)
            else:
                near_w[n_close] = math.exp(math.sqrt(d2s[j]) * c0)
            near_x[n_close] = x[j]
            near_y[n_close] = y[j]
            n_close += 1
            mask &= mask - one
    for c in range(n_close):
        w = near_w[c]
        ux, uy = unit(xi - near_x[c], yi - near_y[c])
        avx += w * ux
        avy += w * uy
    return avx / norm, avy / norm


@njit(inline="always")
def dog_push(xi, yi, bx, by, rpb2, ratio, k, r3, wrow, vector_exp):
    """Escape from the dogs: the sum of M1(s = S_beta/S_pi, d, R2, R2 + R3) over the dogs inside R_pi_beta.

    With ``vector_exp`` the factors exp(-k d / R3) are computed first, for every dog, into ``wrow`` (at least M
    long), with exp inlined (:func:`kernel_exp`), and the sum's loop reads them (a dog out of range has its
    factor computed and unused): the loop is otherwise the one the kernel has always had, s included, whose
    order of additions LLVM fixes when it vectorises it for 8 dogs or more (docs/performance.md#dogs-push)."""
    zero = fconst(xi, 0.0)
    dgx = zero
    dgy = zero
    m = bx.shape[0]
    if vector_exp:
        for j in range(m):
            dx = xi - bx[j]
            dy = yi - by[j]
            wrow[j] = kernel_exp(-k * math.sqrt(dx * dx + dy * dy) / r3)
        for j in range(m):
            dx = xi - bx[j]
            dy = yi - by[j]
            d2 = dx * dx + dy * dy
            if d2 < rpb2:
                w = ratio * wrow[j]
                ux, uy = unit(dx, dy)
                dgx += w * ux
                dgy += w * uy
        return dgx, dgy
    for j in range(m):
        dx = xi - bx[j]
        dy = yi - by[j]
        d2 = dx * dx + dy * dy
        if d2 < rpb2:
            px, py = m1_push(dx, dy, d2, ratio, k, r3)
            dgx += px
            dgy += py
    return dgx, dgy


@njit(inline="always")
def dog_push_all(x, y, bx, by, rpb2, ratio, k, r3, dgx, dgy):
    """:func:`dog_push` for every sheep at once, into ``dgx, dgy`` (N,): the dogs outside, the sheep inside, so
    the loop vectorises over the sheep (with :func:`~shepherding.engine.exp64.kernel_exp`). Each sheep's sum
    still runs over the dogs in order, one fused multiply-add per dog, as :func:`dog_push`'s scalar loop does
    for fewer than 8 dogs (docs/performance.md#dogs-push)."""
    zero = fconst(x[0], 0.0)
    n = x.shape[0]
    for i in range(n):
        dgx[i] = zero
        dgy[i] = zero
    for j in range(bx.shape[0]):
        bxj = bx[j]
        byj = by[j]
        for i in range(n):
            dx = x[i] - bxj
            dy = y[i] - byj
            d2 = dx * dx + dy * dy
            w = ratio * kernel_exp(-k * math.sqrt(d2) / r3)
            ux, uy = unit(dx, dy)
            inr = d2 < rpb2
            dgx[i] += w * ux if inr else zero
            dgy[i] += w * uy if inr else zero


@njit(inline="always")
def obstacle_push(xi, yi, grid, cell, rpo, rpo2, s_pi, k):
    """The obstacles' push: the sum of M1(s = S_pi, d, 0, R^a_pi_o), measured to the centre, over the obstacles
    inside R^a_pi_o, found in the 3x3 cells of ``grid`` around the sheep.

    Kept as the plain cell scan with a called exp, as before any optimisation: a bit-mask scan over each row
    (``ef3847f``) and an inlined exp each gave other last bits here, which changed the outcome of about 1% of the
    runs with many dogs and obstacles (docs/performance.md#exactness), so both were taken out."""
    gx0, gy0, ncx, ncy, gstart, gxs, gys = grid
    zero = fconst(xi, 0.0)
    obx = zero
    oby = zero
    if ncx > 0:
        cx = int(math.floor((xi - gx0) / cell))
        cy = int(math.floor((yi - gy0) / cell))
        for gy_ in range(max(cy - 1, 0), min(cy + 2, ncy)):
            for gx_ in range(max(cx - 1, 0), min(cx + 2, ncx)):
                c = gx_ + ncx * gy_
                for q in range(gstart[c], gstart[c + 1]):
                    dx = xi - gxs[q]
                    dy = yi - gys[q]
                    d2 = dx * dx + dy * dy
                    if d2 < rpo2:
                        px, py = m1_push(dx, dy, d2, s_pi, k, rpo)
                        obx += px
                        oby += py
    return obx, oby


@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, grid, us, ug, nx, ny, nvx, nvy, scratch, iscratch):
    """Eq. 2 for every sheep: F = W_v F_v + W_Lambda F_coh + W_pi_beta F_dog + W_pi_pi F_avoid
    + W_e F_eps + W_pi_o F_obs; the sheep steps S_pi along unit(F).

    ``grid`` is the obstacle cell list of :func:`shepherding.engine.grid.build_grid` (cell = R^a_pi_o);
    ``scratch`` (4, N) float is scratch: the squared distances of one sheep to the others, and its close
    neighbours' squared distances and positions. The flock contract: docs/model.md#strategy-contract.
    """
    d2s = scratch[0]
    near_w = scratch[1]
    near_x = scratch[2]
    near_y = scratch[3]
    dgxs = scratch[4]
    dgys = scratch[5]
    n = x.shape[0]
    zero = fconst(world[W_K], 0.0)
    k = world[W_K]
    rs2 = params[R_S] * params[R_S]
    ra = params[R_A]
    ra2 = ra * ra
    rpb2 = params[R_PB] * params[R_PB]
    rpo = params[R_PO]
    rpo2 = rpo * rpo
    cell = world[W_CELL]
    r3 = params[R3]
    ratio = world[W_S_BETA] / world[W_S_PI]  # s of M1 for the dog repulsion
    s_pi = world[W_S_PI]
    eta = params[ETA_P]
    m2_total = flags[M2N] == 1
    sqrt_n = math.sqrt(fconst(zero, n))
    unit_noise = flags[JITTER] == 1
    w_v, w_l, w_pb, w_pp, w_e, w_po = params[W_V], params[W_L], params[W_PB], params[W_PP], params[W_EP], params[W_PO]
    # kernel_exp has glibc's bits for |argument| < EXP_LIMIT: the arguments are at most k (avoidance, obstacles)
    # and k R_pi_beta / R3 (dogs)
    vector_exp = k < EXP_LIMIT and k * params[R_PB] < EXP_LIMIT * r3
    vector_dogs = vector_exp and bx.shape[0] < 8  # with 8 dogs or more, dog_push's loop sums 8 lanes at once
    if vector_dogs:
        dog_push_all(x, y, bx, by, rpb2, ratio, k, r3, dgxs, dgys)
    for i in range(n):
        xi = x[i]
        yi = y[i]
        sx, sy, close = neighbours(xi, yi, x, y, rs2, ra2, d2s)
        cohx, cohy = unit(sx, sy)
        avx = zero
        avy = zero
        if close > fconst(zero, 1.5):  # the sheep itself always counts once
            norm = sqrt_n if m2_total else math.sqrt(close - fconst(zero, 1.0))
            avx, avy = avoidance(i, xi, yi, x, y, d2s, ra, ra2, k, norm, near_w, near_x, near_y, vector_exp)
        if vector_dogs:
            dgx = dgxs[i]
            dgy = dgys[i]
        else:
            dgx, dgy = dog_push(xi, yi, bx, by, rpb2, ratio, k, r3, near_w, vector_exp and bx.shape[0] <= n)
        obx, oby = obstacle_push(xi, yi, grid, cell, rpo, rpo2, s_pi, k)
        jx, jy = box_jitter(us[i, 0], us[i, 1], eta, unit_noise)
        nvx[i] = w_v * vx[i] + w_l * cohx + w_pb * dgx + w_pp * avx + w_e * jx + w_po * obx  # F, for now
        nvy[i] = w_v * vy[i] + w_l * cohy + w_pb * dgy + w_pp * avy + w_e * jy + w_po * oby
    for i in range(n):  # headings and steps in a loop of their own: it vectorises (sqrt, division) over sheep
        hx, hy = unit(nvx[i], nvy[i])
        nvx[i] = hx
        nvy[i] = hy
        nx[i] = x[i] + s_pi * hx
        ny[i] = y[i] + s_pi * hy
