"""Connecting to a Dask cluster for `--cluster local[:N]|ADDRESS` (docs/cluster.md).

`local` / `local:N` start a LocalCluster of N worker processes on this machine (N = the
CPU count by default), one thread each: the fit's compiled kernels are numba-parallel
inside a task already, so a worker runs one task at a time and its numba threads are set
to share the cores (`numba_threads_for`). Anything else is the address of a running
scheduler (`tcp://host:8786`, `host:8786`); the connection gives up after
CONNECT_TIMEOUT_S (or TAKIGI_CLUSTER_TIMEOUT seconds, from the environment) with an
InputError naming the address, instead of waiting.

dask.distributed is imported here only, when a cluster is asked for: a plain fit does
not pay for it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import sys
import time
import types
import uuid

from takigi.errors import InputError

CONNECT_TIMEOUT_S = 10.0     # seconds to reach a scheduler before the command gives up
ENTRY = "--cluster"


def parse(spec: str) -> tuple[str, int | None]:
    """("local", N or None) or ("address", spec) from a --cluster value; InputError if malformed."""
    if not isinstance(spec, str) or not spec.strip():
        raise InputError("name a cluster: local, local:N (N worker processes here) or a scheduler's address "
                         "(tcp://host:8786)", entry=ENTRY)
    spec = spec.strip()
    if spec == "local" or spec.startswith("local:"):
        n = spec[len("local:"):] if spec != "local" else ""
        if n == "":
            return "local", None
        if not n.isdigit() or int(n) < 1:
            raise InputError(f"local:N needs a whole number of workers >= 1, got {n!r}", entry=ENTRY)
        return "local", int(n)
    return "address", None


def connect_timeout() -> float:
    """Seconds to reach a scheduler: TAKIGI_CLUSTER_TIMEOUT where set (a number > 0), else
    CONNECT_TIMEOUT_S."""
    raw = os.environ.get("TAKIGI_CLUSTER_TIMEOUT")
    if raw is None:
        return CONNECT_TIMEOUT_S
    try:
        t = float(raw)
    except ValueError:
        t = -1.0
    if not t > 0:
        raise InputError(f"must be a number of seconds > 0, got {raw!r}", entry="TAKIGI_CLUSTER_TIMEOUT")
    return t


def numba_threads_for(n_workers: int) -> int:
    """numba threads per worker process of a LocalCluster of n_workers on this machine: the
    cores shared out, at least one."""
    return max(1, (os.cpu_count() or 1) // max(1, n_workers))


@contextlib.contextmanager
def connect(spec, *, timeout: float | None = None, quiet: bool = False):
    """Yield (client, numba_threads) for a --cluster value, closing what it started.

    spec: "local", "local:N", a scheduler address, or an existing distributed.Client (used
    as it is, not closed; tests share one cluster this way). numba_threads: the threads a
    task should give numba (LocalCluster: the cores shared out), None to leave the worker's
    own setting (NUMBA_NUM_THREADS in the worker's environment; default: all its cores).
    timeout: seconds to reach a scheduler (default `connect_timeout`)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:   # pragma: no cover - dask is in requirements.lock
        raise InputError(f"needs dask.distributed ({exc}); install requirements.lock", entry=ENTRY) from None
    _CLIENT_HERE[0] = True
    if isinstance(spec, Client):
        yield spec, None
        return
    kind, n = parse(spec)
    if kind == "local":
        n = n or (os.cpu_count() or 1)
        # the dashboard on a free port (it needs bokeh to draw; takigi does not install it)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
        try:
            with Client(cluster) as client:
                _print_dashboard(client, quiet)
                yield client, numba_threads_for(n)
        finally:
            cluster.close()
        return
    address = spec.strip()
    timeout = connect_timeout() if timeout is None else float(timeout)
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot reach a Dask scheduler at {address!r} within {timeout:g} s ({exc}); start one "
                         "(`dask scheduler`, docs/cluster.md) or check the address and port, or use local:N",
                         entry=ENTRY) from None
    except (ValueError, TypeError) as exc:
        raise InputError(f"{address!r} is not a scheduler address ({exc}); use tcp://host:8786, local or "
                         "local:N", entry=ENTRY) from None
    try:
        _print_dashboard(client, quiet)
        yield client, None
    finally:
        client.close()


def _value(x):
    """A task's function that returns its argument (`share`)."""
    return x


