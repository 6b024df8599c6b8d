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
import os
import sys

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
        if not quiet:
            link = _dashboard(client)
            if link:
                print(f"cluster dashboard: {link}", file=sys.stderr)
        yield client, None
    finally:
        client.close()


def _dashboard(client) -> str | None:
    """The scheduler's dashboard address, where it serves one."""
    try:
        return client.dashboard_link if "dashboard" in client.scheduler_info().get("services", {}) else None
    except Exception:   # an older scheduler's info without services: no link to print
        return None
