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

`install()` gives the linked copies of takigi's functions internal linkage in each library
before LLVM optimises it, so a kernel's calls bind to its own copies, inside its own object,
whatever else the process has loaded: the machine code a kernel runs is then the code it
was compiled to, the same in the process that compiled it and in every process that loads
it from the cache. Only functions whose mangled names are in the `takigi` package are
touched (other numba code in the process links as numba does), and only in processes that
import `takigi.fit`. numba's cache is keyed on the code generator's `magic_tuple`; the
installed hook adds `MARK` to it, so objects compiled without the hook (another takigi, or
a process that never imported the fit) are never loaded by a process with it, nor the
reverse.
"""

from __future__ import annotations

import sys
import warnings

PREFIX = "_ZN6takigi"          # the Itanium mangling numba gives every function of the takigi package
MARK = "takigi-internal-callees-1"
_installed = False


def internalize(module) -> int:
    """Give every linked-in `linkonce_odr` definition of a takigi function in the llvmlite
    ModuleRef `module` internal linkage; returns how many it changed."""
    import llvmlite.binding as ll

    n = 0
    for fn in module.functions:
        if not fn.is_declaration and fn.linkage == ll.Linkage.linkonce_odr and fn.name.startswith(PREFIX):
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
