"""Numba settings shared by every kernel, and a dtype-preserving constant helper."""

from __future__ import annotations

import ctypes
import hashlib
import os
import sys
from pathlib import Path

import llvmlite.binding as llvm_binding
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


def _bind_exp() -> str:
    """Point the kernels' ``exp`` straight at glibc's exp kernel (docs/performance.md#exp); returns where it points.

    LLVM lowers ``math.exp`` to a call of the symbol ``exp``, which Numba binds to its helper ``numba_exp``,
    which calls glibc's ``exp``, a wrapper (errno handling) around its exp kernel ``__ieee754_exp``: three
    calls per exp, where the wrappers cost about a third as much as the exp itself and a tenth of a kernel
    step. glibc exports the kernel alone as ``__exp_finite`` (version GLIBC_2.15, kept for old binaries), so
    binding ``exp`` to it gives every exp the same bits through one call; the kernels' code does not change.
    Only with glibc, and after Numba has bound its own math symbols (which would otherwise replace this
    binding). ``SHEPHERDING_DIRECT_EXP=0`` keeps Numba's binding.
    """
    if os.environ.get("SHEPHERDING_DIRECT_EXP", "1") == "0" or not sys.platform.startswith("linux"):
        return "numba_exp"
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version.restype = ctypes.c_char_p
        version = libc.gnu_get_libc_version().decode()
        libc.dlvsym.restype = ctypes.c_void_p
        libc.dlvsym.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_char_p]
        address = libc.dlvsym(ctypes.CDLL("libm.so.6")._handle, b"__exp_finite", b"GLIBC_2.15")
    except (OSError, AttributeError):
        return "numba_exp"
    if not address:
        return "numba_exp"
    from numba.core.registry import cpu_target

    cpu_target.target_context  # noqa: B018 (initialises the target, which binds Numba's math symbols)
    llvm_binding.add_symbol("exp", address)
    return f"glibc {version} __exp_finite"


EXP_BINDING = _bind_exp()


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
