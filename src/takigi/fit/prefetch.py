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
