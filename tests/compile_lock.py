"""One compile per kernel across the processes of a test run (docs/testing.md, "numba").

numba's on-disk cache (`cache=True`, in the source tree's __pycache__ or $NUMBA_CACHE_DIR)
lets a process load a kernel another one compiled -- but only once that one has finished
and saved it. On a cold cache the two pytest-xdist workers and `make test`'s background
material build (scripts/test_materials.py) otherwise compile the same fit kernels side by
side (~170 s of one core each on this project's 2-core machine), and two processes saving
one function's cache index at once can drop each other's entries.

`install()` wraps numba's `Dispatcher.compile` so that a process compiling a cached
function first takes an exclusive file lock named after that function (its module,
qualified name and source file) and the CPU it is compiled for: a second process wanting the same function waits for the
first, then finds its entry in numba's cache and loads it (numba's own
`Dispatcher.compile` tries the cache before compiling). While it waits, its core is free
for the other processes. The lock is re-entrant within a process (numba compiles callees
inside a caller's compile, a recursive function inside itself), taken inside numba's own
process-wide compiler lock (so one thread of a process at a time), released by the OS if
the process dies. A deadlock would need two kernels each calling the other (a cycle in the
call graph), which takigi's kernels do not have. Functions without an on-disk cache are not
locked (waiting would not save their compile).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import tempfile
from pathlib import Path

_held: set[str] = set()


def lock_dir() -> Path:
    """Where the lock files live ($TAKIGI_NUMBA_LOCKS, default <tmp>/takigi-numba-locks)."""
    return Path(os.environ.get("TAKIGI_NUMBA_LOCKS") or Path(tempfile.gettempdir()) / "takigi-numba-locks")


def _key(dispatcher) -> str:
    """The function and the CPU it is compiled for (numba's cache keys its entries by CPU
    name and features too: scripts/test_vector_widths.py's runs for another vector width
    compile their own code and need not wait for this one's)."""
    from numba.core import config

    f = dispatcher.py_func
    code = getattr(f, "__code__", None)
    where = (f"{f.__module__}:{f.__qualname__}:{getattr(code, 'co_filename', '')}:"
             f"{config.CPU_NAME or 'host'}:{config.CPU_FEATURES or ''}")
    return hashlib.sha1(where.encode()).hexdigest()[:20]


def install() -> bool:
    """Wrap numba's Dispatcher.compile (once per process). Returns False where numba is not
    importable or already wrapped."""
    try:
        from numba.core import dispatcher as nd
        from numba.core.caching import NullCache
        from numba.core.compiler_lock import global_compiler_lock
    except ImportError:
        return False
    original = nd.Dispatcher.compile
    if getattr(original, "_takigi_compile_lock", False):
        return False

    def compile(self, sig):
        if isinstance(getattr(self, "_cache", None), NullCache) or self._cache is None:
            return original(self, sig)
        with global_compiler_lock:
            key = _key(self)
            if key in _held:                      # a nested compile of the same function
                return original(self, sig)
            d = lock_dir()
            d.mkdir(parents=True, exist_ok=True)
            with open(d / f"{key}.lock", "a") as fh:
                fcntl.flock(fh, fcntl.LOCK_EX)
                _held.add(key)
                try:
                    return original(self, sig)
                finally:
                    _held.discard(key)
                    fcntl.flock(fh, fcntl.LOCK_UN)

    compile._takigi_compile_lock = True
    compile.__wrapped__ = original
    nd.Dispatcher.compile = compile
    return True
