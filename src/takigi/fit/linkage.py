"""One compiled copy per caller: takigi's numba functions keep, in every kernel that calls
them, the copy compiled with that kernel (docs/cluster.md, "Same code in every process").

numba compiles a function that another jitted function calls as a library of its own, and
links a copy of that library's optimised LLVM module into each caller, where it is optimised
again with the caller; the copies are `linkonce_odr` ("all definitions are equivalent, keep
any one"). When the objects are loaded, the run-time linker binds every call to a symbol to
the *first* definition of that symbol it loaded. With fast-math (reassociation, contraction)
the copies are not equivalent: re-optimised in another module, a reduction over lights is
vectorised with another width or unrolling and rounds differently. A process that compiles
the kernels loads each callee's own library first (it compiles callees before callers), so
every call binds to the callee's own copy; a process that loads the kernels from numba's
cache loads only the callers' objects, so calls bind to whichever caller's copy came first.
The two run different machine code for the same source, hence fits that differ in the last
digits between the process that compiled and the processes that loaded.

The body of each `prange` loop is the same case. numba compiles it as a gufunc
(`__numba_parfor_gufunc_0x...`) in a library of its own, wraps it in a launcher
(`__gufunc__.<gufunc>`, in a second library) and links copies of both into the kernel as
`linkonce_odr` / `weak_odr` definitions, where they are optimised again; the kernel's launch
calls the launcher by symbol (numba.parfors.parfor_lowering.call_parallel_gufunc). The
compiling process loaded the gufunc's and launcher's own objects first, so its launch binds
to them; numba's cache keeps only the kernel's object, so a loading process runs the
kernel's copies, which fast-math re-optimised into other machine code.

`install()` gives the linked copies of takigi's functions, and the gufunc and launcher
copies in a takigi kernel's library, internal linkage before LLVM optimises the library, so
a kernel's calls and launches bind to its own copies, inside its own object, whatever else
the process has loaded: the machine code a kernel runs is then the code it was compiled to,
the same in the process that compiled it and in every process that loads it from the cache.
Only takigi's code is touched: functions whose mangled names are in the `takigi` package,
and gufunc copies only in a library that exports a takigi function (other numba code in the
process links as numba does), and only in processes that import `takigi.fit`. numba's
cache is keyed on the code generator's `magic_tuple`; the installed hook adds `MARK` to
it, so objects compiled without the hook, or with an earlier version of it (another takigi,
or a process that never imported the fit), are never loaded by a process with it, nor the
reverse.
"""

from __future__ import annotations

import sys
import warnings

PREFIX = "_ZN6takigi"          # the Itanium mangling numba gives every function of the takigi package
GUFUNC = "__numba_parfor_gufunc_"   # in a prange body's name and its launcher's, "__gufunc__.<body>"
MARK = "takigi-internal-callees-2"   # bumped whenever internalize() changes what it touches
_installed = False


def internalize(module) -> int:
    """In the llvmlite ModuleRef `module`, give internal linkage to every linked-in
    (`linkonce_odr` / `weak_odr`) definition of a takigi function and, if the module exports
    a takigi function (a takigi kernel's library), of a parfor gufunc or its launcher;
    returns how many it changed."""
    import llvmlite.binding as ll

    linked = (ll.Linkage.linkonce_odr, ll.Linkage.weak_odr)
    fns = [fn for fn in module.functions if not fn.is_declaration]
    takigis = any(fn.linkage == ll.Linkage.external and fn.name.startswith(PREFIX) for fn in fns)
    n = 0
    for fn in fns:
        if fn.linkage in linked and (fn.name.startswith(PREFIX) or (takigis and GUFUNC in fn.name)):
            fn.linkage = ll.Linkage.internal
            n += 1
    return n


def compiled_before() -> list[str]:
    """The numba functions of takigi.models and takigi.fit (those the fit's kernels call)
    that this process has already compiled or loaded: code made without the hook, which
    kernels compiled after it would link in."""
    from numba.core.registry import CPUDispatcher

    out = []
    for name, mod in list(sys.modules.items()):
        if not name.startswith(("takigi.models", "takigi.fit")):
            continue
        for attr, d in list(vars(mod).items()):
            if isinstance(d, CPUDispatcher) and d.overloads and d.py_func.__module__ == name:
                out.append(f"{name}.{attr}")
    return out


def install() -> None:
    """Install the hook in this process's numba (idempotent); see the module docstring.
    Warns if a model or fit kernel was compiled in this process before: kernels compiled
    from now on link its unhooked code and may differ in the last digits from those of a
    process that imported `takigi.fit` first."""
    global _installed
    if _installed:
        return
    if "numba" in sys.modules:
        early = compiled_before()
        if early:
            warnings.warn("takigi.fit imported after these kernels were compiled: fits in this process may differ "
                          f"in the last digits from other processes' (takigi.fit.linkage): {early[:5]}",
                          RuntimeWarning, stacklevel=3)
    import numba
    from numba.core import codegen

    try:
        optimize = codegen.CPUCodeLibrary._optimize_final_module
        magic = codegen.JITCPUCodegen.magic_tuple
    except AttributeError as exc:
        raise RuntimeError(f"takigi.fit.linkage: numba {numba.__version__} lacks {exc.name}, which the fit hooks; "
                           "install the numba of requirements.lock") from exc

    def _optimize_final_module(self):
        internalize(self._final_module)
        return optimize(self)

    def magic_tuple(self):
        return magic(self) + (MARK,)

    codegen.CPUCodeLibrary._optimize_final_module = _optimize_final_module
    codegen.JITCPUCodegen.magic_tuple = magic_tuple
    _installed = True
