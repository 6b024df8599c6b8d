"""The batched fit: recovery of known parameters, resume, bad input, holdout, I/O, CLI."""

import json

import numpy as np
import pytest
from scipy.optimize import least_squares

from takigi.capture.observations import from_arrays
from takigi.errors import InputError
from takigi.fit import fit, holdout_mask
from takigi.fit import core
from takigi.fit.bundles import PreparedTile
from takigi.fit.fitlights import FitLights
from takigi.fit.init import light_solid_angles
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.material_io import read_material
from takigi.models import get_model

LD = ogm_light_dirs()
LD_COARSE = ogm_light_dirs(theta_step=6.0, phi_step=10.0)   # 540 lights: quick tests


def angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


def psi_err_deg(a, b):
    return np.degrees(np.abs((a - b + np.pi / 2) % np.pi - np.pi / 2))


@pytest.fixture(scope="module")
def synth():
    rng = np.random.default_rng(7)
    gt = random_parameters((8, 8), rng)
    return gt, render(gt, LD, rng=rng)


def test_recovers_beckmann_parameters_full_protocol(synth):
    gt, cap = synth
    mat = fit(cap, "beckmann", tile=8, quiet=True)
    assert np.median(angle_deg(mat.normal, gt["normal"])) < 0.5
    for k in ("rho_d", "rho_s", "sigma_x", "sigma_y"):
        assert np.median(np.abs(getattr(mat, k) / gt[k] - 1)) < 0.02, k
    aniso = gt["sigma_x"] / gt["sigma_y"] >= 1.5
    assert np.median(psi_err_deg(mat.psi, gt["psi"])[aniso]) < 1.0
    s = mat.metadata["summary"]
    assert 0.8 < s["median_chi2"] < 1.2          # residuals at the simulated noise level
    assert s["converged_fraction"] > 0.95


def test_recovers_paper_model_and_gold():
    rng = np.random.default_rng(8)
    gt = random_parameters((6, 6), rng, kind="gold")
    cap = render(gt, LD_COARSE, model="paper", rng=rng)
    mat = fit(cap, "paper", tile=6, quiet=True)
    assert np.median(angle_deg(mat.normal, gt["normal"])) < 1.0
    for k in ("rho_s", "sigma_x", "sigma_y"):
        assert np.median(np.abs(getattr(mat, k) / gt[k] - 1)) < 0.05, k
    assert np.median(np.abs(mat.rho_d / gt["rho_d"] - 1)) < 0.2   # gold: diffuse is 2-5 % of the signal


def test_cost_not_worse_than_scipy_least_squares(synth):
    """Same model and initialisation: scipy's trf on all 11 parameters reaches no lower cost."""
    gt, cap = synth
    m = get_model("beckmann")
    obs, var = cap.read_tile(0, 2, 0, 2)
    lights = FitLights.build(cap.light_dirs, cap.view_dirs, np.ones(len(LD), bool), m.NAME)
    res = core.fit_tile(obs, var, lights, m, 1.0, 0.0, 100)
    from takigi.models.geometry import normal_from_slopes
    for p in range(4):
        y, x = divmod(p, 2)
        yo = obs[:, y, x].astype(np.float64)
        sw = 1 / np.sqrt(var[:, y, x].astype(np.float64))
        th, rho = res["theta"][p], res["rho"][p]

        def resid(q):
            n = normal_from_slopes(q[0], q[1])
            R = m.reflectance(LD, cap.view_dirs, n, q[2], np.exp(q[3]), np.exp(q[4]), q[5:8], q[8:11])
            return ((R - yo) * sw).ravel()

        q0 = np.concatenate([th * (1 + 1e-2), rho * 1.05])
        ls = least_squares(resid, q0, method="trf", x_scale="jac")
        assert res["cost"][p] <= ls.cost * (1 + 1e-6)


def test_resume_gives_identical_result(tmp_path, synth):
    gt, cap = synth
    out = tmp_path / "mat"
    ref = fit(cap, "beckmann", tile=4, quiet=True)
    with pytest.raises(KeyboardInterrupt):
        fit(cap, "beckmann", out=out, tile=4, quiet=True, _stop_after_tiles=2)
    assert not out.exists() and len(list((tmp_path / "mat.partial" / "tiles").glob("*.npz"))) == 2
    with pytest.raises(InputError, match="different settings.*model"):
        fit(cap, "paper", out=out, tile=4, quiet=True)
    mat = fit(cap, "beckmann", out=out, tile=4, quiet=True)
    assert mat.metadata["summary"]["tiles_resumed"] == 2
    assert not (tmp_path / "mat.partial").exists()
    for k in ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual"):
        np.testing.assert_array_equal(getattr(mat, k), getattr(ref, k), err_msg=k)
    back = read_material(out)
    for k in ("rho_d", "rho_s", "normal", "sigma_x", "sigma_y"):
        np.testing.assert_array_equal(getattr(back, k), getattr(ref, k), err_msg=k)
    np.testing.assert_allclose(back.psi, ref.psi, atol=1e-6)
    np.testing.assert_array_equal(back.flags, ref.flags)
    assert json.loads((out / "summary.json").read_text())["fitted_texels"] == 64


