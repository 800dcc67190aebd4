"""A uniform cell list of the (static) obstacles, so a sheep only visits the 3x3 cells around it.

Cells are as wide as the sheep's obstacle range R^a_pi_o, so every obstacle within range of a sheep
lies in one of the nine cells around the sheep's cell. Built once per episode, or kept per environment
(:func:`store_grids`) by the stepping core, whose episodes run one step a call.
"""

from __future__ import annotations

import math

import numpy as np

from shepherding.engine.jit import njit


@njit(inline="always")
def _extent(ox, oy, cell):
    """The grid's origin and size in cells, (origin_x, origin_y, ncx, ncy), of at least one obstacle."""
    x0 = ox.min()
    y0 = oy.min()
    return x0, y0, int(math.floor((ox.max() - x0) / cell)) + 1, int(math.floor((oy.max() - y0) / cell)) + 1


@njit
def build_grid(ox, oy, cell):
    """(origin_x, origin_y, ncx, ncy, start, gx, gy): obstacles sorted by cell, CSR-style."""
    k = ox.shape[0]
    if k == 0:
        return ox.dtype.type(0.0), ox.dtype.type(0.0), 0, 0, np.zeros(1, np.int64), ox, oy  # empty: no copies
    x0, y0, ncx, ncy = _extent(ox, oy, cell)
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


@njit
def grid_cells(ox, oy, cells, idx):
    """The most cells (ncx * ncy) of :func:`build_grid`'s grids of the environments ``idx`` (obstacles ``ox[e],
    oy[e]``, cell ``cells[e]``): 0 for none."""
    most = 0
    if ox.shape[1] == 0:
        return most
    for e in idx:
        _, _, ncx, ncy = _extent(ox[e], oy[e], cells[e])
        most = max(most, ncx * ncy)
    return most


@njit
def store_grids(ox, oy, cells, idx, origin, shape, start, gx, gy):
    """:func:`build_grid` of each environment e in ``idx`` (obstacles ``ox[e], oy[e]``, cell ``cells[e]``), kept in
    row e of ``origin`` (B, 2) (origin_x, origin_y), ``shape`` (B, 2) (ncx, ncy), ``start`` (B, W) (the cell
    starts; W at least ncx * ncy + 1), ``gx, gy`` (B, K) (the obstacles sorted by cell).
    :func:`grid_row` gives back the very tuple :func:`build_grid` returned."""
    for e in idx:
        x0, y0, ncx, ncy, st, sx, sy = build_grid(ox[e], oy[e], cells[e])
        origin[e, 0] = x0
        origin[e, 1] = y0
        shape[e, 0] = ncx
        shape[e, 1] = ncy
        for c in range(st.shape[0]):
            start[e, c] = st[c]
        for q in range(sx.shape[0]):
            gx[e, q] = sx[q]
            gy[e, q] = sy[q]


@njit(inline="always")
def grid_row(e, origin, shape, start, gx, gy):
    """Environment e's grid, kept by :func:`store_grids`, as :func:`build_grid`'s tuple."""
    return origin[e, 0], origin[e, 1], shape[e, 0], shape[e, 1], start[e], gx[e], gy[e]
