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
calibration"); and a 16 x 16 capture, where the white reference's 3-pixel smoothing must
be unbiased on the curved fall-off and its variance that of the weights applied at the
edges (merge.smooth_white, docs/capture.md "The white reference's smoothing")."""

import json
from dataclasses import dataclass

import numpy as np
import pytest

from takigi.capture import merge as mg
from takigi.capture.manifest import load_manifest
from takigi.capture.merge import merge_capture
from takigi.capture.protocol import ogm_protocol
from takigi.capture.store import open_store
from takigi.sim import simulate_swatch
from takigi.sim.camera import Camera, LogCurveCamera
from takigi.sim.capture import simulate_capture
from tests.capture.test_response_ml import NORMAL_MEDIAN, x_true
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
    return _log_capture(tmp_path_factory.mktemp("smalllog"), 24, 5, ogm_protocol(30, 60))


def _log_capture(folder, size: int, seed: int, protocol):
    """A kinran capture (its folder, its swatch) by the log camera, response "recover"."""
    sw = simulate_swatch("kinran", size, seed=seed)
    simulate_capture(folder / "kinran", swatch=sw, protocol=protocol, camera=LogCurveCamera(), response="recover",
                     quiet=True)
    return folder / "kinran", sw


def test_variances_right_with_a_curve_recovered_from_a_small_capture(small_log_capture, tmp_path):
    cap, sw = small_log_capture
    store = merge_capture(cap, tmp_path / "rec.zarr", dtype="float32", quiet=True)
    z = float(np.median(z_scores(store, sw, cap)))
    # measured 0.681 (0.670 with the true curve as a file; 0.714 without the curve's own
    # error in the variances)
    assert abs(z / NORMAL_MEDIAN - 1) < 0.10, z
    meta = open_store(store).metadata
    var = np.asarray(meta["noise_calibration"]["curve_relative_variance"])
    codes = np.arange(10, 246)
    ratio = np.asarray(meta["response"])[codes] / x_true(codes)[:, None]
    err = ratio / np.median(ratio, axis=0) - 1.0
    # the curve's error against its own predicted sd (a unit Gaussian's median 0.674):
    # measured 0.78 (error 0.16 %, sd 0.20 %); without the bias correction 1.38 (0.26 %, 0.19 %)
    assert 0.4 < np.median(np.abs(err) / np.sqrt(var[codes])) < 1.0


def test_smoothed_white_variance_is_that_of_the_weights_applied():
    """merge._smooth_sq against the filter written out as a matrix (its response to each
    unit impulse), edges and images narrower than the kernel included."""
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng(0)
    for h, w, s in [(16, 16, 3.0), (5, 40, 2.0), (1, 9, 1.0), (2, 2, 3.0)]:
        k = np.stack([gaussian_filter(np.eye(h * w)[q].reshape(h, w), s, mode="nearest").ravel()
                      for q in range(h * w)], 1)
        v = rng.uniform(0.5, 2.0, (h, w))
        np.testing.assert_allclose(mg._smooth_sq(v, s).ravel(), (k * k) @ v.ravel(), rtol=1e-12)


@pytest.fixture(scope="module")
def tiny_log_capture(tmp_path_factory):
    """kinran 16 x 16 under OGM at 15 x 30 degrees (72 lights), the log camera: the white
    reference's 3-pixel smoothing spans much of the image."""
    return _log_capture(tmp_path_factory.mktemp("tinylog"), 16, 3, ogm_protocol(15, 30))


