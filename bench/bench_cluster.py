"""The fit on a Dask LocalCluster of 1 and 2 workers against one process (docs/cluster.md,
"Measured"; issue 26).

    .venv/bin/python bench/bench_cluster.py [--size 256] [--workers 1 2] [--lobes 2]
                                            [--theta-step 10] [--phi-step 20] [--numba-threads 1]
                                            [--block 64]

Renders a synthetic store (an OGM-like grid of lights: 10 x 20 degree steps, 162 lights;
size x size texels, store chunks of --block x --block = one task each, default 64, fit
tiles 32 x 32), fits it once
in this process (numba's kernels loaded before timing) and once on a LocalCluster of each
worker count, and prints one JSON line per run. --numba-threads (default 1) is set as
NUMBA_NUM_THREADS before numba is imported, for this process and the workers it starts:
with 1, a worker is one core and "one process" is one core, so local:N against local:1 is
the scaling in cores (without it, local:1 would give its one worker every core).

- one process: wall and CPU seconds (this process: its numba threads included);
- local:N: wall seconds with the cluster's start and close, and from connected to the last
  result; per task, the wall and the CPU seconds on the workers (mean), the part of the task
  in reading the block and in fit_tile; the scheduling overhead per task (workers x wall
  after connect - the tasks' summed wall, over the tasks: the time a worker is not inside a
  task, idle at the end included); the workers' peak resident set (largest); the speed-up
  of N workers over local:1 by wall clock after connect, and the tasks' summed CPU seconds
  against local:1's (1.0: running side by side costs nothing extra); and whether every map
  equals the one-process fit.

On a shared machine the CPU columns hold, the wall clock depends on what else runs: the
printout records the load average before and after each run. A quiet 2-core machine runs
the default in under 4 minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

MAPS = ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual", "flags")


def _cpu_self() -> float:
    a = resource.getrusage(resource.RUSAGE_SELF)
    return a.ru_utime + a.ru_stime


def _load() -> float:
    return round(os.getloadavg()[0], 1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--lobes", type=int, default=2)
    ap.add_argument("--theta-step", type=float, default=10.0)
    ap.add_argument("--phi-step", type=float, default=20.0)
    ap.add_argument("--numba-threads", type=int, default=1)
    ap.add_argument("--block", type=int, default=64,
                    help="the store's spatial chunk, i.e. one task's block (a multiple of the fit tile, 32)")
    a = ap.parse_args()
    if a.block <= 0 or a.block % 32:
        ap.error("--block must be a positive multiple of the fit tile, 32")
    os.environ["NUMBA_NUM_THREADS"] = str(a.numba_threads)    # before numba's import, inherited by the workers
    from takigi.capture.store import StoreWriter, open_store
    from takigi.fit import fit
    from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render

    ld = ogm_light_dirs(theta_step=a.theta_step, phi_step=a.phi_step)
    rng = np.random.default_rng(1)
    cap = render(random_parameters((a.size, a.size), rng), ld, rng=rng)
    L, H, W, _ = cap.shape
    with tempfile.TemporaryDirectory() as d:
        w = StoreWriter(Path(d) / "s.zarr", cap.light_dirs, cap.view_dirs, H, W, dtype="float32", tile=a.block,
                        light_chunk=L, batch_keys=lambda lc: ["bench"])
        w.write_batch(0, cap.observations, cap.variance)
        del cap
        store = open_store(w.commit())
        # numba's cached kernels loaded before timing: one 32 x 32 tile
        from takigi.fit import core
        from takigi.fit.fitlights import FitLights
        from takigi.models import get_model
        obs, var = store.read_tile(0, 32, 0, 32)
        core.fit_tile(obs, var, FitLights.build(store.light_dirs, store.view_dirs, np.ones(L, bool), "beckmann"),
                      get_model("beckmann"), 1.0, 0.0, 100, a.lobes, core.ERROR_FLOOR, "estimate")
        load0, c0, t0 = _load(), _cpu_self(), time.perf_counter()
        ref = fit(store, out=Path(d) / "ref", tile=32, quiet=True, lobes=a.lobes)
        print(json.dumps({"run": "one process", "texels": H * W, "lights": L, "lobes": a.lobes,
                          "block": a.block, "tasks": -(-H // a.block) * -(-W // a.block),
                          "wall_s": round(time.perf_counter() - t0, 2), "cpu_s": round(_cpu_self() - c0, 2),
                          "cores": os.cpu_count(), "numba_threads": a.numba_threads, "load_before": load0, "load_after": _load()}), flush=True)
        base = None
        for n in a.workers:
            load0, t0 = _load(), time.perf_counter()
            mat = fit(store, out=Path(d) / f"m{n}", tile=32, quiet=True, lobes=a.lobes, cluster=f"local:{n}")
            wall = time.perf_counter() - t0
            c = mat.metadata["summary"]["cluster"]
            same = all(np.array_equal(getattr(mat, k), getattr(ref, k), equal_nan=True) for k in MAPS)
            k = c["tasks"]
            row = {"run": f"local:{n}", "wall_s_incl_start_close": round(wall, 2),
                   "wall_s_after_connect": round(c["wall_s"], 2), "tasks": k,
                   "task_wall_s_mean": round(c["task_s_total"] / k, 3),
                   "task_cpu_s_mean": round(c["task_cpu_s_total"] / k, 3),
                   "task_read_s_mean": round(c["task_read_s_total"] / k, 3),
                   "task_fit_s_mean": round(c["task_fit_s_total"] / k, 3),
                   "sched_overhead_s_per_task": round((n * c["wall_s"] - c["task_s_total"]) / k, 3),
                   "worker_peak_rss_mb": round(c["worker_peak_rss_max"] / 2 ** 20, 1),
                   "maps_equal": same, "load_before": load0, "load_after": _load()}
            if base is None:
                base = c
            else:
                row["speedup_wall"] = round(base["wall_s"] / c["wall_s"], 2)
                # the same tasks' CPU seconds against local:1's: 1 = no cost of running side by side
                row["task_cpu_ratio_vs_1"] = round(c["task_cpu_s_total"] / base["task_cpu_s_total"], 3)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
