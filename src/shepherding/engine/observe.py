"""Observations and progress measures of a batch of environments, for the stepping core
(docs/environments.md#observations). Model-agnostic: they read positions only.

Coordinates are normalised to the field: a position p becomes p / L - 1/2 (the field is [-1/2, 1/2]^2, and
[-1, 1]^2 the field grown by L/2 on every side, where an action may take a dog), a displacement d becomes
d / L, a dog's velocity its last step over S_beta; every value is clipped to [-1, 1].
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from shepherding.engine.geometry import flock_stats
from shepherding.engine.jit import njit

# features: the fixed part of one dog's row (then 2 k nearest sheep, then 2 (M - 1) other dogs)
(
    F_X,  # the dog's position
    F_Y,
    F_VX,  # its velocity: last step / S_beta
    F_VY,
    F_CX,  # the flock centre Gamma, relative to the dog
    F_CY,
    F_FX,  # the sheep furthest from Gamma, relative to the dog
    F_FY,
    F_GX,  # the goal, relative to the dog
    F_GY,
    F_GCX,  # the goal relative to Gamma (the driving direction)
    F_GCY,
    F_SPREAD,  # the furthest sheep's distance from Gamma / L
    F_IN_GOAL,  # the fraction of the sheep in the goal
    N_FIXED,
) = range(15)


def feature_size(k_nearest: int, n_dogs: int) -> int:
    """Length of one dog's ``features`` row."""
    return N_FIXED + 2 * k_nearest + 2 * (n_dogs - 1)


@njit(inline="always")
def _clip(v):
    return min(max(v, -1.0), 1.0)


FEATURE_BLOCK = 16  # environments per block of features: their buffers are allocated once a block


@njit(inline="always")
def _insert(near_d, near_i, q, di, i):
    """Put sheep ``i`` at distance ``di`` into the sorted list at slot ``q`` or before, shifting the farther ones
    down (a tie stays behind: the lower index first)."""
    while q > 0 and di < near_d[q - 1]:
        near_d[q] = near_d[q - 1]
        near_i[q] = near_i[q - 1]
        q -= 1
    near_d[q] = di
    near_i[q] = i


@njit(inline="always")
def _nearest(d, kept, near_d, near_i):
    """The ``kept`` smallest of the distances ``d`` (N,) into ``near_d, near_i``, nearest first, ties by lower
    index (as a stable sort would): one pass, a sheep entering the short sorted list only when strictly nearer
    than its last, so the branch is rare once the list is full."""
    for i in range(kept):
        _insert(near_d, near_i, i, d[i], i)
    worst = near_d[kept - 1]
    for i in range(kept, d.shape[0]):
        if d[i] < worst:
            _insert(near_d, near_i, kept - 1, d[i], i)
            worst = near_d[kept - 1]


