"""The fit's tiles on a Dask cluster (`takigi fit STORE --cluster ...`, docs/cluster.md).

One task per read block of the store (takigi.capture.blocks: the store's chunk tile, so
each chunk is decoded once, by one worker); the task fits the block's fit tiles with
core.fit_tile and writes each into the output's `<out>.partial/tiles/<y0>_<x0>.npz`
itself, atomically, exactly as the single-process fit does. The client sends a task only
the block's coordinates and gets back counts and timings: it never holds the tiles.

The light set's constants (takigi.fit.fitlights.FitLights, ~20 arrays of L values: 0.3 MB
for 2,520 lights) are one task's result that every fit task depends on (takigi.cluster.share:
a worker fetches it once; unlike scattered data, the cluster can rebuild it when the worker
holding the last copy dies). Resume is the fit's own (core.fit): fit_config.json has been checked against the
settings and the store's identity before any task is sent; blocks whose tiles are all on
disk are not sent, and a task skips any tile already written (a rerun after a worker or
the client died). Each task checks that the store it opens still has the identity the
fit was started on, so a store merged again mid-fit is refused, never mixed in.

Since fit_tile is a pure function of its tile and the light set (and the tile's numba
kernels give every texel the same result whatever the thread count), the tiles equal the
single-process fit's bit for bit (tests/cluster/test_fit_cluster.py), provided the workers
run the client's code: each task checks takigi.cluster.code_digest against the client's.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from takigi.errors import InputError


def group_by_block(tiles, block: int | None, tile: int) -> list[list[tuple[int, int, int, int]]]:
    """The fit tiles (iter_tiles_by_block order) grouped into tasks: one per aligned read
    block of `block` texels, or one per tile where the fit reads tile by tile (block None)."""
    step = block or tile
    groups: dict = {}
    for t in tiles:
        groups.setdefault((t[0] // step, t[2] // step), []).append(t)
    return list(groups.values())


def tile_path(tiles_dir, y0: int, x0: int) -> Path:
    """Where core.fit keeps (and looks for) a finished tile."""
    return Path(tiles_dir) / f"{y0}_{x0}.npz"


def fit_block(store_path: str, identity: str, tiles, block, lights, model: str, settings: dict, tiles_dir: str,
              numba_threads: int | None, code: str | None = None) -> dict:
    """A worker's task: fit the `tiles` of one block of the store at `store_path` that are not
    on disk yet and write each to `tiles_dir`. settings: opt_g, opt_f, max_iter, lobes,
    error_floor, noise (core.fit_tile's arguments); code: the client's
    takigi.cluster.code_digest (None: not checked). Returns counts, seconds (wall and this
    process's CPU) and the worker's peak resident memory."""
    import numba
    import numpy as np

    from takigi.atomic import atomic_file
    from takigi.capture.blocks import BlockReader
    from takigi.capture.store import open_store
    from takigi.fit.core import fit_tile
    from takigi.models import get_model

    from takigi.cluster import check_code, test_hook

    t0, c0 = time.perf_counter(), time.process_time()
    check_code(code)
    if numba_threads:
        numba.set_num_threads(min(int(numba_threads), numba.config.NUMBA_NUM_THREADS))
    todo = [t for t in tiles if not tile_path(tiles_dir, t[0], t[2]).is_file()]
    out = {"fitted": 0, "skipped": len(tiles) - len(todo), "pid": os.getpid(), "read_s": 0.0, "fit_s": 0.0}
    if not todo:
        return _finish(out, t0, c0)
    if not Path(tiles_dir).is_dir():
        raise InputError(f"this worker (pid {os.getpid()}) cannot see the fit's output folder; the workers need "
                         "the same shared file system and paths as the client (docs/cluster.md)", path=tiles_dir)
    try:
        cap = open_store(store_path)
    except InputError as exc:
        raise InputError(f"this worker (pid {os.getpid()}) cannot read the store ({exc.reason}); the workers "
                         "need the same shared file system and paths as the client (docs/cluster.md)",
                         path=store_path) from None
    if cap.identity != identity:
        raise InputError("the store changed since this fit started (merged again); its tiles cannot be mixed "
                         "with the earlier ones: delete the output's .partial folder and fit again", path=store_path)
    m = get_model(model)
    reader = BlockReader(cap, block) if block else cap
    s = settings
    for (y0, y1, x0, x1) in todo:
        t1 = time.perf_counter()
        obs, var = reader.read_tile(y0, y1, x0, x1)
        t2 = time.perf_counter()
        res = fit_tile(obs, var, lights, m, s["opt_g"], s["opt_f"], s["max_iter"], s["lobes"], s["error_floor"],
                       s["noise"])
        with atomic_file(tile_path(tiles_dir, y0, x0)) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **res)
        out["read_s"] += t2 - t1
        out["fit_s"] += time.perf_counter() - t2
        out["fitted"] += 1
        test_hook(str(tile_path(tiles_dir, y0, x0)),
                  lambda: sum(1 for _ in Path(tiles_dir).glob("[0-9]*.npz")))
    if block:
        reader.release()
    return _finish(out, t0, c0)


def _finish(out: dict, t0: float, c0: float) -> dict:
    """A task's timings: wall and CPU seconds (this process: the task's numba threads
    included) and the worker's peak resident set so far (bytes, `peak_rss`)."""
    out["task_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - c0
    out["peak_rss"] = peak_rss()
    return out


def peak_rss() -> int:
    """This process's peak resident set in bytes: VmHWM of /proc/self/status (Linux), else
    ru_maxrss. Not ru_maxrss on Linux: a worker process started by fork + exec inherits
    in ru_maxrss the forking parent's resident set (measured: a LocalCluster worker showed
    the 4 GB of the process that started it, against 0.27 GB of its own)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource
    import sys
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(r if sys.platform == "darwin" else r * 1024)


def fit_on_cluster(cluster, capture, part, tiles, block, tile: int, lights, model: str, settings: dict, *,
                   quiet: bool = False, description: str = "fitting") -> dict:
    """Fit every tile of `tiles` not yet in `part`/tiles on the cluster (`takigi.cluster.connect`
    spec or Client), with one progress bar for the whole job. Returns {"fitted": tiles fitted
    by the workers, "report": {workers seen, tasks sent, the tasks' seconds on the workers
    (total, median, max) and the wall-clock seconds from connected to the last result}}."""
    from takigi.cluster import ENTRY, code_digest, connect, share
    from takigi.progress import progress

    if part is None:
        raise InputError("a fit on a cluster writes its tiles into the output's folder: give -o/--output (out=)",
                         entry=ENTRY)
    store_path, identity = getattr(capture, "path", None), getattr(capture, "identity", None)
    if store_path is None or not isinstance(identity, str):
        raise InputError("a fit on a cluster reads an observation store (a directory written by `takigi capture "
                         "merge`) on the workers; in-memory arrays and .npz captures fit in one process",
                         entry=ENTRY)
    store_path = os.path.abspath(os.fspath(store_path))
    tiles_dir = os.path.abspath(os.fspath(Path(part) / "tiles"))
    groups = group_by_block(tiles, block, tile)
    todo = [g for g in groups if not all(tile_path(tiles_dir, t[0], t[2]).is_file() for t in g)]
    stats = {"fitted": 0, "tasks": len(todo), "workers": 0, "task_s": [], "cpu_s": [], "rss": {}, "read_s": 0.0,
             "fit_s": 0.0}
    n_done = len(tiles) - sum(len(g) for g in todo)
    # the tiles this run fits (a task rerun after its worker died skips the tiles it had written)
    n_missing = sum(1 for g in todo for t in g if not tile_path(tiles_dir, t[0], t[2]).is_file())
    with connect(cluster, quiet=quiet) as (client, numba_threads):
        t0 = time.perf_counter()
        from distributed import as_completed
        from distributed.client import FutureCancelledError
        from distributed.comm.core import CommClosedError
        from distributed.scheduler import KilledWorker

        stats["workers"] = len(client.scheduler_info().get("workers", {}))
        with progress(description, total=len(tiles), quiet=quiet) as advance:
            advance(n_done)
            if not todo:
                return _report(stats, t0)
            code = code_digest()
            lights_f = share(client, lights, "fitlights")
            futures = [client.submit(fit_block, store_path, identity, g, block, lights_f, model, settings, tiles_dir,
                                     numba_threads, code, pure=False) for g in todo]
            sizes = {f.key: len(g) for f, g in zip(futures, todo)}
            try:
                for fut in as_completed(futures):
                    r = fut.result()
                    stats["task_s"].append(r["task_s"])
                    stats["cpu_s"].append(r["cpu_s"])
                    stats["read_s"] += r["read_s"]
                    stats["fit_s"] += r["fit_s"]
                    stats["rss"][r["pid"]] = max(stats["rss"].get(r["pid"], 0), r["peak_rss"])
                    advance(sizes[fut.key])
            except KilledWorker as exc:
                raise InputError(f"a task's workers kept dying ({exc}); the tiles finished so far are kept in {part}: "
                                 "give the workers more memory (a block needs ~lights x block^2 x 24 bytes) and run "
                                 "again to resume", entry=ENTRY) from None
            except FutureCancelledError as exc:
                raise InputError(f"the cluster cancelled a task ({exc}); the tiles finished so far are kept in "
                                 f"{part}: run again to resume", entry=ENTRY) from None
            except (OSError, CommClosedError) as exc:     # the scheduler gone (killed, its node down)
                raise InputError(f"lost the Dask scheduler ({type(exc).__name__}: {exc}); the tiles finished so "
                                 f"far are kept in {part}: run the same command again to resume",
                                 entry=ENTRY) from None
            finally:
                client.cancel(futures)
        stats["fitted"] = n_missing
        return _report(stats, t0)


def _report(stats: dict, t0: float) -> dict:
    """fit_on_cluster's result: the tiles fitted and what the summary records of the run."""
    import numpy as np
    ts = np.asarray(stats["task_s"], float)
    cs = np.asarray(stats["cpu_s"], float)
    rep = {"workers": stats["workers"], "tasks": stats["tasks"], "wall_s": time.perf_counter() - t0,
           "task_s_total": float(ts.sum()), "task_s_median": float(np.median(ts)) if ts.size else None,
           "task_s_max": float(ts.max()) if ts.size else None, "task_cpu_s_total": float(cs.sum()),
           "task_read_s_total": stats["read_s"], "task_fit_s_total": stats["fit_s"],
           "worker_peak_rss_max": max(stats["rss"].values()) if stats["rss"] else None}
    return {"fitted": stats["fitted"], "report": rep}
