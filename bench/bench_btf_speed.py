"""Speed of the pyramid build (issue 4, "must show"): all levels from a 1024 x 1024 level 0
with K = 2, against the baseline of reading the level-0 maps from disk (material.exr).

Level 0 is a material whose every texel has a different lobe (random normals within ~30
degrees, random psi, sigma, rho), the worst case for the EM: no 2 x 2 group collapses to
fewer inputs. It is written once with takigi.material_io, then each repeat times
read_material (baseline) and build_pyramid (K = 1, 2, 3). Best of --repeat runs.

    python bench/bench_btf_speed.py [--size 1024] [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def random_material(size: int, seed: int = 0):
    from takigi.material import Material
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(size, size, 3)) * [0.3, 0.3, 1.0]
    n[..., 2] = np.abs(n[..., 2]) + 0.5
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    f = np.float32
    return Material(rho_d=rng.uniform(0, 0.5, (size, size, 3)).astype(f), rho_s=rng.uniform(0, 1, (size, size, 3)).astype(f),
                    normal=n.astype(f), psi=rng.uniform(0, np.pi, (size, size)).astype(f),
                    sigma_x=rng.uniform(0.03, 0.4, (size, size)).astype(f),
                    sigma_y=rng.uniform(0.03, 0.4, (size, size)).astype(f), model="beckmann")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    import numba

    from takigi.btf import build_pyramid
    from takigi.material_io import read_material, write_material_files
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "mat"
        write_material_files(d, random_material(args.size))
        small = random_material(8)
        for K in (1, 2, 3):
            build_pyramid(small, lobes=K)          # compile (cached) before timing
        t_read = []
        t_build = {1: [], 2: [], 3: []}
        stages = {}
        for _ in range(args.repeat):
            t = time.perf_counter()
            mat = read_material(d)
            t_read.append(time.perf_counter() - t)
            for K in (1, 2, 3):
                tim = {}
                t = time.perf_counter()
                btf = build_pyramid(mat, lobes=K, timings=tim)
                t_build[K].append(time.perf_counter() - t)
                if K == 2:
                    stages = tim if not stages or tim["total"] < stages["total"] else stages
    base = min(t_read)
    print(f"level 0: {args.size} x {args.size}, {len(btf.levels)} levels, numba threads {numba.get_num_threads()}, "
          f"best of {args.repeat}")
    print()
    print("| step | seconds | ratio to reading level 0 |")
    print("|---|---|---|")
    print(f"| read level-0 maps (material.exr, baseline) | {base:.3f} | 1.00 |")
    for K in (1, 2, 3):
        s = min(t_build[K])
        print(f"| build all levels, K = {K} | {s:.3f} | {s / base:.2f} |")
    print()
    print(f"K = 2 stages: level-0 slope conversion {stages['level0']:.3f} s, EM reduction {stages['reduce']:.3f} s, "
          f"slope -> model parameters {stages['convert']:.3f} s")
    ok = min(t_build[2]) < 10.0
    print(f"K = 2 build under 10 s: {'yes' if ok else 'NO'} ({min(t_build[2]):.2f} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