@njit(parallel=True)
def features(x, y, bx, by, pbx, pby, size, s_beta, gx, gy, gr, k, out):
    """One row per dog (out: (B, M, feature_size(k, M)) float32): see the F_* slots, then the k sheep nearest
    the dog (nearest first, relative to it; the last repeated when N < k), then the other dogs in ID order."""
    b, n = x.shape
    n_dogs = bx.shape[1]
    inv = 1.0 / size
    kept = min(k, n)
    r2 = gr * gr
    for blk in nb.prange((b + FEATURE_BLOCK - 1) // FEATURE_BLOCK):
        near_d = np.empty(k, dtype=np.float64)
        near_i = np.empty(k, dtype=np.int64)
        d = np.empty(n, dtype=np.float64)  # one dog's squared distances to the sheep
        first = np.int64(blk) * FEATURE_BLOCK
        for e in range(first, min(b, first + FEATURE_BLOCK)):
            xe = x[e]
            ye = y[e]
            cx, cy, far, spread = flock_stats(xe, ye)
            count = 0
            for i in range(n):
                count += (xe[i] - gx) ** 2 + (ye[i] - gy) ** 2 <= r2
            for j in range(n_dogs):
                row = out[e, j]
                dx0 = bx[e, j]
                dy0 = by[e, j]
                row[F_X] = _clip(dx0 * inv - 0.5)
                row[F_Y] = _clip(dy0 * inv - 0.5)
                row[F_VX] = _clip((dx0 - pbx[e, j]) / s_beta)
                row[F_VY] = _clip((dy0 - pby[e, j]) / s_beta)
                row[F_CX] = _clip((cx - dx0) * inv)
                row[F_CY] = _clip((cy - dy0) * inv)
                row[F_FX] = _clip((xe[far] - dx0) * inv)
                row[F_FY] = _clip((ye[far] - dy0) * inv)
                row[F_GX] = _clip((gx - dx0) * inv)
                row[F_GY] = _clip((gy - dy0) * inv)
                row[F_GCX] = _clip((gx - cx) * inv)
                row[F_GCY] = _clip((gy - cy) * inv)
                row[F_SPREAD] = _clip(spread * inv)
                row[F_IN_GOAL] = count / n
                for i in range(n):  # a pass of its own, which vectorises
                    d[i] = (xe[i] - dx0) ** 2 + (ye[i] - dy0) ** 2
                _nearest(d, kept, near_d, near_i)
                for q in range(k):
                    last = near_i[min(q, kept - 1)]  # fewer sheep than k: the last is repeated
                    row[N_FIXED + 2 * q] = _clip((xe[last] - dx0) * inv)
                    row[N_FIXED + 2 * q + 1] = _clip((ye[last] - dy0) * inv)
                c = N_FIXED + 2 * k
                for m in range(n_dogs):
                    if m != j:
                        row[c] = _clip((bx[e, m] - dx0) * inv)
                        row[c + 1] = _clip((by[e, m] - dy0) * inv)
                        c += 2


@njit(parallel=True)
def positions(x, y, vx, vy, bx, by, pbx, pby, size, s_beta, gx, gy, gr, out):
    """Every agent (out: (B, N + M + 1, 4) float32): a row (x, y, vx, vy) per sheep (vx, vy: its heading, the
    flock state's velocity vector), per dog (vx, vy: its last step / S_beta), then the goal (x, y, radius / L, 0)."""
    b, n = x.shape
    n_dogs = bx.shape[1]
    inv = 1.0 / size
    for e in nb.prange(b):
        for i in range(n):
            out[e, i, 0] = _clip(x[e, i] * inv - 0.5)
            out[e, i, 1] = _clip(y[e, i] * inv - 0.5)
            out[e, i, 2] = _clip(vx[e, i])
            out[e, i, 3] = _clip(vy[e, i])
        for j in range(n_dogs):
            r = n + j
            out[e, r, 0] = _clip(bx[e, j] * inv - 0.5)
            out[e, r, 1] = _clip(by[e, j] * inv - 0.5)
            out[e, r, 2] = _clip((bx[e, j] - pbx[e, j]) / s_beta)
            out[e, r, 3] = _clip((by[e, j] - pby[e, j]) / s_beta)
        r = n + n_dogs
        out[e, r, 0] = _clip(gx * inv - 0.5)
        out[e, r, 1] = _clip(gy * inv - 0.5)
        out[e, r, 2] = _clip(gr * inv)
        out[e, r, 3] = 0.0


# grid channels
G_SHEEP, G_DOGS, G_OBSTACLES, G_GOAL, N_CHANNELS = range(5)


@njit(parallel=True)
def grid(x, y, bx, by, ox, oy, size, gx, gy, gr, out):
    """An image of the field, out: (B, H, W, 4) uint8, one cell per L/W x L/H of the field.

    Row r holds y in [r L/H, (r+1) L/H) and column c holds x in [c L/W, (c+1) L/W), as the pictures draw the
    field (y growing downwards). Channels: sheep (64 per sheep in the cell, up to 255), dogs (255), obstacles
    (255) and the goal (255 for a cell whose centre is inside it). Agents off the field are not drawn.
    """
    b = x.shape[0]
    h, w = out.shape[1], out.shape[2]
    n = x.shape[1]
    n_dogs = bx.shape[1]
    n_obs = ox.shape[1]
    sx = w / size
    sy = h / size
    for e in nb.prange(b):
        img = out[e]
        img[:, :, :] = 0
        for r in range(h):
            cyv = (r + 0.5) / sy
            for c in range(w):
                cxv = (c + 0.5) / sx
                if (cxv - gx) ** 2 + (cyv - gy) ** 2 <= gr * gr:
                    img[r, c, G_GOAL] = 255
        for q in range(n_obs):
            c = int(math.floor(ox[e, q] * sx))
            r = int(math.floor(oy[e, q] * sy))
            if 0 <= r < h and 0 <= c < w:
                img[r, c, G_OBSTACLES] = 255
        for i in range(n):
            c = int(math.floor(x[e, i] * sx))
            r = int(math.floor(y[e, i] * sy))
            if 0 <= r < h and 0 <= c < w:
                img[r, c, G_SHEEP] = min(255, int(img[r, c, G_SHEEP]) + 64)
        for j in range(n_dogs):
            c = int(math.floor(bx[e, j] * sx))
            r = int(math.floor(by[e, j] * sy))
            if 0 <= r < h and 0 <= c < w:
                img[r, c, G_DOGS] = 255


@njit(inline="always")
def mean_goal_distance(x, y, gx, gy, gr, cap):
    """One environment's mean distance of the sheep ``x, y`` (N,) to the goal's edge (0 inside; each at most
    ``cap``), float64."""
    n = x.shape[0]
    total = 0.0
    for i in range(n):
        d = math.sqrt((x[i] - gx) ** 2 + (y[i] - gy) ** 2) - gr
        total += min(max(d, 0.0), cap)
    return total / n


@njit(parallel=True)
def goal_distance(x, y, gx, gy, gr, cap, out):
    """Each environment's mean distance of the sheep to the goal's edge (0 inside; each at most ``cap``), into
    out (B,) float64."""
    for e in nb.prange(x.shape[0]):
        out[e] = mean_goal_distance(x[e], y[e], gx, gy, gr, cap)


@njit(parallel=True)
def goal_progress(px, py, x, y, gx, gy, gr, cap, out):
    """Each environment's progress towards the goal: the :func:`goal_distance` of the sheep ``px, py`` (B, N)
    less that of ``x, y``, in one pass over the batch, into out (B,) float64."""
    for e in nb.prange(x.shape[0]):
        out[e] = mean_goal_distance(px[e], py[e], gx, gy, gr, cap) - mean_goal_distance(x[e], y[e], gx, gy, gr, cap)


@njit(parallel=True)
def sheep_goal_distances(x, y, gx, gy, gr, cap, out):
    """Each sheep's distance to the goal's edge (0 inside; at most ``cap``), into out (B, N) float64."""
    b, n = x.shape
    for e in nb.prange(b):
        for i in range(n):
            out[e, i] = min(max(math.sqrt((x[e, i] - gx) ** 2 + (y[e, i] - gy) ** 2) - gr, 0.0), cap)


@njit(parallel=True)
def nearest_dog(x, y, bx, by, out):
    """The dog nearest each sheep (the lowest ID on a tie), into out (B, N) int64."""
    b, n = x.shape
    n_dogs = bx.shape[1]
    for e in nb.prange(b):
        for i in range(n):
            best = 0
            best_d2 = (x[e, i] - bx[e, 0]) ** 2 + (y[e, i] - by[e, 0]) ** 2
            for j in range(1, n_dogs):
                d2 = (x[e, i] - bx[e, j]) ** 2 + (y[e, i] - by[e, j]) ** 2
                if d2 < best_d2:
                    best = j
                    best_d2 = d2
            out[e, i] = best
