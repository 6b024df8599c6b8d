"""Run a script with numba's own linking of takigi's kernels, i.e. without the hook that
`import takigi.fit` installs (takigi.fit.linkage): the baseline for measuring what the hook
changes. The kernels then compile as numba links them, and are cached under numba's own key.

    .venv/bin/python bench/unhooked.py bench/bench_fit.py --repeat 3
    .venv/bin/python bench/bench_compile_origin.py --unhooked   # uses the same switch
"""

from __future__ import annotations

import importlib.util
import os
import runpy
import sys


def skip_linkage_hook() -> None:
    """Make takigi.fit's `linkage.install()` a no-op in this process (before takigi.fit is imported)."""
    if "takigi.fit" in sys.modules:
        raise RuntimeError("takigi.fit is already imported: the hook is installed")
    import takigi                                     # the package only; takigi.fit is not imported
    path = os.path.join(takigi.__path__[0], "fit", "linkage.py")
    spec = importlib.util.spec_from_file_location("takigi.fit.linkage", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod._installed = True                             # install() returns at once
    sys.modules["takigi.fit.linkage"] = mod           # what takigi.fit's `from takigi.fit import linkage` finds


if __name__ == "__main__":
    if len(sys.argv) < 2:
        raise SystemExit(__doc__)
    skip_linkage_hook()
    script = sys.argv[1]
    sys.argv = sys.argv[1:]
    sys.path.insert(0, os.path.dirname(os.path.abspath(script)))
    runpy.run_path(script, run_name="__main__")
