"""A recovered camera response and the merge's variances (issue 23, item 4).

The camera: takigi.sim's noise model (shot + read noise, clipped at the full well) with a
12,000 e- well, 8 e- read noise and an 8-bit log-like curve z = 255 ln(1 + A x) / ln(1 + A)
(x = electrons / full well) -- not the sRGB curve of the simulator's own camera, and
unknown to the merge, which recovers it (`camera.response: "recover"`). The truth the
tests hold the recovery to is that curve's inverse, x(z) = (exp(z / 255 ln(1 + A)) - 1) / A;
the merge's variances are held to the noise-free reflectance factors of the swatch."""

import json

import numpy as np
import pytest

from takigi.capture import merge as mg
from takigi.capture.merge import merge_capture
from takigi.capture.protocol import OGM_EXPOSURES_S, ogm_protocol
from takigi.capture.response import recover_response_from_stacks
from takigi.capture.store import open_store
from takigi.cli import main
from takigi.sim import simulate_swatch
from takigi.sim.camera import LogCurveCamera
from takigi.sim.capture import simulate_capture
from tests.capture.truth import z_scores

FULL_WELL_E, READ_NOISE_E = LogCurveCamera.full_well_e, LogCurveCamera.read_noise_e
NORMAL_MEDIAN = 0.6745          # median of |N(0, 1)|; the target is within 10 % of it


def x_true(z):
    """The log camera's inverse response: linear fraction of the well of code z."""
    return LogCurveCamera().inverse_response(z)


def _curve_error(table):
    """|x(z) / x_true(z) - 1| at codes 10..245, after one scale per channel (a constant
    scale of the curve cancels in R = rho_w cos E / E_white, and no exposure series fixes it)."""
    z = np.arange(10, 246)
    ratio = table[z] / x_true(z)[:, None]
    return np.abs(ratio / np.median(ratio, axis=0) - 1.0)


def test_refined_curve_is_closer_to_the_truth_than_debevec_malik():
    cam, rng = LogCurveCamera(), np.random.default_rng(7)
    stacks = []
    for _ in range(4):        # 4 scenes of 40 x 50 pixels, log-uniform irradiances, the OGM's 6 exposures
        rate = np.exp(rng.uniform(np.log(1.8e3), np.log(1.8e6), (40, 50, 1))) * np.array([1.0, 0.7, 0.45])
        stacks.append(np.stack([cam.expose(rate, t, rng) for t in OGM_EXPOSURES_S]))
    kw = dict(full_well_e=FULL_WELL_E, read_noise_e=READ_NOISE_E)
    dm = _curve_error(recover_response_from_stacks(stacks, OGM_EXPOSURES_S, 256, np.random.default_rng(0),
                                                   ml_pixels=0, **kw))
    ml = _curve_error(recover_response_from_stacks(stacks, OGM_EXPOSURES_S, 256, np.random.default_rng(0), **kw))
    # measured: Debevec-Malik median 0.27-0.64 %, p90 1.3-1.5 %, max 8 %; refined median
    # 0.11-0.15 %, p90 0.28-0.38 %, max 0.6-0.9 % (per channel)
    assert np.median(ml) < 0.5 * np.median(dm), (np.median(ml), np.median(dm))
    assert np.percentile(ml, 90) < 0.5 * np.percentile(dm, 90)
    assert np.median(ml) < 0.003 and ml.max() < 0.02, (np.median(ml), ml.max())


@pytest.fixture(scope="module")
def log_capture(tmp_path_factory):
    """kinran 32 x 32, OGM protocol at 15 x 30 degrees (72 lights x 6 exposures), through
    the log camera; the merge recovers its response."""
    out = tmp_path_factory.mktemp("logcam") / "kinran"
    sw = simulate_swatch("kinran", 32, seed=3)
    simulate_capture(out, swatch=sw, protocol=ogm_protocol(15, 30), camera=LogCurveCamera(), response="recover",
                     quiet=True)
    return out, sw


@pytest.fixture(scope="module")
def recovered_store(log_capture, tmp_path_factory):
    cap, _ = log_capture
    return merge_capture(cap, tmp_path_factory.mktemp("merged") / "rec.zarr", dtype="float32", quiet=True)


def test_merge_variances_are_right_with_the_recovered_response(log_capture, recovered_store, tmp_path,
                                                                 monkeypatch):
    cap, sw = log_capture
    z = np.median(z_scores(recovered_store, sw, cap))
    # measured 0.715 (0.683 with the true curve given as a response file)
    assert abs(z / NORMAL_MEDIAN - 1) < 0.10, z
    # Debevec-Malik alone (measured 0.878): the variances 1.7x too small
    real = mg.recover_response
    monkeypatch.setattr(mg, "recover_response", lambda m, **kw: real(m, ml_pixels=0, **kw))
    z_dm = np.median(z_scores(merge_capture(cap, tmp_path / "dm.zarr", dtype="float32", quiet=True), sw, cap))
    assert z_dm > 1.1 * NORMAL_MEDIAN, z_dm


def test_a_calibrated_response_file_gives_the_same_values_and_variances(log_capture, recovered_store, tmp_path):
    cap, sw = log_capture
    resp = tmp_path / "response.json"
    assert main(["capture", "calibrate-response", str(cap), "-o", str(resp)]) == 0
    table = np.asarray(json.loads(resp.read_text())["table"])
    assert np.median(_curve_error(table)) < 0.005         # the refined curve, not Debevec-Malik's (0.3-0.5 %)
    out = tmp_path / "reused.zarr"
    assert main(["capture", "merge", str(cap), str(out), "--response", str(resp), "--dtype", "float32",
                 "--quiet"]) == 0
    a, b = open_store(recovered_store), open_store(out)
    obs_a, var_a = a.read_tile(0, 32, 0, 32)
    obs_b, var_b = b.read_tile(0, 32, 0, 32)
    assert np.array_equal(np.isfinite(var_a), np.isfinite(var_b))
    ok = np.isfinite(var_a)
    # the file keeps 9 digits of each code's value
    np.testing.assert_allclose(obs_b, obs_a, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(var_b[ok], var_a[ok], rtol=1e-4, atol=1e-12)
    assert (b.metadata["noise_calibration"]["response_relative_sd"]
            == pytest.approx(a.metadata["noise_calibration"]["response_relative_sd"], abs=1e-4))
