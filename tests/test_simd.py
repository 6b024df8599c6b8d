"""takigi.simd: numba's vector width set on import, only where the user has not chosen."""

import json
import os
import subprocess
import sys

import llvmlite.binding as llvm

PROBE = ("import json, os, sys\n{pre}\nimport takigi\n"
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
    assert _features_after_import(pre="import numba") is None       # numba configured first: left alone
