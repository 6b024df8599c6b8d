"""16 x 16 block transposes for numba-compiled loops, with an optional streaming store.

numba exposes no shuffles; these intrinsics emit the classic in-register transpose: 16 row
loads, four stages of pairwise shuffles (at stage d the rows i, i + d with i & d = 0 swap
their off-diagonal d x d blocks: the row index's bit d is exchanged with the column
index's, so after the four stages both indices are swapped), 16 column stores. LLVM
lowers each 16-lane shuffle to one or two permutes (vpermt2ps with AVX-512).

`transpose16_stream` writes each output row as a non-temporal ("streaming") store of one
whole 64-byte line: the line is not read for ownership first and does not displace the
cache. core._prepare_tile_rows uses it to write a tile's planar observations and weights
(53 MB for 32 x 32 texels of 2,160 lights), which every later pass reads texel by texel
long after (bench/results/fit_speed_log.md). A streaming store needs its line aligned (the caller checks) and a
`store_fence` before another thread may read what it wrote.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

BLOCK = 16


def _stage_masks(d):
    """Shuffle masks of stage d for the rows (a, b) = (i, i + d): lanes 0-15 index a, 16-31 b."""
    lo = [j if (j & d) == 0 else BLOCK + j - d for j in range(BLOCK)]
    hi = [j + d if (j & d) == 0 else BLOCK + j for j in range(BLOCK)]
    return lo, hi


def _element_type(dtype):
    if dtype == types.float32:
        return ir.FloatType()
    if dtype == types.uint8 or dtype == types.boolean:
        return ir.IntType(8)
    return None


def _transpose_intrinsic(stream):
    def transpose(typingctx, src, s0, ss, dst, d0, ds):
        if not (isinstance(src, types.Array) and isinstance(dst, types.Array) and src.dtype == dst.dtype
                and src.ndim == 1 and dst.ndim == 1 and _element_type(dst.dtype) is not None
                and all(isinstance(t, types.Integer) for t in (s0, ss, d0, ds))):
            return None
        def codegen(context, builder, sig, args):
            sty, _, _, dty, _, _ = sig.args
            s = context.make_array(sty)(context, builder, args[0])
            t = context.make_array(dty)(context, builder, args[3])
            s0_, ss_, d0_, ds_ = (context.cast(builder, args[k], sig.args[k], types.intp) for k in (1, 2, 4, 5))
            vec = ir.VectorType(_element_type(dty.dtype), BLOCK)
            i32 = ir.IntType(32)
            rows = []
            for r in range(BLOCK):
                off = builder.add(s0_, builder.mul(ss_, context.get_constant(types.intp, r)))
                rows.append(builder.load(builder.bitcast(builder.gep(s.data, [off]), vec.as_pointer()), align=1))
            for d in (8, 4, 2, 1):
                lo, hi = (ir.Constant(ir.VectorType(i32, BLOCK), [i32(x) for x in m]) for m in _stage_masks(d))
                new = list(rows)
                for i in range(BLOCK):
                    if not i & d:
                        new[i] = builder.shuffle_vector(rows[i], rows[i + d], lo)
                        new[i + d] = builder.shuffle_vector(rows[i], rows[i + d], hi)
                rows = new
            for c in range(BLOCK):
                off = builder.add(d0_, builder.mul(ds_, context.get_constant(types.intp, c)))
                # a streaming store needs its vector's own alignment (64 bytes for float32)
                st = builder.store(rows[c], builder.bitcast(builder.gep(t.data, [off]), vec.as_pointer()),
                                   align=BLOCK * context.get_abi_sizeof(vec.element) if stream else 1)
                if stream:
                    st.set_metadata("nontemporal", builder.module.add_metadata([i32(1)]))
            return context.get_dummy_value()

        return types.void(src, s0, ss, dst, d0, ds), codegen

    return transpose


transpose16 = intrinsic(_transpose_intrinsic(False))
transpose16.__doc__ = """transpose16(src, s0, ss, dst, d0, ds): dst[d0 + c ds + r] = src[s0 + r ss + c] for
r, c in 0..15; src, dst 1-D C arrays of one dtype (float32, uint8 or bool), indices in elements.
No bounds check: the caller keeps every index inside its array."""
transpose16_stream = intrinsic(_transpose_intrinsic(True))
transpose16_stream.__doc__ = """transpose16 with non-temporal stores: every dst + (d0 + c ds) must be aligned to
16 elements (64 bytes for float32, one whole line; a misaligned streaming store faults);
follow with store_fence(). Only whole lines gain: use it for float32."""


@intrinsic
def store_fence(typingctx):
    """store_fence(): a sequentially consistent fence (mfence on x86), which also orders the
    weakly ordered streaming stores before any later memory access, so that the threads of
    the next parallel region see them."""

    def codegen(context, builder, signature, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen
