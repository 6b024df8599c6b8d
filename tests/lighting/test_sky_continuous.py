"""The continuous sky (issue 21 item 4; docs/lighting.md "A continuous sky"): key frames of the
full model interpolated log-linearly per pixel, the bright stars where they are, and every
frame's panorama in the bundle."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from takigi.errors import InputError
from takigi.lighting import astro, stars
from takigi.lighting.bright_stars import rows
from takigi.lighting.panorama import pixel_directions, row_solid_angles
from takigi.lighting.sky import AtmosphereParams, sky_series
from takigi.lighting.sky_frames import read_frame, write_sky_frames
from takigi.lighting.sky_interp import interpolation_error, key_bracket, log_lerp

KYOTO = (34.9916, 135.7515)


def test_log_lerp_is_exact_at_the_keys_and_for_an_exponential_decay():
    a, b = np.array([2.0, 1e-6, 0.0]), np.array([0.5, 1e-8, 0.0])
    assert np.array_equal(log_lerp(a, b, 0.0), a) and np.array_equal(log_lerp(a, b, 1.0), b)
    # L(t) = L0 exp(-t / tau) is what twilight nearly is: log-linear is exact for it
    t = np.linspace(0, 1, 7)
    L = 3.0 * np.exp(-t / 0.2)
    for w, ref in zip(t, L):
        assert float(log_lerp(np.array([L[0]]), np.array([L[-1]]), float(w))[0]) == pytest.approx(ref, rel=1e-12)
    assert key_bracket(np.array([0.0, 5.0, 10.0]), 7.5) == (1, 2, 0.5)
    assert key_bracket(np.array([0.0, 5.0, 10.0]), 12.0) == (2, 2, 0.0)


def test_precession_reproduces_meeus_example_21b():
    # theta Persei (Meeus example 21.b): alpha0 = 2h44m11.986s, delta0 = +49 13' 42.48" (J2000)
    # carried by its proper motion to 2028 Nov 13.19 TD give 41.054063 and 49.227750 degrees;
    # precessed to that date (T = 0.288670500): 2h46m11.331s, +49 20' 54.54"
    ra, dec = stars.precess_from_j2000(np.array([41.054063]), np.array([49.227750]), 0.288670500)
    assert float(ra[0]) == pytest.approx(41.547214, abs=2e-5)
    assert float(dec[0]) == pytest.approx(49.348483, abs=2e-5)


def test_the_stars_turn_about_the_pole_as_the_full_computation_says():
    t0 = astro.parse_local_time("2026-08-15", "18:40", 9.0)
    d0 = stars.star_directions(t0, *KYOTO, 30.0)
    d1 = stars.star_directions(t0 + dt.timedelta(minutes=40), *KYOTO, 30.0)
    turned = stars.rotate_about_pole(d0, stars.pole_direction(KYOTO[0]), 2400.0)
    err = np.degrees(np.arccos(np.clip(np.sum(turned * d1, axis=1), -1, 1)))
    assert err.max() < 0.01
    names = [r[0] for r in rows()]
    polaris = d1[names.index("Polaris")]
    # Polaris stands 0.7 degrees from the pole: its elevation is the latitude within that
    assert abs(np.degrees(np.arcsin(polaris[1])) - KYOTO[0]) < 0.8
    # Antares (dec -26.4) culminates at 90 - 35.0 - 26.4 = 28.6 degrees, due south, near 19:30
    antares = d1[names.index("Antares")]
    assert 26.0 < np.degrees(np.arcsin(antares[1])) < 28.7 and antares[2] > 0.9 * np.hypot(antares[0], antares[2])


def test_star_photometry_and_extinction():
    cat = rows()
    assert len(cat) == 108 and len({r[0] for r in cat}) == 108
    assert min(r[3] for r in cat) == -1.44          # Sirius (Hipparcos V)
    vega = stars.star_rgb(0.03, "A0")
    assert 683 * float(vega @ [0.2126, 0.7152, 0.0722]) == pytest.approx(2.54e-6 * 10 ** (-0.012), rel=1e-3)
    assert vega[2] > vega[0]                        # an A star is blue-white ...
    m = stars.star_rgb(1.0, "M1")
    assert m[0] > m[2]                              # ... an M star red
    t = stars.extinction(np.array([90.0, 30.0, 5.0, -1.0]))
    assert t[0] == pytest.approx(10 ** (-0.08), rel=1e-3) and t[0] > t[1] > t[2] > 0 and t[3] == 0


@pytest.fixture(scope="module")
def series():
    start = astro.parse_local_time("2026-08-15", "18:44", 9.0)
    until = start + dt.timedelta(minutes=8)
    p = AtmosphereParams(site_elevation_m=30.0)
    full, _ = sky_series(start, until, 1.0, *KYOTO, p, n_lights=8, height=16)
    interp, doc = sky_series(start, until, 1.0, *KYOTO, p, n_lights=8, height=16, key_step_min=4.0, stars=True)
    return full, interp, doc


def test_interpolated_series_matches_the_full_model(series):
    full, interp, doc = series
    assert len(full) == len(interp) == len(doc["frames"]) == 9
    keys = doc["model"]["interpolation"]["key_t_s"]
    assert keys[0] == 0.0 and keys[-1] == 480.0 and len(keys) < 9
    d = pixel_directions(16, 32)
    up, sa = d[..., 1] >= 0, row_solid_angles(16, 32)[:, None]
    errs = [interpolation_error(f.panorama.rgb, g.panorama.rgb, sa, up) for f, g in zip(full, interp)]
    print("dome errors:", [round(e["dome"], 4) for e in errs])
    assert max(e["dome"] for e in errs) < 0.04
    for k, e in enumerate(errs):
        if doc["frames"][k]["t_s"] in keys:
            assert e["max"] < 1e-6               # the keys are the full model
    # the disks are computed at every frame, not interpolated
    for f, g in zip(full, interp):
        np.testing.assert_allclose(g.sun_rgb, f.sun_rgb, rtol=1e-12)
    lux = [f["horizontal_illuminance_lux"] for f in doc["frames"]]
    assert all(b < a for a, b in zip(lux, lux[1:]))      # the sun sets through these minutes
    m = doc["frames"][0]["moon"]
    assert 0.24 < m["angular_radius_deg"] < 0.28 and len(m["irradiance"]) == 3
    st = doc["stars"]
    assert len(st["stars"]) == 108 and abs(np.linalg.norm(st["pole_direction"]) - 1) < 1e-6


def test_key_step_shorter_than_the_step_is_refused():
    start = astro.parse_local_time("2026-08-15", "18:44", 9.0)
    with pytest.raises(InputError) as e:
        sky_series(start, start + dt.timedelta(minutes=4), 2.0, *KYOTO, key_step_min=1.0)
    assert e.value.entry == "--key-step-min"


def test_sky_frames_file_holds_every_frame(series, tmp_path):
    _, interp, _ = series
    entry = write_sky_frames(tmp_path, interp)
    assert entry["frames"] == 9 and (entry["frame_width"], entry["frame_height"]) == (32, 16)
    for k in (0, 4, 8):
        np.testing.assert_array_equal(read_frame(tmp_path / entry["path"], k, 16), interp[k].panorama.rgb)


def test_default_bundle_sky_is_a_frame_a_minute():
    from takigi.scene.bundle import DEFAULT_SKY
    assert DEFAULT_SKY["step_min"] <= 1.0 and DEFAULT_SKY["stars"] and DEFAULT_SKY["key_step_min"] >= 5
