"""The continuous sky's cost and accuracy: the default bundle's sky series (18:40-19:20, a frame a
minute) by key frames + log-linear interpolation (takigi.lighting.sky_interp) against the full
model at every frame, in the same run. Prints the CPU time of each, their ratio, the keys, and the
interpolation's errors over the frames (docs/lighting.md, "A continuous sky").

    .venv/bin/python bench/bench_sky_series.py
"""

from __future__ import annotations

import time

import numpy as np

from takigi.lighting import astro
from takigi.lighting.panorama import pixel_directions, row_solid_angles
from takigi.lighting.sky import AtmosphereParams, sky_series
from takigi.lighting.sky_interp import interpolation_error
from takigi.scene.bundle import DEFAULT_SKY, SITE


def main() -> None:
    sky = DEFAULT_SKY
    a = astro.parse_local_time(sky["date"], sky["start"], SITE["utc_offset_h"])
    b = astro.parse_local_time(sky["date"], sky["until"], SITE["utc_offset_h"])
    p = AtmosphereParams(site_elevation_m=SITE["elevation_m"])
    args = (a, b, sky["step_min"], SITE["lat_deg"], SITE["lon_deg"], p, sky["n_lights"], sky["height"])
    t0 = time.process_time()
    full, _ = sky_series(*args)
    t_full = time.process_time() - t0
    t0 = time.process_time()
    interp, doc = sky_series(*args, key_step_min=sky["key_step_min"])
    t_int = time.process_time() - t0
    h = sky["height"]
    d = pixel_directions(h, 2 * h)
    up, sa = d[..., 1] >= 0, row_solid_angles(h, 2 * h)[:, None]
    errs = [interpolation_error(f.panorama.rgb, g.panorama.rgb, sa, up) for f, g in zip(full, interp)]
    keys = [k / 60 for k in doc["model"]["interpolation"]["key_t_s"]]
    print(f"frames {len(full)}, keys {len(keys)} at minutes {keys}")
    print(f"CPU: full model every frame {t_full:.1f} s, keys + interpolation {t_int:.1f} s, ratio {t_full / t_int:.2f}x")
    print(f"dome integral error: max {max(e['dome'] for e in errs):.4f}, mean {np.mean([e['dome'] for e in errs]):.4f}")
    print(f"per-pixel luminance error: p99 max {max(e['p99'] for e in errs):.3f}, max {max(e['max'] for e in errs):.3f}")


if __name__ == "__main__":
    main()
