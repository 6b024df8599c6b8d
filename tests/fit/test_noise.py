"""The data's own noise level (takigi.fit.noise) and the variance checks of the readers.

The estimator is checked against the known noise of rendered texels (the variance they
were rendered with), with the variance given right, 10x off either way, and not given;
the readers refuse a variance with 0, negative or NaN values, naming where."""

import numpy as np
import pytest

from takigi.capture import from_arrays
from takigi.capture.store import StoreWriter, open_store
from takigi.errors import InputError
from takigi.fit import fit, fitlights, noise
from takigi.fit import offmodel as om
from takigi.fit.synthetic import ogm_light_dirs

LD = ogm_light_dirs()


@pytest.mark.parametrize("bad, what", [(0.0, "is 0"), (-1e-4, "negative"), (np.nan, "NaN")])
def test_from_arrays_refuses_a_bad_variance_naming_it(bad, what):
    obs = np.full((20, 3, 4, 3), 0.2, np.float32)
    var = np.full_like(obs, 1e-4)
    var[:, 0, 0, 0] = np.inf                  # missing observations are allowed
    var[7, 2, 1, 2] = bad
    with pytest.raises(InputError) as e:
        from_arrays(obs, LD[:20], variance=var)
    msg = str(e.value)
    assert "variance" in msg and what in msg and "light 7" in msg and "y 2, x 1" in msg and "channel 2" in msg
    var[7, 2, 1, 2] = np.inf
    from_arrays(obs, LD[:20], variance=var)   # inf alone is fine


def test_store_reader_refuses_a_bad_variance(tmp_path):
    L, H, W = 20, 8, 8
    obs = np.full((L, H, W, 3), 0.2, np.float32)
    var = np.full_like(obs, 1e-4)
    var[3, 6, 5, 1] = 0.0
    path = tmp_path / "bad.zarr"
    w = StoreWriter(path, LD[:L], np.tile([0.0, 0.0, 1.0], (L, 1)), H, W, dtype="float32", tile=4, light_chunk=L)
    for b in w.pending():
        w.write_batch(b, obs, var)
    w.commit()
    st = open_store(path)
    st.read_tile(0, 4, 0, 4)                          # a tile without the bad value reads
    with pytest.raises(InputError) as e:
        st.read_tile(4, 8, 4, 8)
    msg = str(e.value)
    assert "bad.zarr" in msg and "light 3" in msg and "y 6, x 5" in msg and "merge it again" in msg


def _prepared(obs, var):
    """y, w planar (P, 3, L) as the fit's preparation writes them (no error floor), and the light set."""
    ls = fitlights.FitLights.build(LD, np.tile([0.0, 0.0, 1.0], (len(LD), 1)), np.ones(len(LD), bool), "beckmann")

    def planar(a):
        return np.ascontiguousarray(a[ls.use_idx].reshape(len(ls.use_idx), -1, 3).transpose(1, 2, 0)).astype(
            np.float32)
    return planar(obs), 1.0 / planar(var), ls


def test_noise_scale_recovers_a_variance_off_by_a_constant():
    """Texels of 1, 2 and 3 lobes with their true variance scaled by 0.1, 1 and 10: the estimate
    is the inverse of that factor times 0.6-2.5 (sampling error and, upwards, its bias where
    lobes cover the lights, docs/fit.md "Noise level"), so within noise.BAND where the
    variance is right (kept as given) and outside it where it is 10x off (recalibrated)."""
    rng = np.random.default_rng(5)
    p = om.parameters((4, 6), rng)
    obs, var, _ = om.render(p, LD, rng=rng)
    for factor in (0.1, 1.0, 10.0):
        y, w, ls = _prepared(obs, var * factor)
        s2, n = noise.scale_tile(y, w, np.ones(len(y), bool), ls.l, 0.0)
        assert np.all(n >= noise.MIN_VALUES)
        ratio = s2 * factor
        assert np.all(ratio > 0.6) and np.all(ratio < 2.5), (factor, ratio)
        if factor == 1.0:
            assert not noise.needs_scale(s2, False).any()
        else:
            assert noise.needs_scale(s2, False).all()


