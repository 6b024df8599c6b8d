"""Per-texel reflectance fit (BTF level 0): batched Levenberg-Marquardt (docs/fit.md)."""

from takigi import simd as _simd

_simd.configure()        # before the fit's kernels compile: 512-bit vectors on AVX-512 CPUs (takigi.simd)

from takigi.fit import linkage as _linkage  # noqa: E402

_linkage.install()       # before the fit's kernels compile: each kernel calls its own copies (takigi.fit.linkage)

from takigi.fit.core import fit, holdout_mask  # noqa: E402, F401
