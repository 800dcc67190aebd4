"""Geometry every model and strategy may use (docs/model.md#conventions): unit vectors, wrapped angles, the
regulated push M1, the box jitter and the flock statistics. Numba functions over one environment's arrays."""

from __future__ import annotations

import math

from shepherding.engine.jit import fconst, njit


@njit(inline="always")
def unit(dx, dy):
    """unit(v) = v/|v|, and the zero vector for v = 0 (like the C++ normalize())."""
    n2 = dx * dx + dy * dy
    if n2 > 0:
        inv = fconst(dx, 1.0) / math.sqrt(n2)
        return dx * inv, dy * inv
    return dx * fconst(dx, 0.0), dy * fconst(dx, 0.0)


@njit(inline="always")
def angdiff(a, b, wrap):
    """|a - b|, wrapped into [0, pi] (or the code's raw difference when ``wrap`` is false).

    See docs/model.md#switch-angle_wrap.
    """
    d = abs(a - b)
    if wrap:
        two_pi = fconst(a, 2.0 * math.pi)
        d = d % two_pi
        if d > fconst(a, math.pi):
            d = two_pi - d
    return d


@njit(inline="always")
def m1_push(dx, dy, d2, s, k, scale):
    """s exp(-k d / scale) unit(dx, dy) with d = sqrt(d2): the regulated push of Eq. 1 (M1)."""
    w = s * math.exp(-k * math.sqrt(d2) / scale)
    ux, uy = unit(dx, dy)
    return w * ux, w * uy


@njit(inline="always")
def box_jitter(u0, u1, eta, unit_noise):
    """F_epsilon from two U[0,1) draws: (U(-eta,eta), U(-eta,eta)) as in the authors' code, or a random unit
    vector (docs/model.md#switch-jitter)."""
    one = fconst(u0, 1.0)
    if unit_noise:
        a = fconst(u0, 2.0 * math.pi) * u0
        return math.cos(a), math.sin(a)
    return eta * (fconst(u0, 2.0) * u0 - one), eta * (fconst(u0, 2.0) * u1 - one)


@njit(inline="always")
def angle_noise(u):
    """A random unit vector from one U[0,1) draw: (cos 2 pi u, sin 2 pi u)."""
    a = fconst(u, 2.0 * math.pi) * u
    return math.cos(a), math.sin(a)


@njit
def flock_stats(x, y):
    """Centre of mass Gamma, the furthest sheep from it and that distance."""
    n = x.shape[0]
    cx = fconst(x[0], 0.0)
    cy = fconst(x[0], 0.0)
    for i in range(n):
        cx += x[i]
        cy += y[i]
    inv_n = fconst(x[0], 1.0) / fconst(x[0], n)
    cx *= inv_n
    cy *= inv_n
    best = fconst(x[0], -1.0)
    far = 0
    for i in range(n):
        d2 = (x[i] - cx) ** 2 + (y[i] - cy) ** 2
        if d2 > best:
            best = d2
            far = i
    return cx, cy, far, math.sqrt(best)