def test_white_smoothing_unbiased_on_a_16_pixel_capture(tiny_log_capture, tmp_path):
    """The simulator's vignetting, 8 % from centre to corner over 16 pixels, is curved on the
    scale of the white's 3-pixel Gaussian: plain smoothing read the white 1.1 % low at the
    centre and 1.9 % high at the corners (bench/results/merge_noise_curve.md)."""
    cap, sw = tiny_log_capture
    m = load_manifest(cap)
    true_file = tmp_path / "true.json"
    true_file.write_text(json.dumps({"table": np.repeat(x_true(np.arange(256))[:, None], 3, 1).tolist()}))
    m.camera["response"] = {"file": str(true_file)}
    z_true = float(np.median(z_scores(merge_capture(m, tmp_path / "true.zarr", dtype="float32", quiet=True),
                                      sw, cap)))
    # measured 0.664 with the true curve (0.761 with plain smoothing)
    assert abs(z_true / NORMAL_MEDIAN - 1) < 0.10, z_true
    z = float(np.median(z_scores(merge_capture(cap, tmp_path / "rec.zarr", dtype="float32", quiet=True), sw, cap)))
    # measured 0.729 with the curve recovered (0.813 with plain smoothing)
    assert abs(z / NORMAL_MEDIAN - 1) < 0.10, z


def test_smoothed_white_is_unbiased_and_its_variance_right():
    """merge.smooth_white on a white field of known truth (takigi.sim's lamp fall-off and
    vignetting) plus Gaussian noise of known variance, over many draws: the mean error
    (plain 3-pixel smoothing: -1.1 % at the centre, +1.9 % at the corners of a 16-pixel
    image) and, on a 48-pixel image (where the trend's own fit noise is negligible), the
    spread against the variance returned at the centre, an edge and a corner (plain
    smoothing's 1 / (4 pi s^2) is 4-5x too small in sd at a corner)."""
    rng = np.random.default_rng(1)
    light = np.array([0.3, 0.2, 0.0])
    light[2] = np.sqrt(1 - light @ light)
    for size, draws in ((16, 300), (48, 600)):
        truth = Camera().falloff(light, size, size, (size * 50e-6,) * 2)[..., None] * np.full(3, 1e5)
        varw = (0.02 * truth) ** 2
        out = [mg.smooth_white((truth + rng.standard_normal(truth.shape) * np.sqrt(varw)).astype(np.float32),
                               varw.astype(np.float32), 3.0, 0.0) for _ in range(draws)]
        e = np.stack([o[0] for o in out]).astype(np.float64)
        v = out[0][1]
        bias = e.mean(0) / truth - 1
        se = e.std(0) / truth / np.sqrt(draws)
        # the mean error is that of the draws' noise: measured max 0.12 %, median 0.45-0.66 se
        assert np.abs(bias).max() < 3e-3, np.abs(bias).max()
        assert np.median(np.abs(bias) / se) < 1.0, np.median(np.abs(bias) / se)
        if size == 48:
            for i, j in ((24, 24), (0, 24), (0, 0)):
                ratio = e[:, i, j].var(0) / v[i, j]
                assert np.all((0.85 < ratio) & (ratio < 1.15)), (i, j, ratio)


def test_smoothed_white_with_saturated_pixels_is_the_masked_filter():
    """Pixels of infinite variance get no weight: values and variances against the
    normalised filter K_pq = G_pq m_q / sum_q G_pq m_q written out as a matrix."""
    from scipy.ndimage import gaussian_filter
    rng = np.random.default_rng(2)
    h, w, s = 12, 10, 2.0
    g = np.stack([gaussian_filter(np.eye(h * w)[q].reshape(h, w), s, mode="nearest").ravel()
                  for q in range(h * w)], 1)
    ew = (1e4 * (1 + 0.01 * rng.standard_normal((h, w, 3)))).astype(np.float32)
    varw = np.full((h, w, 3), 1e4, np.float32)
    varw[2:5, 3:6, 0] = np.inf        # a saturated patch in one channel
    e, v = mg.smooth_white(ew, varw, s, 0.0)
    for c in range(3):
        m = np.isfinite(varw[..., c]).ravel()
        k = g * m[None, :] / (g @ m)[:, None]
        q = mg._quadratic_trend(ew[..., c], m.reshape(h, w)).ravel()
        np.testing.assert_allclose(e[..., c].ravel(), q + k @ np.where(m, ew[..., c].ravel() - q, 0), rtol=1e-5)
        np.testing.assert_allclose(v[..., c].ravel()[m], ((k * k) @ np.where(m, varw[..., c].ravel(), 0))[m],
                                   rtol=1e-5)
        assert np.all(np.isinf(v[..., c].ravel()[~m]))
