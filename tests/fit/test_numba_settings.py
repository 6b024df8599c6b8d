"""`import takigi` leaves the process's numba settings alone; the fit sets its vector width
(takigi.simd) only when `takigi.fit` is imported, and only while numba can still take it.

Each case runs in a fresh interpreter. The host is made to look like an AVX-512 CPU
(llvmlite's get_host_cpu_features patched), so the cases test the decision on any machine; no
kernel is compiled under the patched features."""

import json
import os
import subprocess
import sys

FAKE = "+avx2,+fma,+avx512f"

PROBE = """
import json, os, sys
import llvmlite.binding as llvm
class _Fake:
    def flatten(self):
        return {fake!r}
llvm.get_host_cpu_features = _Fake
{before}
first = [os.environ.get("NUMBA_CPU_FEATURES"), None]
{step}
import numba
from numba.core import config
print(json.dumps([first, [os.environ.get("NUMBA_CPU_FEATURES"), config.CPU_FEATURES]]))
"""


def _run(step, before=""):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", "TAKIGI_VECTOR_WIDTH")}
    code = PROBE.format(fake=FAKE, before=before, step=step)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_takigi_and_its_non_fit_packages_leave_numba_alone():
    first, after = _run("import takigi, takigi.capture, takigi.models, takigi.btf, takigi.lighting, takigi.sim")
    assert first == [None, None]
    assert after == first


def test_the_fit_asks_for_512_bit_vectors_before_numba_compiles():
    first, after = _run("import takigi.fit")
    assert first == [None, None]
    assert after == [FAKE + ",-prefer-256-bit"] * 2


def test_the_fit_leaves_a_compiled_numba_alone():
    # a kernel compiled first fixes numba's target machine: changing the features then would
    # only make config and code disagree
    first, after = _run("import takigi.fit", before="import numba\nnumba.njit(lambda: 1)()")
    assert first == after == [None, None]


def test_the_users_choice_wins():
    first, after = _run("os.environ['TAKIGI_VECTOR_WIDTH'] = '256'\nimport takigi.fit")
    assert after == first == [None, None]
