"""Are the merge's variances right on rigs it was not written for? (issue 23, item 4; docs/capture.md "Noise calibration")

Simulated captures (takigi.sim, kinran 32 x 32, OGM protocol at 15 x 30 degrees: 72
lights x 6 exposures) through several cameras, merged with and without the exposures'
consistency calibration (takigi.capture.merge.calibrate_rel_var); prints the median of
|R - T| / sd over unsaturated observations with T > 1e-3 (0.674 for a unit Gaussian), also
by brightness T (1e-3-0.03, 0.03-0.3, 0.3-3, > 3).

    python bench/bench_merge_noise.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


def main():
    from takigi.capture import merge as mg
    from takigi.capture.manifest import load_manifest
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.store import open_store
    from takigi.sim import noise_free, simulate_swatch
    from takigi.sim.camera import Camera
    from takigi.sim.capture import simulate_capture

    @dataclass
    class FlickeringLamp(Camera):
        flicker: float = 0.02

        def expose(self, radiance_e_per_s, exposure_s, rng):
            return super().expose(radiance_e_per_s * (1.0 + self.flicker * rng.standard_normal()), exposure_s, rng)

    d = Path(tempfile.mkdtemp())
    sw = simulate_swatch("kinran", 32, seed=3)
    real = mg.calibrate_rel_var
    cams = [("8-bit, response recovered", Camera(), "recover"), ("8-bit, sRGB known", Camera(), "srgb"),
            ("14-bit linear, 40k e- well, 3 e- read", Camera(bit_depth=14, black_level=512, full_well_e=40000,
                                                              read_noise_e=3.0), "linear"),
            ("12-bit linear, 8k e- well, 12 e- read", Camera(bit_depth=12, full_well_e=8000, read_noise_e=12.0,
                                                             black_level=64), "linear"),
            ("14-bit linear, lamp flicker 2 % per exposure", FlickeringLamp(bit_depth=14, black_level=512), "linear")]
    print("| camera | calibration | relative sd found | median |z| | by T: 1e-3-0.03 / 0.03-0.3 / 0.3-3 / > 3 |")
    print("|---|---|---|---|---|")
    for i, (name, cam, resp) in enumerate(cams):
        cap = simulate_capture(d / f"c{i}", swatch=sw, protocol=ogm_protocol(15, 30), camera=cam, response=resp,
                               quiet=True)
        m = load_manifest(cap)
        T = noise_free(sw, m.light_dirs, m.view_dirs)
        for mode in ("on", "off"):
            mg.calibrate_rel_var = real if mode == "on" else (lambda m, sensor: 0.0)
            st = mg.merge_capture(cap, d / f"c{i}{mode}.zarr", dtype="float32", quiet=True)
            o = open_store(st)
            obs, var = o.read_tile(0, o.shape[1], 0, o.shape[2])
            ok = np.isfinite(var) & (T > 1e-3)
            z = np.abs(obs[ok] - T[ok]) / np.sqrt(var[ok])
            b = T[ok]
            parts = [np.median(z[(b >= lo) & (b < hi)]) for lo, hi in ((1e-3, 0.03), (0.03, 0.3), (0.3, 3), (3, 1e9))
                     if ((b >= lo) & (b < hi)).any()]
            print(f"| {name} | {mode} | {o.metadata['noise_calibration']['response_relative_sd']:.4f} | "
                  f"{np.median(z):.3f} | " + " / ".join(f"{p:.3f}" for p in parts) + " |", flush=True)
    mg.calibrate_rel_var = real


if __name__ == "__main__":
    t = time.perf_counter()
    main()
    print(f"\n{time.perf_counter() - t:.0f} s")
