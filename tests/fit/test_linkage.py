"""takigi.fit.linkage (docs/cluster.md, "Same code in every process"): with the fit imported,
a kernel's calls to other takigi functions, and its prange loops' launches, bind to the
copies compiled inside its own library, so the code it runs does not depend on what else
the process loaded first (a prange toy compiled in one process and loaded from the cache in
another gives the same output); other numba code links as numba does; `import takigi` alone
leaves numba's linking alone.

The end-to-end property (a process that compiled the kernels and one that loaded them from
the cache fit bit-identically) is in tests/cluster/test_fit_cluster.py and, on cold caches,
bench/bench_compile_origin.py."""

import importlib.util
import os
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


# a prange kernel whose loop body (a parfor gufunc) is a float32 fast-math reduction: the
# gufunc's own object and the copy linked into the kernel, optimised again there, are
# different machine code that rounds differently (7 of 64 rows differed between a process
# that compiled it and one that loaded it from the cache, without the gufunc copies
# internalised)
PRANGE_TOY = '''
import numpy as np
from numba import njit, prange

@njit(fastmath=True, parallel=True, cache=True)
def kern(a, out):
    for j in prange(out.size):
        s = np.float32(0.0)
        t = np.float32(1.0)
        for i in range(a.shape[1]):
            s += a[j, i] * np.exp(a[j, i] * np.float32(0.3))
            t = t * np.float32(0.9999) + a[j, i] * s * np.float32(1e-4)
        out[j] = s + t
'''

# run in a fresh process: import the toy under `modname` from `path`, call it, save its
# output and, if it compiled, the linkage of the gufunc definitions in the kernel's module
PRANGE_RUN = '''
import importlib.util, sys, numpy as np
import takigi.fit
path, modname, out = sys.argv[1:4]
spec = importlib.util.spec_from_file_location(modname, path)
mod = importlib.util.module_from_spec(spec)
sys.modules[modname] = mod
spec.loader.exec_module(mod)
r = np.zeros(64, np.float32)
mod.kern(np.random.default_rng(0).random((64, 1003)).astype(np.float32), r)
lib = mod.kern.overloads[mod.kern.signatures[0]].library
loaded = sum(mod.kern.stats.cache_hits.values())
links = [] if loaded else sorted({(fn.name.split(".")[0] == "__gufunc__", fn.linkage.name)
                                  for fn in lib._final_module.functions
                                  if "__numba_parfor_gufunc_" in fn.name and not fn.is_declaration})
np.save(out, r)
print(loaded, links)
'''


def _compile_then_load(tmp_path, modname):
    """The prange toy run by a process that compiles it into an empty cache, then by one that
    loads it from there: (the gufunc copies' linkages in the compiled kernel, the two outputs)."""
    src = tmp_path / "prange_toy.py"
    src.write_text(PRANGE_TOY)
    run = tmp_path / "run.py"
    run.write_text(PRANGE_RUN)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    outs, lines = [], []
    for kind in ("compile", "load"):
        out = tmp_path / f"{kind}.npy"
        r = subprocess.run([sys.executable, str(run), str(src), modname, str(out)], env=env, capture_output=True,
                           text=True, check=True)
        lines.append(r.stdout.split(maxsplit=1))
        outs.append(np.load(out))
    assert [n for n, _ in lines] == ["0", "1"]          # the first compiled, the second loaded
    return eval(lines[0][1]), outs


def test_a_takigi_prange_kernel_runs_the_same_code_compiled_or_loaded(tmp_path):
    links, (compiled, loaded) = _compile_then_load(tmp_path, "takigi._linkage_prange_toy")
    # the launcher ("__gufunc__.<gufunc>") is defined in the kernel's own module, internal
    # (LLVM then inlines the internal gufunc into it), so the launch cannot bind to the
    # launcher's or the gufunc's own objects
    assert (True, "internal") in links and {k for _, k in links} == {"internal"}
    np.testing.assert_array_equal(compiled, loaded)


def test_other_prange_kernels_link_as_numba_does(tmp_path):
    links, (compiled, loaded) = _compile_then_load(tmp_path, "linkage_prange_toy_elsewhere")
    assert links == [(False, "linkonce_odr"), (True, "weak_odr")]
    # the launch binds to the gufunc's own object in the compiling process, to the kernel's
    # copy in the loading one: the toy's reduction rounds differently (the fault the hook
    # removes in takigi's kernels; if numba ever makes the copies agree, this fails and the
    # toy no longer shows it)
    assert not np.array_equal(compiled, loaded)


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
