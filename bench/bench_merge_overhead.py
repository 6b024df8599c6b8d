"""CPU seconds of a simulated capture and of its HDR merge on many small images: this tree
against a baseline tree, same machine, runs interleaved.

    python bench/bench_merge_overhead.py --baseline-src /path/to/main/src
    python bench/bench_merge_overhead.py --baseline-src ... --size 30 --runs 3    # the defaults

The capture is the test suite's kind: a kikko swatch of size x size texels under the full
OGM protocol (theta step 3, phi step 5, theta <= 87: 2,160 light directions, 6 exposures
and a white reference each, 15,120 PNGs), the merge its observation store. Each run is a
fresh process per tree (its own numba cache folder, warmed by one untimed run first) that
times `simulate_capture` and `merge_capture` in CPU seconds (time.process_time: every
thread of the process), so the other users of a shared machine change the numbers less
than a wall clock. One thread for BLAS; the merge's own two workers as by default.
Prints a table (median of the runs and each run) and the ratio baseline / this tree.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE_SRC = Path(__file__).resolve().parents[1] / "src"

ONE_RUN = """
import json, sys, time
from pathlib import Path
from takigi.capture.merge import merge_capture
from takigi.capture.protocol import ogm_protocol
from takigi.sim.capture import simulate_capture
folder, size = Path(sys.argv[1]), int(sys.argv[2])
t = time.process_time()
cap = simulate_capture(folder / "capture", kind="kikko", size=size, seed=0,
                       protocol=ogm_protocol(3.0, 5.0, 87.0), quiet=True)
sim = time.process_time() - t
t = time.process_time()
merge_capture(cap, folder / "obs.zarr", quiet=True)
print(json.dumps({"simulate": sim, "merge": time.process_time() - t}))
"""


def run_once(src: Path, work: Path, cache: Path, size: int) -> dict:
    """One process with `src` on the path: simulate into `work`, merge; its CPU seconds."""
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache), "OPENBLAS_NUM_THREADS": "1"}
    work.mkdir(parents=True, exist_ok=True)
    out = subprocess.run([sys.executable, "-c", ONE_RUN, str(work), str(size)], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-src", required=True, help="the baseline tree's src/ folder")
    ap.add_argument("--size", type=int, default=30, help="swatch texels per side (default 30)")
    ap.add_argument("--runs", type=int, default=3, help="timed runs per tree (default 3)")
    args = ap.parse_args(argv)
    trees = {"baseline": Path(args.baseline_src).resolve(), "this tree": HERE_SRC}
    times: dict[str, list[dict]] = {name: [] for name in trees}
    with tempfile.TemporaryDirectory(prefix="takigi-merge-overhead-") as tmp:
        tmp = Path(tmp)
        for k in range(-1, args.runs):           # run -1: warms each tree's numba cache, untimed
            for i, (name, src) in enumerate(trees.items()):
                t = run_once(src, tmp / f"run{k + 1}-{i}", tmp / f"numba-{i}", args.size)
                if k >= 0:
                    times[name].append(t)
                    print(f"run {k + 1} {name:9s}  simulate {t['simulate']:6.2f} s  merge {t['merge']:6.2f} s",
                          flush=True)
    print(f"\nCPU seconds, kikko {args.size} x {args.size}, full OGM protocol; median of {args.runs} "
          "interleaved runs (each run)")
    print("| stage | baseline | this tree | baseline / this tree |")
    print("|---|---|---|---|")
    for stage in ("simulate", "merge"):
        b = [t[stage] for t in times["baseline"]]
        n = [t[stage] for t in times["this tree"]]
        each = lambda xs: ", ".join(f"{x:.2f}" for x in xs)  # noqa: E731
        print(f"| {stage} | {statistics.median(b):.2f} ({each(b)}) | {statistics.median(n):.2f} ({each(n)}) | "
              f"{statistics.median(b) / statistics.median(n):.2f} |")


if __name__ == "__main__":
    main()
