"""Does a fit depend on whether its process compiled the kernels or loaded them from numba's
cache? (docs/cluster.md, "Same code in every process"; issue 26 item 2.)

    .venv/bin/python bench/bench_compile_origin.py                   # 1 run, cold cache
    .venv/bin/python bench/bench_compile_origin.py --runs 3 --jobs 2 # 3 cold runs, 2 at a time
    .venv/bin/python bench/bench_compile_origin.py --unhooked        # numba's own linking (the fault)

Each run makes an empty NUMBA_CACHE_DIR and fits the same 16 tiles (the worker-kill test's
store: 32 x 32 texels, 72 lights, tile 8, 2 lobes, the noise estimated; the tiles and fit of
bench_cluster_determinism.py) in three fresh processes, one after the other:

- compile: finds the cache empty, compiles every kernel (callees before their callers) and
  writes them to the cache;
- load: loads every kernel from the cache (the callers' objects only, in the order the fit
  first calls them);
- load-callees-first: loads every cache entry in the order `compile` wrote them (each
  callee's own object before its callers'), then fits, compiling nothing.

and prints, per pair, how many of the 16 tiles differ (any array of `fit_tile`'s output not
bit-identical), and how many compiled objects (.nbc files) each process added to the cache:
the two loading processes must add none, or they compiled too. With `--unhooked` the
processes skip takigi.fit.linkage (numba links as it does by itself). Each run's three
processes share one cache dir; runs never share one.
"""

from __future__ import annotations

import argparse
import glob
import importlib
import os
import pickle
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
KINDS = ("compile", "load", "load-callees-first")


def _preload_in_written_order(cache_dir: str) -> int:
    """Load every entry of the numba cache in `cache_dir` in the order its data files were
    written (their mtimes); returns how many."""
    entries = []
    for nbc in glob.glob(os.path.join(cache_dir, "*", "*.nbc")):
        sub = os.path.basename(os.path.dirname(nbc)).split("_")[0]       # "fit", "models"
        mod, rest = os.path.basename(nbc).split(".", 1)                  # "kernel", "lm_tile-1298.py311.1.nbc"
        entries.append((os.path.getmtime(nbc), f"takigi.{sub}.{mod}", rest.split("-")[0], nbc))
    n = 0
    for _, modname, qualname, nbc in sorted(entries):
        disp = getattr(importlib.import_module(modname), qualname)
        index = nbc[:nbc.rindex(".", 0, nbc.rindex(".nbc"))] + ".nbi"       # lm_tile-1298.py311.1.nbc -> .py311.nbi
        with open(index, "rb") as fh:
            pickle.load(fh)                                              # numba's version
            _, overloads = pickle.loads(fh.read())
        for key, name in overloads.items():
            if name == os.path.basename(nbc):
                disp.compile(key[0])                                     # a cache hit: loads, compiles nothing
                n += 1
    return n


def child(out: str, kind: str, unhooked: bool) -> None:
    sys.path.insert(0, HERE)
    if unhooked:
        from unhooked import skip_linkage_hook
        skip_linkage_hook()
    import numba
    from bench_cluster_determinism import _fit_all, _store
    st = _store()
    if kind == "load-callees-first":
        _preload_in_written_order(os.environ["NUMBA_CACHE_DIR"])
    with open(out, "wb") as fh:
        pickle.dump(_fit_all(st, range(16), min(2, numba.config.NUMBA_NUM_THREADS)), fh)


def _differing(a: dict, b: dict) -> int:
    return sum(any(not np.array_equal(np.asarray(a[i][k]), np.asarray(b[i][k]), equal_nan=True) for k in a[i])
               for i in a)


def one_run(r: int, unhooked: bool) -> str:
    with tempfile.TemporaryDirectory(prefix="takigi-numba-cache-") as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(d, "cache"))
        res, secs, added = {}, {}, {}
        for kind in KINDS:
            before = len(glob.glob(os.path.join(env["NUMBA_CACHE_DIR"], "*", "*.nbc")))
            out = os.path.join(d, kind + ".pkl")
            t = time.perf_counter()
            cmd = [sys.executable, os.path.abspath(__file__), "--child", out, kind] + (["--unhooked"] if unhooked else [])
            subprocess.run(cmd, env=env, check=True)
            secs[kind] = time.perf_counter() - t
            added[kind] = len(glob.glob(os.path.join(env["NUMBA_CACHE_DIR"], "*", "*.nbc"))) - before
            with open(out, "rb") as fh:
                res[kind] = pickle.load(fh)
        pairs = [("compile", "load"), ("compile", "load-callees-first"), ("load", "load-callees-first")]
        return (f"run {r}: " + ", ".join(f"{a} vs {b}: {_differing(res[a], res[b])} of 16 tiles differ"
                                         for a, b in pairs)
                + " (" + ", ".join(f"{k} {secs[k]:.0f} s, {added[k]} objects compiled" for k in KINDS) + ")")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (each with its own cache dir)")
    ap.add_argument("--unhooked", action="store_true", help="without takigi.fit.linkage")
    ap.add_argument("--child", nargs=2, metavar=("OUT", "KIND"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return child(a.child[0], a.child[1], a.unhooked)
    print(f"load: {os.getloadavg()[0]:.1f}; {'unhooked' if a.unhooked else 'takigi.fit.linkage installed'}",
          flush=True)
    with ThreadPoolExecutor(a.jobs) as ex:
        for line in ex.map(lambda r: one_run(r, a.unhooked), range(1, a.runs + 1)):
            print(line, flush=True)
    print(f"load: {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
