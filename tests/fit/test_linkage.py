"""takigi.fit.linkage (docs/cluster.md, "Same code in every process"): with the fit imported,
a kernel's calls to other takigi functions bind to the copies compiled inside its own
library, so the code it runs does not depend on what else the process loaded first; other
numba code links as numba does; `import takigi` alone leaves numba's linking alone.

The end-to-end property (a process that compiled the kernels and one that loaded them from
the cache fit bit-identically) is in tests/cluster/test_fit_cluster.py and, on cold caches,
bench/bench_compile_origin.py."""

import importlib.util
import subprocess
import sys

import llvmlite.binding as ll
import numpy as np
import pytest

import takigi.fit  # noqa: F401  (installs the hook)
from takigi.fit import linkage

# a callee too large for LLVM to inline everywhere (several loops), called from 10 places
TOY = '''
import numpy as np
from numba import njit

@njit(fastmath=True)
def callee(a):
    s = 0.0
    for i in range(a.size):
        s += a[i] * a[i]
    u = 0.0
    for i in range(a.size):
        u += np.sqrt(a[i]) * s + np.exp(a[i] * 0.5)
    v = 1.0
    for i in range(a.size):
        v = v * 0.999 + np.log1p(a[i]) * u - np.sin(a[i] * v)
    w = 0.0
    for i in range(a.size):
        w += np.cos(a[i] + v) * np.tanh(a[i] * u)
    return s + u + v + w

@njit(fastmath=True)
def caller(a):
    t = 0.0
    for k in range(7):
        t += callee(a[k:]) * (k + 1)
    return t + callee(a[::2]) + callee(a[1::3]) + callee(a[:100])
'''


def _toy(tmp_path, modname):
    path = tmp_path / (modname.replace(".", "_") + ".py")
    path.write_text(TOY)
    spec = importlib.util.spec_from_file_location(modname, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[modname] = mod
    try:
        spec.loader.exec_module(mod)
        a = np.random.default_rng(1).random(1000).astype(np.float32)
        mod.caller(a)
        mod.callee(a)
        lib = mod.caller.overloads[mod.caller.signatures[0]].library
        own = mod.callee.overloads[mod.callee.signatures[0]].library
        return lib._final_module, own._final_module
    finally:
        del sys.modules[modname]


def _callee_defs(module):
    return {fn.name: fn for fn in module.functions if "6callee" in fn.name}


def test_a_takigi_kernel_calls_the_copies_inside_its_own_library(tmp_path):
    caller_mod, callee_mod = _toy(tmp_path, "takigi._linkage_toy")
    defs = _callee_defs(caller_mod)
    assert defs, "the toy's callee was inlined everywhere: make it larger"
    assert all(not fn.is_declaration for fn in defs.values())           # no call left to bind elsewhere
    assert {fn.linkage for fn in defs.values()} == {ll.Linkage.internal}
    # the callee's own library still exports it (Python calls it)
    assert ll.Linkage.external in {fn.linkage for fn in _callee_defs(callee_mod).values()}


def test_other_numba_code_links_as_numba_does(tmp_path):
    caller_mod, _ = _toy(tmp_path, "linkage_toy_elsewhere")
    defs = _callee_defs(caller_mod)
    assert defs
    assert {fn.linkage for fn in defs.values()} == {ll.Linkage.linkonce_odr}


def test_the_cache_key_says_which_linking_made_the_code():
    from numba.core.registry import cpu_target
    assert cpu_target.target_context.codegen().magic_tuple()[-1] == linkage.MARK


@pytest.mark.parametrize("imports, hooked", [("import takigi, takigi.models, takigi.capture, takigi.btf", False),
                                             ("import takigi.fit", True)])
def test_only_the_fit_installs_it(imports, hooked):
    code = (f"{imports}\nfrom numba.core.registry import cpu_target\n"
            "print(cpu_target.target_context.codegen().magic_tuple()[-1])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert (out.strip() == linkage.MARK) is hooked


def test_a_model_kernel_compiled_before_the_fit_is_imported_is_named():
    code = ("import numpy as np\nimport takigi.models.geometry as g\n"
            "g.frame_grad(0.1, 0.2, 0.3, np.zeros((12, 3)))\n"
            "import warnings\nwarnings.simplefilter('error')\nimport takigi.fit")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode != 0 and "takigi.models.geometry.frame_grad" in r.stderr
