"""White-reference defaults (smoothing and board reflectance) measured on a simulated capture
by a camera the defaults were not tuned on (docs/capture.md, "White-reference defaults").

    python bench/bench_white_defaults.py            # 64 x 64 kinran, 72 lights x 6 exposures
    python bench/bench_white_defaults.py --quick    # 32 x 32, 24 lights

The "unseen" camera differs from the simulator's default in every parameter the white
reference's noise and fall-off depend on: full well 12,000 e- (default 20,000), read noise
8 e- (5), white rate 0.9e6 e-/s (1.5e6), lamp at 0.2 m (0.25), vignetting 0.15 (0.08). The
board is a 99 % diffuser (Spectralon-like). One capture is merged once per setting (the
response recovered as in a default merge), and each store is compared with the
simulator's noise-free reflectance factors: median and p90 of |R / R_true - 1| over
texel-lights measured (finite variance) with R_true > 1e-3. Baseline: the row at the
manifest's former defaults (0 px, reflectance 1.0).
"""

from __future__ import annotations

import argparse
import copy
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="32 x 32 texels, 24 lights")
    ap.add_argument("--keep", default=None, help="keep the capture and stores in this folder")
    args = ap.parse_args(argv)

    from takigi.capture.manifest import load_manifest
    from takigi.capture.merge import merge_capture
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.store import open_store
    from takigi.sim import noise_free, simulate_swatch
    from takigi.sim.camera import Camera
    from takigi.sim.capture import simulate_capture

    size, proto = (32, ogm_protocol(20, 45)) if args.quick else (64, ogm_protocol(15, 30))
    cam = Camera(full_well_e=12000.0, read_noise_e=8.0, white_rate_e_per_s=0.9e6, lamp_distance_m=0.2,
                 vignetting=0.15)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="white-defaults-"))
    work.mkdir(parents=True, exist_ok=True)
    sw = simulate_swatch("kinran", size, seed=11)
    t0 = time.perf_counter()
    cap = simulate_capture(work / "cap", swatch=sw, protocol=proto, camera=cam, white_reflectance=0.99,
                           response="recover", quiet=True, force=True)
    print(f"kinran {size}x{size}, {len(proto)} lights x {len(proto.exposures_s)} exposures, board 0.99, "
          f"unseen camera {cam}; simulate {time.perf_counter() - t0:.1f} s")
    base = load_manifest(cap)
    truth = noise_free(sw, base.light_dirs, base.view_dirs)
    rows = [(s, 0.99) for s in (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 10.0)] + [(3.0, r) for r in (0.95, 0.98, 1.0)]
    rows.insert(0, (0.0, 1.0))
    print(f"{'smoothing_px':>12} {'reflectance':>11} {'median rel err':>15} {'p90 rel err':>12} {'ratio':>7}")
    first = None
    for s, r in rows:
        m = copy.deepcopy(base)
        m.white_reference = {"reflectance": r, "smoothing_px": s}
        out = work / f"s{s:g}_r{r:g}.zarr"
        merge_capture(m, out, dtype="float32", quiet=True, force=True)
        obs, var = open_store(out).read_tile(0, size, 0, size)
        ok = np.isfinite(var) & (truth > 1e-3)
        rel = np.abs(obs[ok] / truth[ok] - 1)
        med = float(np.median(rel))
        first = med if first is None else first
        tag = "  (baseline: former manifest defaults)" if (s, r) == (0.0, 1.0) else ""
        print(f"{s:>12g} {r:>11g} {100 * med:>14.3f}% {100 * np.percentile(rel, 90):>11.3f}% "
              f"{med / first:>7.3f}{tag}")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
