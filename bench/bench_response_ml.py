"""A recovered response refined by maximum likelihood: its error, its cost, and the merge's
variances with it (issue 23, item 4; docs/capture.md "Noise calibration").

Two 8-bit cameras, both unknown to the merge (`camera.response: "recover"`): the
simulator's own (an sRGB curve, 20,000 e- well, 5 e- read noise) and a log-like curve
z = 255 ln(1 + 30 x) / ln(1 + 30) with a 12,000 e- well and 8 e- read noise (the camera of
tests/capture/test_response_ml.py). Each takes kinran 32 x 32 under the OGM protocol at
15 x 30 degrees (72 lights x 6 exposures). Printed per camera:

- the recovered curve's error against the true curve (|x / x_true - 1| at codes 10..245
  after one scale per channel, which cancels in R = rho_w cos E / E_white), for
  Debevec-Malik alone (baseline) and refined on 5,000 to 40,000 pixels, with the wall time
  of each recovery (`takigi.capture.merge.recover_response`; the two interleaved, best of 2);
- the merge's median |R - T| / sd (0.674 for a unit Gaussian) with the true curve given as
  a response file, with Debevec-Malik alone and with the default recovery, and the wall
  time of each whole merge.

    python bench/bench_response_ml.py
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np



def main():
    from takigi.capture import merge as mg
    from takigi.capture.manifest import load_manifest
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.response import ML_PIXELS, srgb_table
    from takigi.capture.store import open_store
    from takigi.sim import noise_free, simulate_swatch
    from takigi.sim.camera import Camera, LogCurveCamera
    from takigi.sim.capture import simulate_capture

    log_true = LogCurveCamera().inverse_response(np.arange(256))
    cams = [("8-bit sRGB curve, 20k e- well, 5 e- read", Camera(), srgb_table()[:, 0]),
            ("8-bit log curve, 12k e- well, 8 e- read", LogCurveCamera(), log_true)]
    d = Path(tempfile.mkdtemp())
    sw = simulate_swatch("kinran", 32, seed=3)
    real = mg.recover_response
    print(f"load average at start: {os.getloadavg()[0]:.1f}")
    for i, (name, cam, true) in enumerate(cams):
        cap = simulate_capture(d / f"c{i}", swatch=sw, protocol=ogm_protocol(15, 30), camera=cam,
                               response="recover", quiet=True)
        m = load_manifest(cap)
        print(f"\n## {name}\n")
        print("| recovery | curve error median | p90 | max | recovery wall s |")
        print("|---|---|---|---|---|")
        z = np.arange(10, 246)
        for ml in (0, 5000, 10000, 20000, ML_PIXELS):
            best, table = np.inf, None
            for _ in range(2):
                t0 = time.perf_counter()
                table = real(m, ml_pixels=ml)
                best = min(best, time.perf_counter() - t0)
            ratio = table[z] / true[z, None]
            err = np.abs(ratio / np.median(ratio, axis=0) - 1.0)
            label = "Debevec-Malik (baseline)" if ml == 0 else f"refined, {ml} pixels"
            print(f"| {label} | {np.median(err):.4%} | {np.percentile(err, 90):.4%} | {err.max():.4%} | {best:.1f} |",
                  flush=True)
        T = noise_free(sw, m.light_dirs, m.view_dirs)
        tab = d / f"true{i}.json"
        tab.write_text(json.dumps({"table": np.repeat(true[:, None], 3, axis=1).tolist()}))
        print("\n| merge response | median abs(R - T) / sd | k found | merge wall s |")
        print("|---|---|---|---|")
        for label, ml in (("true curve (response file)", None), ("Debevec-Malik alone", 0),
                          (f"recovered and refined (default, {ML_PIXELS} pixels)", ML_PIXELS)):
            mm = load_manifest(cap)
            if ml is None:
                mm.camera["response"] = {"file": str(tab)}
            else:
                mg.recover_response = lambda m, ml=ml, **kw: real(m, ml_pixels=ml, **kw)
            t0 = time.perf_counter()
            st = mg.merge_capture(mm, d / f"c{i}_{label[:4]}.zarr", dtype="float32", quiet=True)
            dt = time.perf_counter() - t0
            mg.recover_response = real
            o = open_store(st)
            obs, var = o.read_tile(0, o.shape[1], 0, o.shape[2])
            ok = np.isfinite(var) & (T > 1e-3)
            zz = np.abs(obs[ok] - T[ok]) / np.sqrt(var[ok])
            print(f"| {label} | {np.median(zz):.3f} | {o.metadata['noise_calibration']['response_relative_sd']:.4f} "
                  f"| {dt:.1f} |", flush=True)
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    t = time.perf_counter()
    main()
    print(f"\n{time.perf_counter() - t:.0f} s")
