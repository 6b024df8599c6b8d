"""Builds the default bundle's BTF material set for `make test`, as a background process
started before the suite (scripts/test-run.sh; docs/testing.md, "The default materials").

The set (takigi.scene.materials.default_material_set: four weaves simulated -> merged ->
fitted -> pyramid) is the longest single piece of a cold run, ~500 s on one core. Built
here while the test workers run every test that does not need it (tests/conftest.py puts
those last), no core waits for it; the numba kernels it compiles are compiled once for the
whole run (tests/compile_lock.py). The tests that need it wait for this process's status
file, never start a second build: a failed build fails them, naming this log.

Usage: test_materials.py STATUS_JSON. Prints the build's progress; writes STATUS_JSON
(atomically) at the end: {"state": "ok", "path": ..., "seconds": ...} or {"state":
"failed", "error": ...}; exits 0 or 1.
"""

from __future__ import annotations

import json
import sys
import time
import traceback
from pathlib import Path


def _prepare_process() -> None:
    """What every process of the build needs before its first kernel compiles: the fit's
    vector width, as in the test processes, and the compile lock (the test workers wait for
    the kernels this build compiles, and it for theirs). Run by main() and, at import, in
    each weave process of the pool (spawned: it imports this file as __mp_main__)."""
    from takigi import simd

    simd.configure()
    tests = str(Path(__file__).resolve().parents[1] / "tests")
    if tests not in sys.path:
        sys.path.insert(0, tests)
    import compile_lock

    compile_lock.install()


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: test_materials.py STATUS_JSON", file=sys.stderr)
        return 2
    status = Path(argv[0])
    t0 = time.perf_counter()
    try:
        _prepare_process()
        from takigi.atomic import write_text_atomic
        from takigi.scene.materials import cache_root, default_material_set

        print(f"[materials] default material set under {cache_root() / 'btf-materials'} "
              "(built once, then cached)", flush=True)
        path = default_material_set(quiet=True, log=lambda m: print(f"[materials] {m}", flush=True))
    except BaseException as exc:        # every failure, Ctrl-C included, is reported to the waiting tests
        traceback.print_exc()
        doc = {"state": "failed", "error": f"{type(exc).__name__}: {exc}", "seconds": round(time.perf_counter() - t0, 1)}
        try:
            from takigi.atomic import write_text_atomic
            write_text_atomic(status, json.dumps(doc) + "\n")
        except Exception:               # the tests then see no status from a dead process: failed as well
            traceback.print_exc()
        print(f"[materials] FAILED after {doc['seconds']} s: {doc['error']}", flush=True)
        return 1
    seconds = round(time.perf_counter() - t0, 1)
    write_text_atomic(status, json.dumps({"state": "ok", "path": str(path), "seconds": seconds}) + "\n")
    print(f"[materials] ready in {seconds} s: {path}", flush=True)
    return 0


if __name__ == "__mp_main__":
    _prepare_process()
if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
