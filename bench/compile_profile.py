"""Per-function numba compile times of a pytest run (docs/testing.md, "numba").

Usage: python bench/compile_profile.py OUT.txt PYTEST_ARGS...
(with an empty NUMBA_CACHE_DIR for a cold cache, e.g.
`NUMBA_CACHE_DIR=$(mktemp -d) python bench/compile_profile.py out.txt -n 0 -q tests/capture/test_blocks.py`).

Listens to numba's "numba:compile" events (numba.core.event): each function's compile time
exclusive of the compiles nested in it (a caller's compile compiles its callees), wall-clock
seconds, so on a loaded machine the totals stretch with the load while the shares hold.
Writes the 40 largest to OUT.txt, with the total and the process's CPU time.
"""

from __future__ import annotations

import atexit
import sys
import time

import takigi  # noqa: F401  (before numba: takigi.simd's vector width)
import numba.core.event as ev

_stack: list[list[float]] = []
_rows: dict[str, list] = {}


class _Listener(ev.Listener):
    def on_start(self, event):
        _stack.append([time.perf_counter(), 0.0])

    def on_end(self, event):
        t0, nested = _stack.pop()
        dt = time.perf_counter() - t0
        if _stack:
            _stack[-1][1] += dt
        f = event.data["dispatcher"].py_func
        row = _rows.setdefault(f"{f.__module__}.{f.__qualname__}", [0, 0.0])
        row[0] += 1
        row[1] += dt - nested


def _write(path: str) -> None:
    total = sum(t for _, t in _rows.values())
    with open(path, "w") as f:
        f.write(f"total exclusive compile {total:.1f} s (wall) over {sum(n for n, _ in _rows.values())} compiles; "
                f"process CPU {time.process_time():.1f} s\n")
        for name, (n, t) in sorted(_rows.items(), key=lambda kv: -kv[1][1])[:40]:
            f.write(f"{t:8.1f} s {100 * t / max(total, 1e-9):5.1f} %  {n:3d}x  {name}\n")


if __name__ == "__main__":
    ev.register("numba:compile", _Listener())
    atexit.register(_write, sys.argv[1])
    import pytest

    sys.exit(pytest.main(sys.argv[2:]))