def test_too_few_lights_is_an_error():
    ld = LD[::200][:10]
    cap = from_arrays(np.ones((10, 2, 2, 3)), ld)
    with pytest.raises(InputError, match="10 lights.*at least 16"):
        fit(cap, quiet=True)


def test_bad_texels_are_flagged_not_garbage():
    rng = np.random.default_rng(3)
    gt = random_parameters((4, 4), rng)
    cap = render(gt, LD_COARSE, rng=rng)
    obs, var = cap.observations.copy(), cap.variance.copy()
    obs[:, 0, 0] = rng.normal(0, 0.002, obs[:, 0, 0].shape)         # dark: pure noise
    obs[5:40, 0, 1, 1] = np.nan                                        # NaN observations
    obs[7, 0, 2, 0] = -1.0                                             # negative beyond noise
    var[10:, 0, 3] = np.inf                                            # nearly everything missing
    mat = fit(from_arrays(obs, LD_COARSE, variance=var), tile=4, quiet=True)
    f = mat.flags
    assert f[0, 0] & core.FLAG_DARK and np.all(mat.rho_d[0, 0] == 0) and np.all(mat.rho_s[0, 0] == 0)
    assert f[0, 1] & core.FLAG_NAN and np.all(np.isfinite(mat.rho_d[0, 1]))
    assert f[0, 2] & core.FLAG_NEGATIVE
    assert f[0, 3] & core.FLAG_TOO_FEW and np.all(np.isnan(mat.rho_d[0, 3]))
    # texels with excluded observations are still fitted well
    for y, x in ((0, 1), (0, 2)):
        assert angle_deg(mat.normal[y, x], gt["normal"][y, x]) < 1.0
    clean = (f & (core.FLAG_DARK | core.FLAG_TOO_FEW)) == 0
    assert clean.sum() == 14
    assert mat.metadata["summary"]["flag_counts"]["dark"] == 1


def test_holdout_selection_and_error(synth):
    hm = holdout_mask(2160, 0.2)
    assert hm.sum() == 432 and hm[4] and not hm[0]
    gt, cap = synth
    mat = fit(cap, "beckmann", tile=8, holdout=0.2, quiet=True)
    h = mat.metadata["summary"]["holdout"]
    assert h["lights"] == 432
    assert h["relative_rmse"] < 0.05
    with pytest.raises(InputError, match="holdout"):
        holdout_mask(100, 0.7)


# initialise_fast runs its passes over the lights in float32, the reference in float64: the
# starts differ by float32 rounding (measured: 1.5e-6 in theta at most on this test's texels,
# 1.7e-5 on 1,024 gold texels of the speed bench)
INIT_F32_ATOL = 1e-5


