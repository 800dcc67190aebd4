"""A uniform cell list of the (static) obstacles, so a sheep only visits the 3x3 cells around it.

Cells are as wide as the sheep's obstacle range R^a_pi_o, so every obstacle within range of a sheep
lies in one of the nine cells around the sheep's cell. Built once per episode.
"""

from __future__ import annotations

import math

import numpy as np

from shepherding.engine.jit import njit


@njit
def build_grid(ox, oy, cell):
    """(origin_x, origin_y, ncx, ncy, start, gx, gy): obstacles sorted by cell, CSR-style."""
    return build_grid_in(ox, oy, cell, np.zeros(1, np.int64))


@njit
def build_grid_in(ox, oy, cell, no_cells):
    """:func:`build_grid`, with ``no_cells`` (a (1,) int64 zero) as the cell starts of an empty grid, so that a
    step with no obstacles allocates nothing."""
    k = ox.shape[0]
    if k == 0:
        return ox.dtype.type(0.0), ox.dtype.type(0.0), 0, 0, no_cells, ox, oy  # empty: no copies
    x0 = ox.min()
    y0 = oy.min()
    ncx = int(math.floor((ox.max() - x0) / cell)) + 1
    ncy = int(math.floor((oy.max() - y0) / cell)) + 1
    cell_of = np.empty(k, np.int64)
    counts = np.zeros(ncx * ncy + 1, np.int64)
    for q in range(k):
        c = min(int((ox[q] - x0) / cell), ncx - 1) + ncx * min(int((oy[q] - y0) / cell), ncy - 1)
        cell_of[q] = c
        counts[c + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    gx = np.empty_like(ox)
    gy = np.empty_like(oy)
    for q in range(k):
        c = cell_of[q]
        gx[fill[c]] = ox[q]
        gy[fill[c]] = oy[q]
        fill[c] += 1
    return x0, y0, ncx, ncy, start, gx, gy
