"""How far a recovered camera response is from the true one, against what the merge can see
of it (issue 23, item 4: why |R - T| / sd has median 0.818 with a recovered response).

A simulated 8-bit capture (takigi.sim camera: an sRGB-like curve, 8-bit rounding; kinran
32 x 32, OGM protocol at 15 x 30 degrees, 72 lights x 6 exposures) has its response
recovered by Debevec-Malik alone (the merge's `recover_response` with ml_pixels=0, its
step before the maximum-likelihood refinement; that one: bench/bench_response_ml.py) from
seven different pixel samplings (seeds 0-6). Printed per code value z (green channel):

- x_rec(z) / x_true(z) of seed 0, and the median over seeds of |x_rec / x_true - 1|:
  the recovered curve's error, common to every pixel that has code z in some exposure;
- the spread of x_rec(z) over the seeds (relative sd): what resampling the pixels sees;
- the recovered curve's code step against the true one (the quantisation variance the
  merge's noise model derives from the curve's gradient);
- the exposures' mutual consistency that `calibrate_rel_var` tests (the relative
  variance it finds).

    python bench/bench_response_error.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

CODES = (10, 20, 40, 80, 120, 160, 200, 240)


def main():
    from takigi.capture import merge as mg
    from takigi.capture.manifest import load_manifest
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.response import srgb_table
    from takigi.sim import simulate_swatch
    from takigi.sim.camera import Camera
    from takigi.sim.capture import simulate_capture

    d = Path(tempfile.mkdtemp())
    sw = simulate_swatch("kinran", 32, seed=3)
    cap = simulate_capture(d / "c", swatch=sw, protocol=ogm_protocol(15, 30), camera=Camera(), response="recover",
                           quiet=True)
    m = load_manifest(cap)
    true = srgb_table()[:, 1]
    reps = np.stack([mg.recover_response(m, seed=s, ml_pixels=0)[:, 1] for s in range(7)])
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio0 = reps[0] / true
        err = np.median(np.abs(reps / true - 1.0), axis=0)
        spread = reps.std(axis=0) / reps.mean(axis=0)
    step = np.maximum(np.gradient(reps[0]), 1e-6) / np.maximum(np.gradient(true), 1e-6)
    print("| code z | x_rec / x_true (seed 0) | median abs. error over seeds | spread over seeds (rel. sd) "
          "| code step rec / true |")
    print("|---|---|---|---|---|")
    for z in CODES:
        print(f"| {z} | {ratio0[z]:.4f} | {err[z]:.4f} | {spread[z]:.4f} | {step[z]:.3f} |")
    lo, hi = 10, 246
    print(f"\ncodes {lo}-{hi - 1}: median abs. error {np.median(err[lo:hi]):.4f}, median spread "
          f"{np.median(spread[lo:hi]):.4f}, code step ratio 5-95 % {np.percentile(step[lo:hi], 5):.3f}-"
          f"{np.percentile(step[lo:hi], 95):.3f}")
    sensor = mg._sensor(m, reps[0][:, None].repeat(3, axis=1))
    print(f"exposures' consistency (calibrate_rel_var): relative sd found {np.sqrt(mg.calibrate_rel_var(m, sensor)):.4f}")


if __name__ == "__main__":
    t = time.perf_counter()
    main()
    print(f"\n{time.perf_counter() - t:.0f} s")
