"""tests/compile_lock.py: a process that wants a cached numba function another process is
compiling waits for it and loads the result from numba's cache instead of compiling it
again; nested and recursive compiles in one process do not deadlock."""

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import compile_lock
import takigi.fit  # noqa: F401  (installs takigi.fit.linkage, whose mark is in numba's cache key)

KERNELS = textwrap.dedent("""
    from numba import njit

    @njit(cache=True)
    def inner(x):
        return x * 2.0 + 1.0

    @njit(cache=True)
    def outer(a):
        s = 0.0
        for v in a:
            s += inner(v)
        return s

    @njit(cache=True)
    def fact(n):
        return 1 if n <= 1 else n * fact(n - 1)
""")

CHILD = textwrap.dedent("""
    import sys
    sys.path[:0] = [{tests!r}, {mod!r}]
    import compile_lock
    compile_lock.install()
    import takigi.fit  # the parent's linkage hook too: numba's cache key carries its mark
    import numpy as np
    import lockmod
    print("calling", flush=True)
    r = lockmod.outer(np.arange(4.0))
    print("result", r, "hits", sum(lockmod.outer.stats.cache_hits.values()),
          "misses", sum(lockmod.outer.stats.cache_misses.values()), flush=True)
""")


def _waiting_on_flock(pid: int) -> bool:
    """/proc/locks lists a process blocked on a lock as '<n>: -> FLOCK ... <pid>:...'."""
    for line in Path("/proc/locks").read_text().splitlines():
        parts = line.split()
        if len(parts) > 5 and parts[1] == "->" and parts[2] == "FLOCK" and parts[5].split(":")[0] == str(pid):
            return True
    return False


def _kernel_module(tmp_path, monkeypatch, name: str):
    """A fresh module `name` holding KERNELS (its own numba cache, beside it), importable,
    with this process's compile lock installed and its locks under tmp_path/locks."""
    import importlib

    monkeypatch.setenv("TAKIGI_NUMBA_LOCKS", str(tmp_path / "locks"))
    mod = tmp_path / name
    mod.mkdir()
    (mod / f"{name}.py").write_text(KERNELS)
    monkeypatch.syspath_prepend(str(mod))
    compile_lock.install()
    return mod, importlib.import_module(name)


def test_a_second_process_waits_and_loads_from_the_cache(tmp_path, monkeypatch):
    import numpy as np

    mod, lockmod = _kernel_module(tmp_path, monkeypatch, "lockmod")
    # hold outer's lock as a compiling process would, then start a second process wanting it
    key = compile_lock._key(lockmod.outer)
    lock = Path(compile_lock.lock_dir()) / f"{key}.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    import fcntl
    fh = open(lock, "a")
    fcntl.flock(fh, fcntl.LOCK_EX)
    child = subprocess.Popen([sys.executable, "-c", CHILD.format(tests=str(Path(__file__).parent), mod=str(mod))],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             env={**__import__("os").environ, "TAKIGI_NUMBA_LOCKS": str(tmp_path / "locks")})
    try:
        assert child.stdout.readline().strip() == "calling"
        # it blocks on the lock (not compiling): seen in /proc/locks; it cannot finish while we hold it
        while not _waiting_on_flock(child.pid):
            assert child.poll() is None, "the second process did not wait for the lock: " + child.stdout.read()
            time.sleep(0.05)
        compile_lock._held.add(key)          # this process compiles it under the lock it holds
        try:
            assert lockmod.outer(np.arange(4.0)) == 16.0
        finally:
            compile_lock._held.discard(key)
        assert sum(lockmod.outer.stats.cache_misses.values()) == 1      # compiled here, saved to the cache
    finally:
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()
    out, _ = child.communicate()
    assert child.returncode == 0, out
    assert "result 16.0 hits 1 misses 0" in out, out       # loaded what this process compiled


def test_nested_and_recursive_compiles_in_one_process(tmp_path, monkeypatch):
    import numpy as np

    _, lockmod2 = _kernel_module(tmp_path, monkeypatch, "lockmod2")
    assert lockmod2.outer(np.arange(3.0)) == 9.0        # outer's compile compiles inner inside it
    assert lockmod2.fact(5) == 120                      # a recursive function compiles itself inside itself
    assert not compile_lock._held
    assert sorted(p.suffix for p in (tmp_path / "locks").iterdir()) == [".lock"] * 3
