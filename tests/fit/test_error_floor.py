"""The fit's discrepancy floor: weights 1 / (var + error_floor^2) (docs/fit.md, "Weights")."""

import numpy as np
import pytest

from takigi.capture.observations import from_arrays
from takigi.errors import InputError
from takigi.fit import core, fit
from takigi.fit.bundles import PreparedTile
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.frames import normalize
from takigi.models import beckmann

LD = ogm_light_dirs(theta_step=6.0, phi_step=10.0)   # 540 lights


def test_weights_include_the_floor_in_both_preparations():
    rng = np.random.default_rng(2)
    L, h, w = 30, 2, 3
    obs = rng.uniform(0.05, 0.4, (L, h, w, 3)).astype(np.float32)
    var = rng.uniform(1e-8, 1e-4, (L, h, w, 3)).astype(np.float32)
    P, f2 = h * w, 2e-3 ** 2
    o = np.moveaxis(obs, 0, 2).reshape(P, L, 3)
    v = np.moveaxis(var, 0, 2).reshape(P, L, 3)
    y, wr, _, _ = core.prepare_weights(o, v, f2)
    np.testing.assert_allclose(wr, 1.0 / (v.astype(np.float64) + f2), rtol=1e-6)
    idx = np.arange(L)
    yy, ww = np.empty((P, 3, L), np.float32), np.empty((P, 3, L), np.float32)
    yh, wh = np.empty((P, 0, 3), np.float32), np.empty((P, 0, 3), np.float32)
    fl, st, valid = np.empty(P, np.uint16), np.empty((P, 5)), np.empty((P, L), np.bool_)
    core._prepare_tile_rows(obs, var, idx, idx[:0], False, PreparedTile(yy, ww, yh, wh, valid, fl, st), f2)
    np.testing.assert_allclose(ww, core.to_planar(wr), rtol=1e-6)
    # the dark test's statistic uses the measurement's own variance, not the floor
    np.testing.assert_allclose(st[:, 3], np.sum(o.astype(np.float64) ** 2 / v, axis=(1, 2)), rtol=1e-5)
    # the unweighted mode (unit variance placeholders) ignores the floor
    _, wu, _, _ = core.prepare_weights(o, np.ones_like(v), f2)
    assert np.all(wu == 1.0)


def test_a_faint_but_precisely_measured_texel_is_not_dark():
    gt = random_parameters((1, 2), np.random.default_rng(0))
    gt["rho_d"] = np.full((1, 2, 3), 2e-3)
    gt["rho_s"] = np.full((1, 2, 3), 1e-3)
    cap = render(gt, LD, rel_noise=0.01, abs_noise=1e-5, rng=np.random.default_rng(1))
    mat = fit(cap, tile=2, quiet=True, lobes=1)
    assert not np.any(mat.flags & core.FLAG_DARK)
    assert np.all(np.abs(mat.rho_d / 2e-3 - 1) < 0.1)


def test_floor_keeps_precise_dark_observations_from_pulling_the_lobe():
    # each texel the mean of 9 facets tilted ~2 deg apart (soft terminator and slightly
    # non-Beckmann lobe), measured to 0.3 % with a 1e-5 read floor: one lobe fits the
    # bright data but not the dark ones to that precision
    rng = np.random.default_rng(3)
    H, W, S = 3, 4, 9
    tilt = rng.normal(0, np.tan(np.radians(2.0)), (S, H, W, 2))
    n = normalize(np.concatenate([tilt, np.ones((S, H, W, 1))], -1))
    rd = rng.uniform(0.2, 0.5, (H, W, 3))
    rs = rng.uniform(0.2, 0.5, (H, W, 1)) * np.ones(3)
    psi = rng.uniform(0, np.pi, (H, W))
    sx, sy = np.full((H, W), 0.15), np.full((H, W), 0.08)
    l = LD[:, None, None, :]
    R = np.mean([beckmann.reflectance(l, np.array([0, 0, 1.0]), n[k][None], psi[None], sx[None], sy[None],
                                      rd[None], rs[None]) for k in range(S)], axis=0)
    var = (0.003 * R) ** 2 + 1e-5 ** 2
    obs = (R + rng.normal(size=R.shape) * np.sqrt(var)).astype(np.float32)
    cap = from_arrays(obs, LD, variance=var.astype(np.float32))
    err = {f: fit(cap, holdout=0.2, tile=4, quiet=True, lobes=1, error_floor=f).metadata["summary"]
           for f in (0.0, core.ERROR_FLOOR)}
    assert err[core.ERROR_FLOOR]["holdout"]["relative_rmse"] < 0.95 * err[0.0]["holdout"]["relative_rmse"]
    assert err[core.ERROR_FLOOR]["settings"]["error_floor"] == core.ERROR_FLOOR


@pytest.mark.parametrize("bad", [-1e-3, float("nan"), float("inf")])
def test_bad_floor_is_refused(bad):
    cap = render(random_parameters((1, 1), np.random.default_rng(0)), LD)
    with pytest.raises(InputError, match="error_floor"):
        fit(cap, quiet=True, error_floor=bad)


def test_resume_refuses_another_floor(tmp_path):
    cap = render(random_parameters((2, 4), np.random.default_rng(0)), LD)
    out = tmp_path / "m"
    with pytest.raises(KeyboardInterrupt):
        fit(cap, out=out, tile=2, quiet=True, lobes=1, _stop_after_tiles=1)
    with pytest.raises(InputError, match="error_floor"):
        fit(cap, out=out, tile=2, quiet=True, lobes=1, error_floor=1e-2)


def test_float32_range_bound_from_the_floor():
    """core._weights_in_float32_range: with an error floor f the weights (<= 1/f^2) and |w y|
    need no per-texel check unless y is huge; without a floor every texel is checked."""
    stats = np.zeros((3, 5))
    stats[:, 4] = [0.5, 1e3, 1e13]                    # largest usable y per texel
    np.testing.assert_array_equal(core._weights_in_float32_range(stats, 2e-3), [True, True, False])
    assert not core._weights_in_float32_range(stats, 0.0).any()
    # the bound holds on real prepared weights
    rng = np.random.default_rng(5)
    obs = rng.uniform(-0.01, 3.0, (40, 2, 3, 3)).astype(np.float32)
    var = rng.uniform(1e-12, 1e-3, (40, 2, 3, 3)).astype(np.float32)
    P, L, f2 = 6, 40, 2e-3 ** 2
    yy, ww = np.empty((P, 3, L), np.float32), np.empty((P, 3, L), np.float32)
    st = np.empty((P, 5))
    e = np.empty((P, 0, 3), np.float32)
    core._prepare_tile_rows(obs, var, np.arange(L), np.arange(0), False,
                            PreparedTile(yy, ww, e, e.copy(), np.empty((P, L), bool),
                                         np.empty(P, np.uint16), st), f2)
    ok = core._weights_in_float32_range(st, 2e-3)
    assert ok.all()
    assert ww.max() <= 1 / f2 and np.abs(ww * yy).max(axis=(1, 2)).max() <= max(st[:, 4].max() / f2, 2.5 / 2e-3)