def test_compiled_init_matches_reference():
    """initialise_fast (histogram selections, the noise test by counting) against the numpy
    reference: the same lobe decisions and the same starting geometry, on both light sets
    (540 lights; the full 2,160-light protocol) and on edge texels (no valid light, five,
    pure noise about zero, a constant texel, specular outliers only, NaN at lights flagged
    valid; +inf there is out of contract: the reference's nan_to_num would make it a peak)."""
    from takigi.fit.init import initialise, initialise_fast, light_solid_angles
    from takigi.models.geometry import normal_from_slopes
    for model, kind, ld, shape in (("beckmann", "mixed", LD_COARSE, (4, 6)), ("paper", "gold", LD_COARSE, (4, 6)),
                                   ("beckmann", "mixed", ogm_light_dirs(), (3, 4))):
        rng = np.random.default_rng(11)
        gt = random_parameters(shape, rng, kind=kind)
        cap = render(gt, ld, model=model, rng=rng)
        obs, var = cap.read_tile(0, shape[0], 0, shape[1])
        P, L = shape[0] * shape[1], len(ld)
        o = np.moveaxis(obs, 0, 2).reshape(P, L, 3)
        y, w, _, _ = core.prepare_weights(o, np.moveaxis(var, 0, 2).reshape(P, L, 3))
        valid = np.all(w > 0, axis=2)
        valid[0, :100] = False
        om = light_solid_angles(ld)
        a, ha, aa = initialise(y, valid, ld, cap.view_dirs, om, model, alt=True)
        b, hb, ba = initialise_fast(core.to_planar(y), valid, ld, cap.view_dirs, om, model, alt=True)
        np.testing.assert_array_equal(ha, hb)
        np.testing.assert_allclose(a, b, atol=INIT_F32_ATOL)
        # the second starts: where no lobe stands out but the residual peaks above ALT_NOISE
        np.testing.assert_array_equal(np.isfinite(aa), np.isfinite(ba))
        assert not np.isfinite(ba[hb]).any()
        np.testing.assert_allclose(aa[np.isfinite(aa)], ba[np.isfinite(ba)], atol=INIT_F32_ATOL)
        # and the initial normal is already close to the truth
        assert np.median(angle_deg(normal_from_slopes(b[:, 0], b[:, 1]), gt["normal"].reshape(-1, 3))) < 5
        assert ha.any() and not ha.all() if kind == "mixed" else True
        # edge texels, as the fit may hand them over
        ye, ve = y[:6].copy(), valid[:6].copy()
        ve[0] = False                                         # no valid light
        ve[1] = False
        ve[1, np.flatnonzero(ld[:, 2] > 0.5)[:5]] = True      # five
        ye[2] = rng.normal(0.0, 1e-3, ye[2].shape).astype(ye.dtype)    # noise about zero (both signs)
        ye[3] = 0.25                                          # constant: every order statistic tied
        ye[4] = 0.0
        ye[4, ::37] = 3.0                                     # a few specular outliers, nothing else
        ye[5, ::50] = np.nan                                  # NaN at lights flagged valid
        a, ha = initialise(ye, ve, ld, cap.view_dirs, om, model)
        b, hb = initialise_fast(core.to_planar(ye), ve, ld, cap.view_dirs, om, model)
        np.testing.assert_array_equal(ha, hb)
        np.testing.assert_array_equal(ha[:5], [False, False, False, True, True])
        # the constant texel's lobe comes out isotropic (sigma_x = sigma_y): its psi is
        # arbitrary (atan2 of rounding noise; the replaced kernel gave a third value)
        iso = np.abs(a[:, 3] - a[:, 4]) < 1e-9
        a[iso, 2] = b[iso, 2] = 0.0
        np.testing.assert_allclose(a, b, atol=INIT_F32_ATOL)
        assert np.all(np.isfinite(b))


def test_compiled_prepare_matches_reference():
    rng = np.random.default_rng(4)
    L, h, w = 40, 3, 5
    obs = rng.normal(0.3, 0.3, (L, h, w, 3)).astype(np.float32)
    var = rng.uniform(1e-4, 1e-2, (L, h, w, 3)).astype(np.float32)
    obs[3, 1, 2, 0] = np.nan
    obs[5, 0, 0, 1] = -1.0
    var[7, 2, 4, 2] = np.inf
    use = np.arange(L) % 5 != 4
    for v in (var, np.ones_like(var)):
        P = h * w
        y, wt = core.aligned_empty((P, 3, use.sum()), np.float32), core.aligned_empty((P, 3, use.sum()), np.float32)
        yh = np.empty((P, (~use).sum(), 3), np.float32)
        wh, fl, st = np.empty_like(yh), np.empty(P, np.uint16), np.empty((P, 5))
        valid = np.empty((P, use.sum()), bool)
        core._prepare_tile_rows(obs, v, np.flatnonzero(use), np.flatnonzero(~use), core._is_unweighted(v),
                                PreparedTile(y, wt, yh, wh, valid, fl, st))
        o2 = np.moveaxis(obs, 0, 2).reshape(P, L, 3)
        yr, wr, fr, _ = core.prepare_weights(o2, np.moveaxis(v, 0, 2).reshape(P, L, 3))
        np.testing.assert_array_equal(y, core.to_planar(yr[:, use]))
        np.testing.assert_array_equal(wt, core.to_planar(wr[:, use]))
        np.testing.assert_array_equal(yh, yr[:, ~use])
        np.testing.assert_array_equal(fl, fr)
        np.testing.assert_array_equal(st[:, 1], (wr[:, use] > 0).sum(axis=(1, 2)))
    assert core._is_unweighted(np.ones(4)) and not core._is_unweighted(var)
    # a window of a wider capture (not C-contiguous): scanned in place, same answers
    wide = np.ones((5, 3, 8, 3), np.float32)
    wide[:, :, 6:] = np.nan                                   # outside the window: unusable
    assert core._is_unweighted(wide[:, :, :4]) and not core._is_unweighted(np.where(wide > 0, 2.0, 1.0)[:, :, :4])
    wide[4, 2, 1, 2] = 0.5                                    # one weighted variance, in the last plane
    assert not core._is_unweighted(wide[:, :, :4]) and core._is_unweighted(wide[:, :, 6:]) is False
    np.testing.assert_allclose(light_solid_angles(LD_COARSE).sum(), 2 * np.pi, rtol=0.15)
