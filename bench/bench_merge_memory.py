"""Streaming HDR merge: peak memory and throughput of merging a 2,160-light capture.

    python bench/bench_merge_memory.py                  # 512 x 512 texels, 2,160 lights x 6 exposures
    python bench/bench_merge_memory.py --size 128 --theta-step-deg 9 --phi-step-deg 15   # quick

Simulates a shusu capture (8-bit, one sub-facet per texel and uncompressed PNGs to keep the
simulation short; ~12 GB on disk at the full size),
then runs `takigi capture merge` in a fresh subprocess and reads its peak resident set
size (getrusage RUSAGE_CHILDREN). Baselines measured in the same run:
- memory: what a non-streaming merge would hold, the whole merged capture in float32
  (obs + variance: L x H x W x 3 x 8 bytes);
- throughput: decoding every image of the capture and nothing else (read_image on each
  file), the floor any merge that reads the images pays.
Target: peak RSS < 1.5 GiB.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--theta-step-deg", type=float, default=3.0)
    ap.add_argument("--phi-step-deg", type=float, default=5.0)
    ap.add_argument("--work", default=None, help="working folder (default: a temporary one, removed)")
    args = ap.parse_args(argv)

    from takigi.capture.images import read_image
    from takigi.capture.manifest import load_manifest
    from takigi.capture.protocol import ogm_protocol
    from takigi.sim import simulate_swatch
    from takigi.sim.capture import simulate_capture

    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="takigi-bench-mem-"))
    cap, store = work / "shusu", work / "shusu.zarr"
    try:
        pr = ogm_protocol(args.theta_step_deg, args.phi_step_deg)
        t0 = time.perf_counter()
        if not (cap / "manifest.json").exists():
            sw = simulate_swatch("shusu", args.size, seed=0, subsamples=1)
            simulate_capture(cap, swatch=sw, protocol=pr, response="srgb", quiet=True, png_level=0)
        t_sim = time.perf_counter() - t0
        m = load_manifest(cap)
        files = [f.file for s in m.stacks for f in s.frames] + [s.white.file for s in m.stacks]
        t0 = time.perf_counter()
        for f in files:
            read_image(f)
        t_decode = time.perf_counter() - t0
        shutil.rmtree(store, ignore_errors=True)
        shutil.rmtree(str(store) + ".partial", ignore_errors=True)
        code = ("import sys; from takigi.capture.merge import merge_capture; "
                "merge_capture(sys.argv[1], sys.argv[2], quiet=True)")
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code, str(cap), str(store)], check=True)
        t_merge = time.perf_counter() - t0
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024   # Linux: KiB
        n_l = len(m.stacks)
        h = w = args.size
        texel_lights = n_l * h * w
        whole = texel_lights * 3 * 8
        gib = 2 ** 30
        store_bytes = sum(p.stat().st_size for p in store.rglob("*") if p.is_file())
        print(f"shusu {h}x{w} texels, {n_l} lights x {len(pr.exposures_s)} exposures "
              f"({len(files)} images incl. white references); simulate {t_sim:.0f} s; store {store_bytes / gib:.2f} GiB")
        print(f"{'':<44}{'value':>14}{'baseline':>14}{'ratio':>9}")
        print(f"{'peak RSS of the merge (GiB)':<44}{peak / gib:>14.3f}{whole / gib:>14.2f}{peak / whole:>9.3f}"
              "   baseline: whole capture in float32 obs+var")
        print(f"{'wall time (s)':<44}{t_merge:>14.1f}{t_decode:>14.1f}{t_merge / t_decode:>9.2f}"
              "   baseline: decoding every image only")
        print(f"{'throughput (texel-lights / s)':<44}{texel_lights / t_merge:>14.3e}"
              f"{texel_lights / t_decode:>14.3e}{t_decode / t_merge:>9.2f}")
        print(f"target peak RSS < 1.5 GiB: {'met' if peak < 1.5 * gib else 'NOT met'}")
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
