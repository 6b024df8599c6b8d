"""The merge's noise model on a capture rig it was not written for (issue 23, item 4).

The rig: takigi.sim's camera under a lamp whose output flickers by FLICKER (relative sd)
from one exposure to the next -- a noise the merge's shot + read + quantisation model
(Granados et al. 2010) does not have. Its variances are then too small (median
|R - T| / sd well above 0.674, a unit Gaussian's); calibrated from the exposures' mutual
consistency (merge.calibrate_rel_var), the median is within 10 % of 0.674.

And a small capture (24 x 24 texels, 18 lights) through an 8-bit camera whose curve the
merge recovers (tests/capture/test_response_ml.py's log camera): the recovered curve's own
error, which the exposures' consistency cannot show, is held by the curve's covariance and
bias-corrected by parametric bootstrap (takigi.capture.response, docs/capture.md "Noise
calibration")."""

from dataclasses import dataclass

import numpy as np
import pytest

from takigi.capture import merge as mg
from takigi.capture.manifest import load_manifest
from takigi.capture.merge import merge_capture
from takigi.capture.protocol import ogm_protocol
from takigi.capture.store import open_store
from takigi.sim import simulate_swatch
from takigi.sim.camera import Camera
from takigi.sim.capture import simulate_capture
from tests.capture.test_response_ml import NORMAL_MEDIAN, LogCurveCamera, x_true
from tests.capture.truth import z_scores

FLICKER = 0.02


@dataclass
class FlickeringLamp(Camera):
    """takigi.sim's camera; the lamp's output varies by FLICKER (relative sd) per exposure."""
    flicker: float = FLICKER

    def expose(self, radiance_e_per_s, exposure_s, rng):
        return super().expose(radiance_e_per_s * (1.0 + self.flicker * rng.standard_normal()), exposure_s, rng)


@pytest.fixture(scope="module")
def flicker_capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("flicker") / "kinran"
    sw = simulate_swatch("kinran", 24, seed=4)
    simulate_capture(out, swatch=sw, protocol=ogm_protocol(15, 30), camera=FlickeringLamp(bit_depth=14,
                     black_level=512), response="linear", quiet=True)
    return out, sw


def _median_z(store, sw, cap):
    return float(np.median(z_scores(store, sw, cap))), open_store(store).metadata["noise_calibration"]


def test_variances_calibrated_on_a_flickering_lamp(flicker_capture, tmp_path, monkeypatch):
    cap, sw = flicker_capture
    z_cal, cal = _median_z(merge_capture(cap, tmp_path / "cal.zarr", dtype="float32", quiet=True), sw, cap)
    assert abs(z_cal / 0.6745 - 1) < 0.10, z_cal
    # the flicker is what was found: each exposure's relative sd ~FLICKER
    assert 0.5 * FLICKER < cal["response_relative_sd"] < 2 * FLICKER
    monkeypatch.setattr(mg, "calibrate_rel_var", lambda m, sensor: 0.0)
    z_raw, _ = _median_z(merge_capture(cap, tmp_path / "raw.zarr", dtype="float32", quiet=True), sw, cap)
    assert z_raw > 1.3 * 0.6745, z_raw


def test_consistent_exposures_need_no_calibration(tiny_capture):
    """The simulator's own camera with the sRGB response known: the model is right, the
    calibration adds (almost) nothing."""
    cap, _ = tiny_capture
    m = load_manifest(cap)
    m.camera["response"] = "srgb"
    sensor = mg._sensor(m, mg.resolve_response(m))
    assert mg.calibrate_rel_var(m, sensor) < 0.005 ** 2


@pytest.fixture(scope="module")
def small_log_capture(tmp_path_factory):
    """kinran 24 x 24, OGM at 30 x 60 degrees (18 lights x 6 exposures: 10,368 pixels in
    all), the log camera, its response unknown to the merge."""
    out = tmp_path_factory.mktemp("smalllog") / "kinran"
    sw = simulate_swatch("kinran", 24, seed=5)
    simulate_capture(out, swatch=sw, protocol=ogm_protocol(30, 60), camera=LogCurveCamera(), response="recover",
                     quiet=True)
    return out, sw


def test_variances_right_with_a_curve_recovered_from_a_small_capture(small_log_capture, tmp_path):
    cap, sw = small_log_capture
    store = merge_capture(cap, tmp_path / "rec.zarr", dtype="float32", quiet=True)
    z = float(np.median(z_scores(store, sw, cap)))
    # measured 0.710 (0.705 with the true curve as a file); before the curve's own error
    # was modelled 0.760, outside the band
    assert abs(z / NORMAL_MEDIAN - 1) < 0.10, z
    meta = open_store(store).metadata
    var = np.asarray(meta["noise_calibration"]["curve_relative_variance"])
    codes = np.arange(10, 246)
    ratio = np.asarray(meta["response"])[codes] / x_true(codes)[:, None]
    err = ratio / np.median(ratio, axis=0) - 1.0
    # the curve's error against its own predicted sd (a unit Gaussian's median 0.674):
    # measured 0.78 (error 0.16 %, sd 0.20 %); without the bias correction 1.38 (0.26 %, 0.19 %)
    assert 0.4 < np.median(np.abs(err) / np.sqrt(var[codes])) < 1.0