def test_noise_level_without_variance_is_the_scatter_of_the_data():
    """Unit variance: s^2 is the noise variance in reflectance units. Homoscedastic noise of
    sd 3e-3 on texels whose signal is not the model (shadowing, sheen): s within -20 % / +40 %
    (~190 values per texel; upwards, the signal the local quadratic does not follow)."""
    rng = np.random.default_rng(6)
    p = om.parameters((3, 6), rng)
    R = om.reflectance(p, LD)
    obs = (R + rng.normal(0.0, 3e-3, R.shape)).astype(np.float32)
    y, w, ls = _prepared(obs, np.ones_like(obs))
    s2, _ = noise.scale_tile(y, w, np.ones(len(y), bool), ls.l, 0.0)
    r = np.sqrt(s2) / 3e-3
    assert np.all(r > 0.8) and np.all(r < 1.4) and 0.9 < np.median(r) < 1.25, r
    # noise-free data: finite, floored, and at most the local quadratic's misfit of the signal (sd 1e-3)
    y0, w0, _ = _prepared(R.astype(np.float32), np.ones_like(obs))
    s0, _ = noise.scale_tile(y0, w0, np.ones(len(y), bool), ls.l, 0.0)
    assert np.all(np.isfinite(s0)) and np.all(s0 >= noise.S2_MIN) and np.all(s0 < 1e-6)


def test_apply_scale_is_the_weight_of_the_scaled_variance():
    w = np.array([[[1 / (1e-4 + 4e-6), 0.0, 1 / (2e-5 + 4e-6)]] * 3], np.float32)
    noise.apply_scale(w, np.array([0]), np.array([10.0]), 4e-6, 4e-6)
    np.testing.assert_allclose(w[0, 0], [1 / (1e-3 + 4e-6), 0.0, 1 / (2e-4 + 4e-6)], rtol=1e-5)


def test_a_fit_with_a_right_variance_is_unchanged_by_the_estimate():
    """Where the variance is right the weights are not touched: the same fit bit for bit."""
    rng = np.random.default_rng(7)
    p = om.parameters((2, 3), rng)
    obs, var, _ = om.render(p, LD, rng=rng, off_model=False)
    a = fit(from_arrays(obs, LD, variance=var), quiet=True, lobes=1)
    b = fit(from_arrays(obs, LD, variance=var), quiet=True, lobes=1, noise="given")
    assert a.metadata["summary"]["noise"]["recalibrated_fraction"] == 0.0
    for k in ("rho_d", "rho_s", "normal", "sigma_x", "sigma_y"):
        assert np.array_equal(getattr(a, k), getattr(b, k))


def test_fit_refuses_an_unknown_noise_mode():
    obs = np.full((20, 2, 2, 3), 0.2, np.float32)
    with pytest.raises(InputError, match="noise"):
        fit(from_arrays(obs, LD[:20]), noise="guess", quiet=True)


def test_calibrate_tile_judges_a_given_variance_by_the_tile_and_arrays_per_texel():
    rng = np.random.default_rng(8)
    p = om.parameters((6, 8), rng)
    obs, var, _ = om.render(p, LD, rng=rng)
    f2 = 4e-6
    for factor, changed in ((1.0, False), (0.1, True), (10.0, True)):
        y, _, ls = _prepared(obs, var)
        w = (1.0 / (var * factor + f2))
        w = np.ascontiguousarray(w[ls.use_idx].reshape(len(ls.use_idx), -1, 3).transpose(1, 2, 0)).astype(np.float32)
        w0 = w.copy()
        s = noise.calibrate_tile(y, w, np.ones(len(y), bool), ls.l, f2, f2, False)
        assert len(set(s.tolist())) == 1                      # one scale for the tile
        if not changed:
            assert s[0] == 1.0 and np.array_equal(w, w0)
        else:
            assert 0.6 < s[0] * factor < 2.5
            # the recalibrated weights are those of the rescaled variance
            v = var[ls.use_idx].reshape(len(ls.use_idx), -1, 3).transpose(1, 2, 0) * factor
            np.testing.assert_allclose(w, 1.0 / (s[0] * v + f2), rtol=1e-3)
    y, w, ls = _prepared(obs, np.ones_like(obs))
    active = np.ones(len(y), bool)
    active[3] = False
    s = noise.calibrate_tile(y, w, active, ls.l, 0.0, f2, True)
    assert np.isnan(s[3]) and len(set(s[active].tolist())) > 1   # per texel
    np.testing.assert_allclose(w[0], 1.0 / (s[0] + f2), rtol=1e-6)
