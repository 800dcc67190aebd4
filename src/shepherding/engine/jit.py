"""Numba settings shared by every kernel, and a dtype-preserving constant helper."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

_PACKAGE = Path(__file__).resolve().parent.parent


def _source_hash() -> str:
    """Hash of every kernel source file: Numba's cache only watches the file of each function, not
    the files it calls into, so a cache directory per source version keeps edits from being masked."""
    h = hashlib.sha1()
    for sub in ("engine", "models", "strategies"):
        for path in sorted((_PACKAGE / sub).rglob("*.py")):
            h.update(str(path.relative_to(_PACKAGE)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:12]


def _cache_dir() -> str:
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "shepherding", "numba"
    )
    return os.path.join(base, _source_hash())


nb.config.CACHE_DIR = _cache_dir()


def kernels_cached() -> bool:
    """Whether compiled kernels for this source version are already on disk."""
    return any(Path(nb.config.CACHE_DIR).rglob("*.nbi"))


# fastmath lets LLVM vectorise the masked reductions of the sheep-sheep loop; error_model="numpy" keeps
# divisions free of Python's ZeroDivisionError checks (and branches).
JIT = dict(cache=True, fastmath=True, error_model="numpy", nogil=True)


def _cacheable(fn) -> bool:
    """Numba caches only functions defined in a real file (not ``python -c`` or ``exec`` of a string)."""
    filename = getattr(getattr(fn, "__code__", None), "co_filename", "")
    return os.path.isfile(filename) or filename.startswith("<ipython-input")


def njit(*args, **kwargs):
    """``numba.njit`` with the project's settings (``JIT``); uncached where Numba could not cache."""
    opts = {**JIT, **kwargs}
    if args and callable(args[0]):
        fn = args[0]
        return nb.njit(**{**opts, "cache": opts["cache"] and _cacheable(fn)})(fn)

    def decorate(fn):
        return nb.njit(*args, **{**opts, "cache": opts["cache"] and _cacheable(fn)})(fn)

    return decorate


def fconst(ref, value):
    """``value`` as the float type of ``ref`` (so float32 kernels stay float32)."""
    return type(ref)(value)


@overload(fconst, inline="always")
def _fconst(ref, value):
    if isinstance(ref, types.Float) and ref.bitwidth == 32:
        return lambda ref, value: np.float32(value)
    return lambda ref, value: np.float64(value)
