"""takigi.simd: numba's vector width set when the fit is imported, only where the user has not chosen."""

import json
import os
import subprocess
import sys

import llvmlite.binding as llvm

PROBE = ("import json, os, sys\n{pre}\nimport takigi.fit\n"
         "print(json.dumps(os.environ.get('NUMBA_CPU_FEATURES')))")


def _features_after_import(pre="", **env):
    e = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", "TAKIGI_VECTOR_WIDTH")}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", PROBE.format(pre=pre)], env=e, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_512_bit_vectors_on_avx512_hosts_only():
    host = llvm.get_host_cpu_features().flatten()
    got = _features_after_import()
    if "+avx512f" in host.split(","):
        assert got == host + ",-prefer-256-bit"
    else:
        assert got is None


def test_the_users_choice_wins():
    assert _features_after_import(TAKIGI_VECTOR_WIDTH="256") is None
    assert _features_after_import(NUMBA_CPU_FEATURES="+avx2") == "+avx2"
    # a numba kernel compiled first: numba's target is fixed, left alone
    assert _features_after_import(pre="import numba\nnumba.njit(lambda: 1)()") is None


def _vector_widths_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "test_vector_widths.py"
    spec = importlib.util.spec_from_file_location("test_vector_widths_script", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_vector_width_plan_runs_what_the_host_can_and_says_what_it_skips():
    vw = _vector_widths_script()
    avx512_host = dict(vw.plan({"avx2", "fma", "avx512f"}))
    assert avx512_host["avx2"] is None and "main suite" in avx512_host["avx512"]
    avx2_host = dict(vw.plan({"avx2", "fma"}))
    assert "no AVX512F" in avx2_host["avx512"] and "main suite" in avx2_host["avx2"]


ASM_PROBE = """
import numpy as np, numba
@numba.njit(fastmath=True)
def dot(a, b):
    s = np.float32(0)
    for i in range(a.size):
        s += a[i] * b[i]
    return s
x = np.ones(4096, np.float32)
dot(x, x)
print(list(dot.inspect_asm().values())[0])
"""


def test_the_avx2_configuration_compiles_avx2_code():
    """scripts/test_vector_widths.py's `avx2` environment makes numba emit 256-bit AVX2 code
    and no AVX-512 (zmm) instruction, on any x86 host."""
    vw = _vector_widths_script()
    e = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME", "TAKIGI_VECTOR_WIDTH")}
    e.update(vw.CONFIGS["avx2"]["env"])
    asm = subprocess.run([sys.executable, "-c", ASM_PROBE], env=e, capture_output=True, text=True, check=True).stdout
    assert "ymm" in asm and "zmm" not in asm
