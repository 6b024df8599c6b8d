"""The fit on a Dask LocalCluster against one process (docs/cluster.md, "Measured").

    .venv/bin/python bench/bench_cluster.py [--size 128] [--workers 1 2] [--lobes 1]

Renders a synthetic store (OGM-like grid of 15 x 30 degree steps: 72 lights; size x size
texels, store chunks 64 x 64, fit tiles 32 x 32), fits it once in this process and once on
a LocalCluster of each worker count, and prints per run: wall seconds (cluster start
included and excluded), the tasks' seconds on the workers (sum, median, max), the CPU
seconds of this process and its children, and whether every map equals the one-process
fit. On a shared machine read the CPU seconds and the task seconds; the wall clock
depends on what else runs.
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


def _cpu() -> float:
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def main() -> None:
    from takigi.capture.store import StoreWriter, open_store
    from takigi.fit import fit
    from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render

    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--lobes", type=int, default=1)
    a = ap.parse_args()
    ld = ogm_light_dirs(theta_step=15.0, phi_step=30.0)
    rng = np.random.default_rng(1)
    cap = render(random_parameters((a.size, a.size), rng), ld, rng=rng)
    L, H, W, _ = cap.shape
    with tempfile.TemporaryDirectory() as d:
        w = StoreWriter(Path(d) / "s.zarr", cap.light_dirs, cap.view_dirs, H, W, dtype="float32", tile=64,
                        light_chunk=L, batch_keys=lambda lc: ["bench"])
        w.write_batch(0, cap.observations, cap.variance)
        store = open_store(w.commit())
        fit(store, tile=32, quiet=True, lobes=a.lobes)        # numba's cache loaded before timing
        c0, t0 = _cpu(), time.perf_counter()
        ref = fit(store, out=Path(d) / "ref", tile=32, quiet=True, lobes=a.lobes)
        print(json.dumps({"run": "one process", "texels": H * W, "lights": L, "wall_s": round(time.perf_counter() - t0, 2),
                          "cpu_s": round(_cpu() - c0, 2), "cores": os.cpu_count()}), flush=True)
        for n in a.workers:
            c0, t0 = _cpu(), time.perf_counter()
            mat = fit(store, out=Path(d) / f"m{n}", tile=32, quiet=True, lobes=a.lobes, cluster=f"local:{n}")
            c = mat.metadata["summary"]["cluster"]
            same = all(np.array_equal(getattr(mat, k), getattr(ref, k), equal_nan=True)
                       for k in ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual", "flags"))
            print(json.dumps({"run": f"local:{n}", "wall_s": round(time.perf_counter() - t0, 2),
                              "wall_s_after_connect": round(c["wall_s"], 2), "tasks": c["tasks"],
                              "task_s_total": round(c["task_s_total"], 2), "task_s_median": round(c["task_s_median"], 2),
                              "task_s_max": round(c["task_s_max"], 2), "cpu_s_incl_workers": round(_cpu() - c0, 2),
                              "maps_equal": same}), flush=True)


if __name__ == "__main__":
    main()
