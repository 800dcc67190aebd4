"""The El-Fiqi et al. 2020 sheep (docs/model.md#sheep-forces): Eq. 2, one environment, as a Numba flock step.

Arrays are one environment's: sheep ``x, y`` (N,), headings ``vx, vy`` (N,), dogs ``bx, by`` (M,), obstacle
centres ``ox, oy`` (K,). Random draws arrive as U[0,1) arrays (``us`` (N,2)), so the kernel and the NumPy
reference (:mod:`.reference`) can be fed the same numbers. All quantities are read at time t and the new state
is written to separate arrays (synchronous update).
"""

from __future__ import annotations

import math
from typing import Any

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


@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, grid, us, ug, nx, ny, nvx, nvy, scratch, iscratch):
    """Eq. 2 for every sheep: F = W_v F_v + W_Lambda F_coh + W_pi_beta F_dog + W_pi_pi F_avoid
    + W_e F_eps + W_pi_o F_obs; the sheep steps S_pi along unit(F).

    ``grid`` is the obstacle cell list of :func:`shepherding.engine.grid.build_grid` (cell = R^a_pi_o);
    ``scratch[0]`` (N,) float and ``iscratch[0]`` (N,) int are scratch. The flock contract:
    docs/model.md#strategy-contract.
    """
    d2s = scratch[0]
    close_idx = iscratch[0]
    n = x.shape[0]
    n_dogs = bx.shape[0]
    gx0, gy0, ncx, ncy, gstart, gxs, gys = grid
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
    for i in range(n):
        xi = x[i]
        yi = y[i]
        # Cohesion and the avoidance count in one masked (vectorisable) pass. The sheep itself adds a
        # zero offset, so the sum points from p_i to its neighbours' mean.
        sx = zero
        sy = zero
        close = zero
        for j in range(n):
            dx = x[j] - xi
            dy = y[j] - yi
            d2 = dx * dx + dy * dy
            d2s[j] = d2
            inr = d2 < rs2
            sx += dx if inr else zero
            sy += dy if inr else zero
            close += fconst(zero, 1.0) if d2 < ra2 else zero
        cohx, cohy = unit(sx, sy)
        # Collision avoidance with M2 (only when a neighbour is inside R^a_pi_pi).
        avx = zero
        avy = zero
        if close > fconst(zero, 1.5):  # the sheep itself always counts once
            # Gather the few close neighbours first: a masked loop with exp inside gets if-converted
            # by the vectoriser into an exp for every sheep.
            n_close = 0
            for j in range(n):
                if d2s[j] < ra2 and j != i:
                    close_idx[n_close] = j
                    n_close += 1
            for c in range(n_close):
                j = close_idx[c]
                w = math.exp(-k * math.sqrt(d2s[j]) / ra)
                ux, uy = unit(xi - x[j], yi - y[j])
                avx += w * ux
                avy += w * uy
            norm = sqrt_n if m2_total else math.sqrt(close - fconst(zero, 1.0))
            avx /= norm
            avy /= norm
        # Escape from dogs: M1(s = S_beta/S_pi, d, R2, R2 + R3), no cut-off below R_pi_beta.
        dgx = zero
        dgy = zero
        for j in range(n_dogs):
            dx = xi - bx[j]
            dy = yi - by[j]
            d2 = dx * dx + dy * dy
            if d2 < rpb2:
                px, py = m1_push(dx, dy, d2, ratio, k, r3)
                dgx += px
                dgy += py
        # Obstacles: M1(s = S_pi, d, 0, R^a_pi_o), measured to the centre.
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
        jx, jy = box_jitter(us[i, 0], us[i, 1], eta, unit_noise)
        fx = w_v * vx[i] + w_l * cohx + w_pb * dgx + w_pp * avx + w_e * jx + w_po * obx
        fy = w_v * vy[i] + w_l * cohy + w_pb * dgy + w_pp * avy + w_e * jy + w_po * oby
        hx, hy = unit(fx, fy)
        nvx[i] = hx
        nvy[i] = hy
        nx[i] = xi + s_pi * hx
        ny[i] = yi + s_pi * hy
