"""HDR merge accuracy: takigi (Debevec-Malik response + noise-aware merge) against OpenCV's
CalibrateDebevec + MergeDebevec on the same 8-bit stacks of a simulated kinran capture.

    python bench/bench_merge.py                 # 128 x 128 texels, full OGM protocol (12,960 images)
    python bench/bench_merge.py --quick         # 64 x 64, theta step 9, phi step 15

Both merges get the same images, the same white references and the same normalisation
(R = rho_w cos(theta_i) E / E_white, white smoothed by the same Gaussian); they differ in
response recovery and exposure weighting. Error: median |R / R_true - 1| over texel-lights
unsaturated in at least one exposure (the shortest exposure's code < 250), R_true the
simulator's noise-free reflectance factors. Prints a table and the ratio OpenCV / takigi.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def opencv_merge(m, shape, smoothing_px):
    import cv2
    from scipy.ndimage import gaussian_filter

    from takigi.capture.images import read_image
    pick = np.unique(np.linspace(0, len(m.stacks) - 1, min(48, len(m.stacks))).astype(int))
    times = np.array([f.exposure_s for f in m.stacks[0].frames], np.float32)
    mosaic = [np.concatenate([read_image(m.stacks[i].frames[j].file) for i in pick], axis=1)
              for j in range(len(times))]
    response = cv2.createCalibrateDebevec().process(mosaic, times)       # (256, 1, 3)
    merger = cv2.createMergeDebevec()
    lut = response[:, 0, :].astype(np.float64)
    out = np.empty((len(m.stacks),) + shape, np.float32)
    for i, st in enumerate(m.stacks):
        imgs = [read_image(f.file) for f in st.frames]
        e = merger.process(imgs, times, response)
        zw = read_image(st.white.file)
        ew = np.stack([lut[zw[..., c], c] for c in range(3)], -1) / st.white.exposure_s
        ew = np.stack([gaussian_filter(ew[..., c], smoothing_px, mode="nearest") for c in range(3)], -1)
        out[i] = m.white_reference["reflectance"] * st.light_dir[2] * e / ew
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="64 x 64 texels, reduced protocol")
    ap.add_argument("--keep", default=None, help="keep the capture and store in this folder")
    args = ap.parse_args(argv)

    from takigi.capture.images import read_image
    from takigi.capture.manifest import load_manifest
    from takigi.capture.merge import merge_capture
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.store import open_store
    from takigi.sim import noise_free, simulate_swatch
    from takigi.sim.capture import simulate_capture

    size = 64 if args.quick else 128
    pr = ogm_protocol(9, 15) if args.quick else ogm_protocol()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="takigi-bench-merge-"))
    cap, store = work / "kinran", work / "kinran.zarr"
    shutil.rmtree(cap, ignore_errors=True)
    shutil.rmtree(store, ignore_errors=True)
    try:
        sw = simulate_swatch("kinran", size, seed=0)
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_capture(cap, swatch=sw, protocol=pr, response="recover", quiet=True)
        t_sim, c_sim = time.perf_counter() - t0, time.process_time() - c0
        t0, c0 = time.perf_counter(), time.process_time()
        merge_capture(cap, store, dtype="float32", quiet=True)
        t_ours, c_ours = time.perf_counter() - t0, time.process_time() - c0
        obs, var = open_store(store).read_tile(0, size, 0, size)
        m = load_manifest(cap)
        t0, c0 = time.perf_counter(), time.process_time()
        cv = opencv_merge(m, obs.shape[1:], float(m.white_reference["smoothing_px"]))
        t_cv, c_cv = time.perf_counter() - t0, time.process_time() - c0
        truth = noise_free(sw, m.light_dirs, m.view_dirs)
        unsat = np.stack([read_image(st.frames[0].file) < 250 for st in m.stacks])
        ok = unsat & (truth > 0)
        e_ours = np.abs(obs[ok] / truth[ok] - 1)
        e_cv = np.abs(cv[ok] / truth[ok] - 1)
        e_cv = e_cv[np.isfinite(e_cv)]
        n_img = sum(len(s.frames) for s in m.stacks)
        print(f"kinran {size}x{size} texels, {len(m.stacks)} lights x {len(pr.exposures_s)} exposures = "
              f"{n_img} 8-bit images; {ok.mean():.1%} of texel-lights unsaturated in >= 1 exposure")
        print(f"simulate: {t_sim:.1f} s wall, {c_sim:.1f} s CPU (all threads)")
        print(f"{'method':<42}{'median rel err':>15}{'p90 rel err':>13}{'wall s':>9}{'CPU s':>9}")
        print(f"{'takigi (Debevec-Malik + noise-aware)':<42}{np.median(e_ours):>15.4%}"
              f"{np.percentile(e_ours, 90):>13.4%}{t_ours:>9.1f}{c_ours:>9.1f}")
        print(f"{'OpenCV CalibrateDebevec + MergeDebevec':<42}{np.median(e_cv):>15.4%}"
              f"{np.percentile(e_cv, 90):>13.4%}{t_cv:>9.1f}{c_cv:>9.1f}")
        print(f"ratio OpenCV / takigi median error: {np.median(e_cv) / np.median(e_ours):.2f}x; "
              f"target takigi <= 1%: {'met' if np.median(e_ours) <= 0.01 else 'NOT met'}")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
