"""Bit tricks for the kernels: a 64-bit count of trailing zeros (``llvm.cttz``, one ``tzcnt`` instruction).

Used to walk the set bits of a mask in increasing order, so a loop visits the few entries of an array that pass
a test, in index order, with a branch per entry found rather than one per entry tested
(docs/performance.md#neighbour-masks).
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def trailing_zeros(typingctx, word):
    """The number of trailing zero bits of a uint64 (64 for 0)."""
    if word != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 0))

    return types.uint64(types.uint64), codegen
