"""Vector width of takigi's numba kernels (docs/fit.md, "Vector width").

numba compiles every kernel for the host CPU, but LLVM's tuning for AVX-512 CPUs prefers
256-bit vectors (its `prefer-256-bit` feature, chosen against the clock drop of early
AVX-512 parts). The fit's mixed-precision LM is float32 arithmetic over 2,160 lights per
texel, and on this project's AVX-512 machines 512-bit vectors (16 lights each) make it
~10 % faster (docs/fit.md: LM 69.4 -> 62.5 us per texel, one thread, same minutes).

`configure()` runs when takigi is imported, before numba is: on a CPU with AVX-512 it sets
NUMBA_CPU_FEATURES to the host's own features with `-prefer-256-bit` appended, so LLVM may
use the full width. It changes nothing when TAKIGI_VECTOR_WIDTH=256 is set, when
NUMBA_CPU_FEATURES is already set (the user's choice wins), when numba was imported first
(its configuration is read once), or on CPUs without AVX-512. The setting applies to every
numba kernel of the process (numba has no per-function target features); results differ
from 256-bit code only in the rounding of reordered fast-math sums.
"""

from __future__ import annotations

import os
import sys

ENV = "TAKIGI_VECTOR_WIDTH"


def configure() -> int | None:
    """Let numba use 512-bit vectors on AVX-512 CPUs (module docstring). Returns 512 when
    it did, None when it left numba's default."""
    if os.environ.get(ENV, "").strip() == "256" or "NUMBA_CPU_FEATURES" in os.environ or "numba" in sys.modules:
        return None
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:           # no LLVM, or a host it cannot describe: numba's default
        return None
    if "+avx512f" not in features.split(","):
        return None
    os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"
    return 512
