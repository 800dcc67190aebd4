"""Numba settings shared by every kernel, and a dtype-preserving constant helper."""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

# fastmath lets LLVM vectorise the masked reductions of the sheep-sheep loop; error_model="numpy" keeps
# divisions free of Python's ZeroDivisionError checks (and branches).
JIT = dict(cache=True, fastmath=True, error_model="numpy", nogil=True)


def njit(*args, **kwargs):
    opts = {**JIT, **kwargs}
    if args and callable(args[0]):
        return nb.njit(**opts)(args[0])
    return nb.njit(*args, **opts)


def fconst(ref, value):
    """``value`` as the float type of ``ref`` (so float32 kernels stay float32)."""
    return type(ref)(value)


@overload(fconst, inline="always")
def _fconst(ref, value):
    if isinstance(ref, types.Float) and ref.bitwidth == 32:
        return lambda ref, value: np.float32(value)
    return lambda ref, value: np.float64(value)
