"""The Strömbom et al. 2014 agents (docs/model.md#strombom-sheep) as a Numba flock step, one environment.

Two variants (``Switches.strombom_variant``): ``true`` is Strömbom's model (unit-vector terms, n truly nearest
neighbours, grazing when the shepherd is out of range); ``authors-code`` is what the authors' simulator ran under
that name (docs/model.md#strombom-authors-code: the proposed model's sheep loop unregulated, the
argsort-as-rank neighbour bug). Draws: ``us`` (N,2) before the dogs' draws, ``ug`` (N,1) after them. With
several dogs, a ``true`` agent reacts to the nearest one (Strömbom's model has a single shepherd).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shepherding.engine.geometry import angle_noise, box_jitter, unit
from shepherding.engine.jit import fconst, njit
from shepherding.engine.world import W_S_PI

# --- the flock's float slots (params) and int slots (flags) ------------------------------------------
(
    RS, RA, RHO_A, C, RHO_S, H, E, GRAZE_P,
    R_PB, R_PO, W_V, W_L, W_PB, W_PP, W_EP, W_PO, ETA_P,
    N_PARAMS,
) = range(18)  # fmt: skip
VARIANT, GRAZE, NEIGHBOURS, JITTER, N_FLAGS = range(5)


def pack(sc: Any) -> tuple[list[float], list[int]]:
    """The flock's rows: ``strombom`` parameters with r_a per ``switches.strombom_range``, and for the authors'
    variant the El-Fiqi ``sheep`` weights and ranges it reuses."""
    st, s, sw = sc.strombom, sc.sheep, sc.switches
    f = [0.0] * N_PARAMS
    f[RS] = st.detection_range
    f[RA] = sc.strombom_ra
    f[RHO_A] = st.w_repulsion
    f[C] = st.w_attraction
    f[RHO_S] = st.w_shepherd
    f[H] = st.w_inertia
    f[E] = st.w_noise
    f[GRAZE_P] = st.graze_probability
    f[R_PB] = s.dog_sensing_range
    f[R_PO] = s.obstacle_range
    f[W_V] = s.w_inertia
    f[W_L] = s.w_cohesion
    f[W_PB] = s.w_dog
    f[W_PP] = s.w_avoidance
    f[W_EP] = s.w_jitter
    f[W_PO] = s.w_obstacle
    f[ETA_P] = s.jitter_amplitude
    i = [0] * N_FLAGS
    i[VARIANT] = int(sw.strombom_variant == "authors-code")
    i[GRAZE] = int(sw.strombom_grazing == "move")
    i[NEIGHBOURS] = sc.strombom_neighbours
    i[JITTER] = int(sw.jitter == "unit")
    return f, i


@njit
def kth_smallest(work, k):
    """The k-th smallest value (0-based) of ``work``, which is reordered in place (quickselect)."""
    lo = 0
    hi = work.shape[0] - 1
    while hi > lo:
        mid = (lo + hi) // 2
        # median of three as the pivot
        a, b, c = work[lo], work[mid], work[hi]
        pivot = max(min(a, b), min(max(a, b), c))
        i = lo
        j = hi
        while i <= j:
            while work[i] < pivot:
                i += 1
            while work[j] > pivot:
                j -= 1
            if i <= j:
                work[i], work[j] = work[j], work[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return work[k]
    return work[k]


@njit
def nearest_centre(x, y, i, n_nb, d2, work):
    """Mean position of sheep i's n_nb nearest other sheep (ties by index, as a stable argsort would
    break them). ``d2`` and ``work`` (N,) are scratch."""
    n = x.shape[0]
    for j in range(n):
        d2[j] = (x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2
    d2[i] = np.inf
    work[:] = d2
    kth = kth_smallest(work, n_nb - 1)  # O(N) and no allocation
    lx = fconst(x[0], 0.0)
    ly = fconst(x[0], 0.0)
    taken = 0
    for j in range(n):
        inside = d2[j] < kth
        lx += x[j] if inside else fconst(x[0], 0.0)
        ly += y[j] if inside else fconst(x[0], 0.0)
        taken += 1 if inside else 0
    for j in range(n):  # ties at the k-th distance, by index (usually just the k-th sheep itself)
        if taken == n_nb:
            break
        if d2[j] == kth:
            lx += x[j]
            ly += y[j]
            taken += 1
    inv = fconst(x[0], 1.0) / fconst(x[0], n_nb)
    return lx * inv, ly * inv


@njit
def buggy_centre(x, y, i, n_nb, d2):
    """The authors' neighbour selection: {k : 1 <= argsort(d)[k] <= n}, argsort read as ranks.

    See docs/model.md#strombom-authors-code.
    """
    n = x.shape[0]
    for j in range(n):
        d2[j] = (x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2
    order = np.argsort(d2, kind="mergesort")
    lx = fconst(x[0], 0.0)
    ly = fconst(x[0], 0.0)
    for k in range(n):
        if 1 <= order[k] <= n_nb:
            lx += x[k]
            ly += y[k]
    inv = fconst(x[0], 1.0) / fconst(x[0], n_nb)
    return lx * inv, ly * inv


@njit
def step(world, params, flags, x, y, vx, vy, bx, by, ox, oy, grid, us, ug, nx, ny, nvx, nvy, scratch, iscratch):
    """The flock step (docs/model.md#strategy-contract): Strömbom's agents, or the authors' variant of them."""
    if flags[VARIANT] == 1:
        _sheep_code(world, params, flags, x, y, vx, vy, bx, by, ox, oy, us, nx, ny, nvx, nvy, scratch[0])
    else:
        _sheep_true(world, params, flags, x, y, vx, vy, bx, by, us, ug, nx, ny, nvx, nvy, scratch[0], scratch[1])


@njit
def _nearest(xi, yi, bx, by):
    """The offset from the nearest dog to the agent at (xi, yi)."""
    qx = xi - bx[0]
    qy = yi - by[0]
    q2 = qx * qx + qy * qy
    for j in range(1, bx.shape[0]):
        px = xi - bx[j]
        py = yi - by[j]
        p2 = px * px + py * py
        if p2 < q2:
            qx, qy, q2 = px, py, p2
    return qx, qy


@njit
def _sheep_true(world, params, flags, x, y, vx, vy, bx, by, us, ug, nx, ny, nvx, nvy, d2, work):
    """docs/model.md#strombom-sheep: H' = h H + c C + rho_a R_a + rho_s R_s + e eps, step delta along unit(H')."""
    n = x.shape[0]
    zero = fconst(params[RA], 0.0)
    ra2 = params[RA] * params[RA]
    rs2 = params[RS] * params[RS]
    n_nb = flags[NEIGHBOURS]
    h, c, rho_a, rho_s, e = params[H], params[C], params[RHO_A], params[RHO_S], params[E]
    delta = world[W_S_PI]
    graze_moves = flags[GRAZE] == 1
    n_dogs = bx.shape[0]
    for i in range(n):
        xi = x[i]
        yi = y[i]
        rax = zero
        ray = zero
        for j in range(n):
            dx = xi - x[j]
            dy = yi - y[j]
            dd = dx * dx + dy * dy
            if j != i and dd < ra2:
                ux, uy = unit(dx, dy)
                rax += ux
                ray += uy
        rax, ray = unit(rax, ray)
        ex, ey = angle_noise(us[i, 0])
        # the nearest dog is the shepherd (Strömbom's agents know one; with one dog this is that dog)
        qx = xi - bx[0]
        qy = yi - by[0]
        if n_dogs > 1:
            qx, qy = _nearest(xi, yi, bx, by)
        if qx * qx + qy * qy < rs2:
            cx = zero
            cy = zero
            if n_nb > 0:
                lx, ly = nearest_centre(x, y, i, n_nb, d2, work)
                cx, cy = unit(lx - xi, ly - yi)
            rsx, rsy = unit(qx, qy)
            hx = h * vx[i] + c * cx + rho_a * rax + rho_s * rsx + e * ex
            hy = h * vy[i] + c * cy + rho_a * ray + rho_s * rsy + e * ey
        elif graze_moves and ug[i, 0] < params[GRAZE_P]:
            hx = h * vx[i] + rho_a * rax + e * ex
            hy = h * vy[i] + rho_a * ray + e * ey
        else:  # grazing, standing still this step
            nx[i] = xi
            ny[i] = yi
            nvx[i] = vx[i]
            nvy[i] = vy[i]
            continue
        ux, uy = unit(hx, hy)
        nvx[i] = ux
        nvy[i] = uy
        nx[i] = xi + delta * ux
        ny[i] = yi + delta * uy


@njit
def _sheep_code(world, params, flags, x, y, vx, vy, bx, by, ox, oy, us, nx, ny, nvx, nvy, d2):
    """The proposed model's force fusion with every term an unregulated unit-vector sum.

    See docs/model.md#strombom-authors-code.
    """
    n = x.shape[0]
    zero = fconst(params[RA], 0.0)
    ra2 = params[RA] * params[RA]
    rpb2 = params[R_PB] * params[R_PB]
    rpo2 = params[R_PO] * params[R_PO]
    n_nb = flags[NEIGHBOURS]
    unit_noise = flags[JITTER] == 1
    for i in range(n):
        xi = x[i]
        yi = y[i]
        avx = zero
        avy = zero
        for j in range(n):
            dx = xi - x[j]
            dy = yi - y[j]
            dd = dx * dx + dy * dy
            if j != i and dd < ra2:
                ux, uy = unit(dx, dy)
                avx += ux
                avy += uy
        cx = zero
        cy = zero
        if n_nb > 0:
            lx, ly = buggy_centre(x, y, i, n_nb, d2)
            cx, cy = unit(lx - xi, ly - yi)
        dgx = zero
        dgy = zero
        for j in range(bx.shape[0]):
            dx = xi - bx[j]
            dy = yi - by[j]
            if dx * dx + dy * dy < rpb2:
                ux, uy = unit(dx, dy)
                dgx += ux
                dgy += uy
        obx = zero
        oby = zero
        for q in range(ox.shape[0]):
            dx = xi - ox[q]
            dy = yi - oy[q]
            if dx * dx + dy * dy < rpo2:
                ux, uy = unit(dx, dy)
                obx += ux
                oby += uy
        jx, jy = box_jitter(us[i, 0], us[i, 1], params[ETA_P], unit_noise)
        fx = params[W_V] * vx[i] + params[W_L] * cx + params[W_PB] * dgx + params[W_PP] * avx
        fy = params[W_V] * vy[i] + params[W_L] * cy + params[W_PB] * dgy + params[W_PP] * avy
        fx += params[W_EP] * jx + params[W_PO] * obx
        fy += params[W_EP] * jy + params[W_PO] * oby
        ux, uy = unit(fx, fy)
        nvx[i] = ux
        nvy[i] = uy
        nx[i] = xi + world[W_S_PI] * ux
        ny[i] = yi + world[W_S_PI] * uy
