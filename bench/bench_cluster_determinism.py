"""Is a tile's fit the same whatever the numba threads, the tile order and the compiled
code's origin? (docs/cluster.md, "The two failures of the worker-kill test"; issue 26.)

    .venv/bin/python bench/bench_cluster_determinism.py save REF.pkl       # this process's fits
    .venv/bin/python bench/bench_cluster_determinism.py compare REF.pkl    # threads x orders vs REF
    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python bench/bench_cluster_determinism.py compare REF.pkl
                                                      # every kernel compiled afresh (minutes of CPU)

The store is the worker-kill test's (tests/cluster/test_fit_cluster.py): 32 x 32 texels of
72 lights (15 x 30 degree steps), seed 3, fit tiles of 8, 2 lobes, the noise estimated.
`compare` fits all 16 tiles on 1, 2 and NUMBA_NUM_THREADS threads in forward, reverse and
shuffled order and prints, per run, the tiles whose results differ from REF (any array of
fit_tile's output not bit-identical). Measured on 2026-12-22: threads and orders, no tile
differs; an empty NUMBA_CACHE_DIR (a fresh compile of today's source) against the shared
cache in src/takigi/fit/__pycache__: all 16 tiles differ (theta, rho, cost, iterations).
"""

from __future__ import annotations

import pickle
import sys

import numba
import numpy as np


def _store():
    import tempfile
    from pathlib import Path

    from takigi.capture.store import StoreWriter, open_store
    from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
    ld = ogm_light_dirs(theta_step=15.0, phi_step=30.0)
    rng = np.random.default_rng(3)
    cap = render(random_parameters((32, 32), rng), ld, rng=rng)
    L, H, W, _ = cap.shape
    d = tempfile.mkdtemp()
    w = StoreWriter(Path(d) / "s.zarr", cap.light_dirs, cap.view_dirs, H, W, dtype="float32", tile=16,
                    light_chunk=L, batch_keys=lambda lc: ["determinism"])
    w.write_batch(0, cap.observations, cap.variance)
    return open_store(w.commit())


def _fit_all(st, order, threads):
    from takigi.capture.blocks import iter_tiles_by_block
    from takigi.fit import core
    from takigi.fit.fitlights import FitLights
    from takigi.models import get_model
    L = st.shape[0]
    lights = FitLights.build(st.light_dirs, st.view_dirs, np.ones(L, bool), "beckmann")
    tiles = list(iter_tiles_by_block(st.shape[1], st.shape[2], 8, 16))
    numba.set_num_threads(threads)
    out = {}
    for i in order:
        y0, y1, x0, x1 = tiles[i]
        obs, var = st.read_tile(y0, y1, x0, x1)
        out[i] = core.fit_tile(obs, var, lights, get_model("beckmann"), 1.0, 0.0, 100, 2, core.ERROR_FLOOR,
                               "estimate")
    return out


def main() -> None:
    if len(sys.argv) != 3 or sys.argv[1] not in ("save", "compare"):
        raise SystemExit(__doc__)
    st = _store()
    n = 16
    if sys.argv[1] == "save":
        with open(sys.argv[2], "wb") as fh:
            pickle.dump(_fit_all(st, range(n), min(2, numba.config.NUMBA_NUM_THREADS)), fh)
        return
    with open(sys.argv[2], "rb") as fh:
        ref = pickle.load(fh)
    orders = {"forward": list(range(n)), "reverse": list(range(n))[::-1],
              "shuffled": [int(i) for i in np.random.default_rng(5).permutation(n)]}
    for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS), numba.config.NUMBA_NUM_THREADS}):
        for name, order in orders.items():
            got = _fit_all(st, order, threads)
            bad = {i: [k for k in ref[i] if not np.array_equal(ref[i][k], got[i][k], equal_nan=True)]
                   for i in range(n)}
            bad = {i: v for i, v in bad.items() if v}
            print(f"threads {threads}, {name}: {len(bad)} of {n} tiles differ" + (f" {bad}" if bad else ""),
                  flush=True)


if __name__ == "__main__":
    main()
