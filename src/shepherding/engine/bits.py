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


@intrinsic
def less_mask8(typingctx, values, start, bound):
    """Bits b = 0..7 (as a uint64) of ``values[start + b] < bound``: one vector compare of 8 lanes, where a loop
    of scalar compares and shifts costs several instructions a lane. ``values`` is a contiguous 1-d float array
    and ``start + 8`` must not pass its end: the load is not bounds-checked."""
    if not (
        isinstance(values, types.Array)
        and values.ndim == 1
        and values.layout == "C"
        and isinstance(values.dtype, types.Float)
        and isinstance(start, types.Integer)
        and bound == values.dtype
    ):
        return None

    def codegen(context, builder, signature, args):
        arr, first, limit = args
        data = context.make_array(signature.args[0])(context, builder, arr).data
        first = context.cast(builder, first, signature.args[1], types.intp)
        lanes = ir.VectorType(context.get_value_type(signature.args[0].dtype), 8)
        vector = builder.load(builder.bitcast(builder.gep(data, [first]), lanes.as_pointer()), align=1)
        undefined = ir.Constant(lanes, ir.Undefined)
        splat = builder.insert_element(undefined, limit, ir.Constant(ir.IntType(32), 0))
        splat = builder.shuffle_vector(splat, undefined, ir.Constant(ir.VectorType(ir.IntType(32), 8), [0] * 8))
        bits = builder.bitcast(builder.fcmp_ordered("<", vector, splat), ir.IntType(8))
        return builder.zext(bits, ir.IntType(64))

    return types.uint64(values, start, bound), codegen
