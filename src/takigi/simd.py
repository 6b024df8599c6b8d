"""Vector width of the fit's numba kernels (docs/fit.md, "Vector width").

numba compiles every kernel for the host CPU, but LLVM's tuning for AVX-512 CPUs prefers
256-bit vectors (its `prefer-256-bit` feature, chosen against the clock drop of early
AVX-512 parts). The fit's mixed-precision LM is float32 arithmetic over ~2,000 lights per
texel, and on AVX-512 machines 512-bit vectors (16 lights each) make it ~10 % faster
(bench/results/fit_speed_log.md).

`configure()` is what the fit calls when `takigi.fit` is imported; `import takigi` alone
leaves numba's settings as they are. On a CPU with AVX-512 it sets NUMBA_CPU_FEATURES (and
numba's `config.CPU_FEATURES`, if numba is loaded) to the host's own features with
`-prefer-256-bit` appended, so LLVM may use the full width. It changes nothing when
TAKIGI_VECTOR_WIDTH=256 is set, when NUMBA_CPU_FEATURES is already set (the user's choice
wins), once numba's CPU target has been created (numba fixes its target machine then: any
kernel compiled or loaded from the cache before `takigi.fit` was imported), or on CPUs
without AVX-512. numba has no per-function target features, so the setting then applies to
every numba kernel the process compiles; results differ from 256-bit code only in the
rounding of reordered fast-math sums.
"""

from __future__ import annotations

import os
import sys

ENV = "TAKIGI_VECTOR_WIDTH"
SUFFIX = ",-prefer-256-bit"


def _numba_target_fixed() -> bool:
    """True once numba's CPU target context (and with it LLVM's target machine, whose
    features are read at its creation) exists; False if numba is not loaded or not yet
    compiling. Unknown numba internals count as fixed: then nothing is changed."""
    if "numba" not in sys.modules:
        return False
    try:
        from numba.core.registry import cpu_target

        return "_toplevel_target_context" in vars(cpu_target)
    except Exception:
        return True


def host_features() -> str | None:
    """The host CPU's LLVM feature string, or None where LLVM cannot describe it."""
    try:
        import llvmlite.binding as llvm

        return llvm.get_host_cpu_features().flatten()
    except Exception:
        return None


def configure() -> int | None:
    """Let numba use 512-bit vectors on AVX-512 CPUs (module docstring). Returns 512 when
    it did (or had done), None when it left numba's settings alone."""
    if os.environ.get(ENV, "").strip() == "256":
        return None
    current = os.environ.get("NUMBA_CPU_FEATURES")
    if current is not None:
        return 512 if current.endswith(SUFFIX) and current == _wanted() else None
    if _numba_target_fixed():
        return None
    wanted = _wanted()
    if wanted is None:
        return None
    os.environ["NUMBA_CPU_FEATURES"] = wanted
    if "numba" in sys.modules:
        from numba.core import config

        config.CPU_FEATURES = wanted
    return 512


def _wanted() -> str | None:
    features = host_features()
    if features is None or "+avx512f" not in features.split(","):
        return None
    return features + SUFFIX
