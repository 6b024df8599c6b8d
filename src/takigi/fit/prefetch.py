"""A software prefetch hint for numba-compiled loops (LLVM's `llvm.prefetch`).

numba exposes no prefetch; this intrinsic emits one `prefetcht0` for the cache line that
holds `arr.ravel()[i]`. It is a hint only: it never faults (an address past the array is
allowed by the instruction, but callers clamp i anyway) and never changes a result.
Used by core._prepare_tile_rows, whose reads hop between lights 12 KiB apart (one light
plane of a 32 x 32 tile), a stride the hardware prefetchers do not follow.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def prefetch(typingctx, arr, i):
    """prefetch(arr, i): hint that the line holding element i of C-contiguous arr (flat
    index) will be read soon (read access, keep in all cache levels)."""
    if not isinstance(arr, types.Array) or not isinstance(i, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        aryty, ity = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        itemsize = context.get_abi_sizeof(context.get_data_type(aryty.dtype))
        off = builder.mul(context.cast(builder, args[1], ity, types.intp), context.get_constant(types.intp, itemsize))
        i8p = ir.IntType(8).as_pointer()
        ptr = builder.gep(builder.bitcast(ary.data, i8p), [off])
        i32 = ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        builder.call(fn, [ptr, i32(0), i32(3), i32(1)])      # read, locality 3, data cache
        return context.get_dummy_value()

    return types.void(arr, i), codegen


@intrinsic
def row(typingctx, arr, i0, i1):
    """row(arr, i0, i1): arr[i0, i1] of a 4-D array as a 1-D C-contiguous view of its
    shape[2] * shape[3] elements, without a copy, for arrays whose last two axes are
    contiguous (the caller checks: strides[3] == itemsize, strides[2] == shape[3] itemsize),
    as a window arr[:, y0:y1, x0:x1] of a C array is. numba's own ravel of such a slice,
    typed 'A', copies. The view holds no reference (no refcount traffic per call): valid
    while arr is, which the caller guarantees."""
    if not isinstance(arr, types.Array) or arr.ndim != 4 or not isinstance(i0, types.Integer) \
            or not isinstance(i1, types.Integer):
        return None
    retty = types.Array(arr.dtype, 1, "C")

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        shape = cgutils.unpack_tuple(builder, ary.shape, 4)
        strides = cgutils.unpack_tuple(builder, ary.strides, 4)
        a = context.cast(builder, args[1], signature.args[1], types.intp)
        b = context.cast(builder, args[2], signature.args[2], types.intp)
        off = builder.add(builder.mul(a, strides[0]), builder.mul(b, strides[1]))
        i8p = ir.IntType(8).as_pointer()
        data = builder.bitcast(builder.gep(builder.bitcast(ary.data, i8p), [off]), ary.data.type)
        itemsize = context.get_constant(types.intp, context.get_abi_sizeof(context.get_data_type(aryty.dtype)))
        out = context.make_array(retty)(context, builder)
        context.populate_array(out, data=data, shape=cgutils.pack_array(builder, [builder.mul(shape[2], shape[3])]),
                               strides=cgutils.pack_array(builder, [itemsize]), itemsize=itemsize, meminfo=None)
        return out._getvalue()

    return retty(arr, i0, i1), codegen