def share(client, value, name: str):
    """A future of `value` for every task to depend on, that the cluster can rebuild.

    Not `client.scatter(value, broadcast=True)`: scattered data has no recipe, and the
    scheduler's Active Memory Manager (on by default, every 2 s) drops a broadcast value's
    replicas down to the workers that still have tasks waiting on it. Near the end of a job
    that is one worker; when that worker dies (SIGKILL, out of memory) the scheduler loses
    the value for good and *forgets* every task that needs it, and the client's future ends
    "cancelled for reason: already forgotten" (distributed.scheduler.remove_worker: "lost
    scattered data, which can't be recovered"). A task that returns the value has a recipe
    (the pickled value, kept once by the scheduler), so a lost copy is computed again on the
    next worker that needs it, and the job goes on. Each worker fetches the value once,
    from a peer, the first time one of its tasks needs it (tests/cluster: the worker-kill test)."""
    return client.submit(_value, value, key=f"takigi-{name}-{uuid.uuid4().hex}")


FIT_CODE = ("takigi.fit.core", "takigi.capture.store", "takigi.fit.distributed")   # what a fit task runs
MERGE_CODE = ("takigi.capture.merge", "takigi.capture.store", "takigi.capture.distributed")


def code_digest(roots: tuple[str, ...] = FIT_CODE) -> str:
    """A digest of the code a task runs, as this process imported it: the bytecode and the
    simple constants of every takigi module reachable from `roots` through module globals,
    with takigi's, numpy's and numba's versions.

    A task compares it with the client's (`check_code`), so that workers running other code
    than the client (another install on a worker node, or a source tree edited after the
    client started: the workers of a LocalCluster import it afresh) are refused instead of
    writing tiles that differ from the one-process fit's. Compiled kernels are judged by
    their Python source (numba's dispatchers' py_func); numba's own cache is not looked at."""
    import numba
    import numpy

    import takigi
    h = hashlib.blake2b(digest_size=16)
    h.update(f"takigi {takigi.__version__} numpy {numpy.__version__} numba {numba.__version__}".encode())
    for name in sorted(set().union(*(_reachable(r) for r in roots))):
        h.update(name.encode())
        mod = sys.modules[name]
        for key in sorted(k for k in vars(mod) if not k.startswith("__")):
            part = _describe(getattr(mod, key), name)
            if part is not None:
                h.update(f"{key}={part};".encode())
    return h.hexdigest()


_WORKER_DIGESTS: dict = {}
_CLIENT_HERE = [False]      # a client connected from this process (an in-process worker: no digest kept)


def check_code(expected: str | None, roots: tuple[str, ...] = FIT_CODE) -> None:
    """InputError where this process's `code_digest(roots)` is not the client's `expected`
    (computed once per worker process: a worker's modules do not change under it; every
    time in the client's own process, whose modules tests may patch)."""
    if expected is None:
        return
    if _CLIENT_HERE[0]:
        got = code_digest(roots)
    else:
        if roots not in _WORKER_DIGESTS:
            _WORKER_DIGESTS[roots] = code_digest(roots)
        got = _WORKER_DIGESTS[roots]
    if got != expected:
        raise InputError(f"this worker (pid {os.getpid()}) runs other takigi code than the client (digest {got} "
                         f"against {expected}): another takigi, numpy or numba install on the worker, or the source "
                         "edited since the client started. Install the same takigi on every worker and restart "
                         "them (docs/cluster.md)", entry=ENTRY)


def _reachable(root: str) -> set[str]:
    """takigi modules reachable from module `root` by its globals (modules, and the modules
    of the functions and classes it imported), transitively."""
    import importlib
    seen, todo = set(), [root]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        mod = sys.modules.get(name) or importlib.import_module(name)
        package = hasattr(mod, "__path__")
        for v in vars(mod).values():
            if package and isinstance(v, types.ModuleType) and v.__name__.startswith(name + "."):
                continue                    # a submodule: an attribute once anything imported it
            other = v.__name__ if isinstance(v, types.ModuleType) else getattr(v, "__module__", None)
            if isinstance(other, str) and other.startswith("takigi.") and other in sys.modules \
                    and other not in seen and other != "takigi.cluster":
                todo.append(other)
    return seen


