"""exp in float64 with the bits of glibc's, as Numba code that LLVM can vectorise (docs/performance.md#vectorised-exp).

The kernels' results are fixed to the bit by the exp they call, which has been glibc's (``__exp_finite``, the
FMA variant on an x86-64 CPU with FMA). A call of it is scalar: a loop that calls ``math.exp`` runs one lane at
a time, and about a quarter of a kernel step went into those calls. This module is the same algorithm, written
out so that a loop of it vectorises:

    exp(x) = 2^(k/N) exp(r),   x = k ln2/N + r,   N = 128,   |r| <= ln2/2N
    2^(k/N) = scale (1 + tail)            (a 128-entry table of (tail, bits of scale))
    exp(r) - 1 ~ r + C2 r^2 + C3 r^3 + C4 r^4 + C5 r^5
    exp(x) = scale + scale (tail + exp(r) - 1)

This is the algorithm of Szabolcs Nagy's exp in Arm's optimized-routines, which glibc has used since 2.28, with
its constants. Every operation is the one glibc's FMA build performs, in the same order, with the same fused
multiply-adds (read from its machine code: the compiler contracted ``z + shift`` with ``z = x N/ln2``, the
reduction and the polynomial into six FMAs and the last step into one). The operations are emitted as LLVM
instructions without fast-math flags (``fma``, ``fadd`` ... below), so the kernels' ``fastmath`` cannot
reassociate them. The table is computed here
from its definition, in 60-digit decimal arithmetic; ``tests/test_kernel_exact.py`` checks its entries, and
``exp64`` against ``math.exp`` bit for bit on two million arguments.

:func:`exp64` covers every float64: the main path for 2^-54 <= |x| < 512, ``1 + x`` below that (glibc's
result), and otherwise ``math.exp`` itself (overflow, underflow, infinities and NaN, which the kernels do not
meet). :func:`exp64_main` is the main path alone, branch-free, and :func:`kernel_exp` is what the kernels call:
``exp64_main`` in float64, where the step has checked that its arguments stay below ``EXP_LIMIT``
(docs/performance.md#vectorised-exp), and ``math.exp`` in float32.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

from shepherding.engine.jit import njit

N_TABLE = 128
INVLN2N = float.fromhex("0x1.71547652b82fep+7")  # N / ln 2
NEGLN2HIN = float.fromhex("-0x1.62e42fefa0000p-8")  # -ln 2 / N, high part (its last bits zero)
NEGLN2LON = float.fromhex("-0x1.cf79abc9e3b3ap-47")  # -ln 2 / N, low part
C2 = float.fromhex("0x1.ffffffffffdbdp-2")
C3 = float.fromhex("0x1.555555555543cp-3")
C4 = float.fromhex("0x1.55555cf172b91p-5")
C5 = float.fromhex("0x1.1111167a4d017p-7")
SHIFT = float.fromhex("0x1.8p52")  # adding it rounds to an integer in the low bits


def _table() -> np.ndarray:
    """tab[2k] = bits of tail_k, tab[2k+1] = bits of scale_k - (k << 45): 2^(k/N) = scale_k (1 + tail_k), scale_k
    the double nearest 2^(k/N) and tail_k the double nearest the rest, relative."""
    out = np.empty(2 * N_TABLE, dtype=np.uint64)
    with localcontext() as ctx:
        ctx.prec = 60
        for k in range(N_TABLE):
            exact = Decimal(2) ** (Decimal(k) / Decimal(N_TABLE))
            scale = float(exact)  # Decimal -> float rounds correctly
            tail = float((exact - Decimal(scale)) / Decimal(scale))
            out[2 * k] = np.float64(tail).view(np.uint64)
            out[2 * k + 1] = (int(np.float64(scale).view(np.uint64)) - (k << 45)) & 0xFFFFFFFFFFFFFFFF
    return out


TABLE = _table()

_F64 = ir.DoubleType()
_I64 = ir.IntType(64)


def _binary(op):
    def typer(typingctx, a, b):
        if a != types.float64 or b != types.float64:
            return None

        def codegen(context, builder, signature, args):
            return getattr(builder, op)(args[0], args[1])  # no fast-math flags

        return types.float64(types.float64, types.float64), codegen

    return intrinsic(typer)


fadd = _binary("fadd")
fsub = _binary("fsub")
fmul = _binary("fmul")


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c rounded once (``llvm.fma.f64``)."""
    if not (a == b == c == types.float64):
        return None

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.fma", [_F64], ir.FunctionType(_F64, [_F64, _F64, _F64]))
        return builder.call(fn, args)

    return types.float64(types.float64, types.float64, types.float64), codegen


def _bitcast(source, target, ir_target, doc):
    def typer(typingctx, v):
        if v != source:
            return None

        def codegen(context, builder, signature, args):
            return builder.bitcast(args[0], ir_target)

        return target(source), codegen

    typer.__doc__ = doc
    return intrinsic(typer)


f64_bits = _bitcast(types.float64, types.uint64, _I64, "The bits of a float64 as a uint64.")
bits_f64 = _bitcast(types.uint64, types.float64, _F64, "The float64 whose bits are a uint64.")


@njit(inline="always")
def exp64_outside(x):
    """Whether x is outside the main path, 2^-54 <= |x| < 512 (glibc's test, on the top 12 bits)."""
    abstop = (f64_bits(x) >> np.uint64(52)) & np.uint64(0x7FF)
    return abstop - np.uint64(0x3C9) >= np.uint64(0x3F)


@njit(fastmath=False)
def exp64_main(x):
    """exp(x) for 2^-54 <= |x| < 512, glibc's bits; branch-free, so a loop of it vectorises."""
    kd = fma(x, INVLN2N, SHIFT)
    ki = f64_bits(kd)
    kd = fsub(kd, SHIFT)
    r = fma(kd, NEGLN2LON, fma(kd, NEGLN2HIN, x))
    idx = (ki & np.uint64(N_TABLE - 1)) << np.uint64(1)
    tail = bits_f64(TABLE[idx])
    sbits = TABLE[idx + np.uint64(1)] + (ki << np.uint64(45))
    r2 = fmul(r, r)
    tmp = fma(fmul(r2, r2), fma(r, C5, C4), fma(fma(r, C3, C2), r2, fadd(r, tail)))
    scale = bits_f64(sbits)
    return fma(scale, tmp, scale)


@njit(fastmath=False)
def exp64(x):
    """exp(x), the bits of glibc's exp, for any float64."""
    if exp64_outside(x):
        if (f64_bits(x) >> np.uint64(52)) & np.uint64(0x7FF) < np.uint64(0x3C9):
            return fadd(1.0, x)
        return math.exp(x)
    return exp64_main(x)


EXP_LIMIT = 512.0  # kernel_exp is glibc's exp, bit for bit, for |x| below this


def kernel_exp(x):
    """exp for a kernel loop that should vectorise: :func:`exp64_main` in float64 (glibc's bits for
    |x| < ``EXP_LIMIT``, finite x; the caller makes sure), ``math.exp`` in float32."""
    return math.exp(x)


@overload(kernel_exp, inline="always")
def _kernel_exp(x):
    if x == types.float64:
        return lambda x: exp64_main(x)
    return lambda x: math.exp(x)