def _describe(v, module: str, depth: int = 0) -> str | None:
    """A deterministic text of a module global for `code_digest`: functions (and numba
    dispatchers, functools wrappers) by their code, classes defined in `module` by their
    methods, simple constants by value; None for anything else (arrays, caches, modules)."""
    if depth > 3:
        return None
    py = getattr(v, "py_func", None)                  # a numba dispatcher: its Python source
    if isinstance(py, types.FunctionType):
        v = py
    if isinstance(v, types.FunctionType):
        inner = getattr(v, "__wrapped__", None)
        if v.__module__ != module and inner is None:
            return f"<{v.__module__}.{v.__qualname__}>"    # imported: hashed with its own module
        code = _code(v.__code__)
        if isinstance(inner, types.FunctionType) or getattr(inner, "py_func", None) is not None:
            code += "|" + (_describe(inner, getattr(inner, "__module__", module), depth + 1) or "")
        return code
    if isinstance(v, type):
        if v.__module__ != module:
            return f"<{v.__module__}.{v.__qualname__}>"
        return "class{" + ",".join(f"{k}:{_describe(x, module, depth + 1)}" for k, x in sorted(vars(v).items())
                                    if not k.startswith("__") or k in ("__init__", "__call__")) + "}"
    return _const(v)


def _code(co: types.CodeType) -> str:
    return (co.co_code.hex() + repr(co.co_names) + repr(co.co_varnames) + "["
            + ",".join(_code(c) if isinstance(c, types.CodeType) else (_const(c) or "?") for c in co.co_consts) + "]")


def _const(v) -> str | None:
    """Constants and settings: scalars, tuples and sets of them; a list or dict global is a
    module's state (a counter, a cache), which differs between processes without the code
    differing."""
    if v is None or isinstance(v, (bool, int, float, complex, str, bytes)):
        return repr(v)
    if isinstance(v, tuple):
        parts = [_const(x) for x in v]
        return None if None in parts else "(" + ",".join(parts) + ")"
    if isinstance(v, (set, frozenset)):                   # settings (FASTMATH); hash-randomised order: sorted
        parts = [_const(x) for x in v]
        return None if None in parts else "{" + ",".join(sorted(parts)) + "}"
    return None


def _print_dashboard(client, quiet: bool) -> None:
    """"cluster dashboard: <link>" on stderr where the scheduler serves one (it needs bokeh,
    which takigi does not install: `pip install bokeh` on the scheduler's machine)."""
    link = None if quiet else _dashboard(client)
    if link:
        print(f"cluster dashboard: {link}", file=sys.stderr)


def _dashboard(client) -> str | None:
    """The scheduler's dashboard address, where it serves one."""
    try:
        return client.dashboard_link if "dashboard" in client.scheduler_info().get("services", {}) else None
    except Exception:   # an older scheduler's info without services: no link to print
        return None


def test_hook(what: str, done=None) -> None:
    """Test hooks (tests/cluster), active only where TAKIGI_TEST_HOOKS names a folder in the
    worker's environment. After a task finished a piece of work named `what` (a fit tile's
    path; a merge batch as "<partial store>#<first light>") it looks there for
    - `kill`, whose first line is `what`: the file is renamed to `kill.done` (once: one
      process wins the rename); where a second line gives a count, the task waits (at most
      300 s) until `done()` (the pieces finished so far) reaches it, then 1 s (the Active
      Memory Manager's time to drop replicas; tests set its interval short); then SIGKILL
      of this worker;
    - `hold`, whose first line is `what` or `*` (any piece) and whose optional second line
      is a count that `done()` must have reached: `hold.reached` is created and the task
      waits until `hold.release` exists (at most 300 s)."""
    d = os.environ.get("TAKIGI_TEST_HOOKS")
    if not d:
        return
    from pathlib import Path
    d = Path(d)
    for name in ("kill", "hold"):
        try:
            lines = (d / name).read_text().splitlines()
        except OSError:
            continue
        if not lines or lines[0] not in (what, "*" if name == "hold" else what):
            continue
        if name == "hold":
            if len(lines) > 1 and done is not None and done() < int(lines[1]):
                continue
            (d / "hold.reached").touch()
            _wait(lambda: (d / "hold.release").exists())
            continue
        try:
            os.rename(d / "kill", d / "kill.done")
        except OSError:
            continue                        # another process took it
        if len(lines) > 1 and done is not None:
            n = int(lines[1])
            _wait(lambda: done() >= n)
            time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGKILL)


def _wait(cond, limit_s: float = 300.0) -> None:
    t0 = time.monotonic()
    while not cond() and time.monotonic() - t0 < limit_s:
        time.sleep(0.05)
