"""The cache-friendly tile preparation (core._prepare_tile_rows) against the texel-major
reference (core._prepare_tile, itself held to numpy's prepare_weights in test_fit.py), and
the vectorised light solid angles against a numpy kernel density."""

import numpy as np
import pytest

from takigi.fit import core
from takigi.fit.init import light_solid_angles
from takigi.fit.synthetic import ogm_light_dirs


@pytest.mark.parametrize("unit_var", [False, True])
def test_prepare_rows_matches_reference(unit_var):
    rng = np.random.default_rng(9)
    # fitted lights over 3 PREP_LIGHTS blocks (the last partial), 5 rows: a partial PREP_ROWS group
    L, h, w = 330, 5, 7
    obs = rng.normal(0.3, 0.3, (L, h, w, 3)).astype(np.float32)
    var = rng.uniform(1e-4, 1e-2, (L, h, w, 3)).astype(np.float32)
    obs[3, 1, 2, 0] = np.nan
    obs[70, 2, 6, 2] = np.inf
    obs[5, 0, 0, 1] = -1.0
    var[7, 2, 4, 2] = np.inf
    var[90, 3, 1, 0] = 0.0
    var[:, 3, 3] = np.nan                       # a texel with nothing usable
    obs[300, 4, 5, 1] = np.nan                  # in the partial row group, a fitted light of the last block
    obs[4, 4, 6, 0] = -1.0                      # a held-out light
    if unit_var:
        var = np.where(np.isfinite(var), 1.0, var).astype(np.float32)
    use = np.arange(L) % 5 != 4
    ui, hi = np.flatnonzero(use), np.flatnonzero(~use)
    P = h * w
    out = []
    for fn in (core._prepare_tile, core._prepare_tile_rows):
        y = np.full((P, len(ui), 3), -7.0, np.float32)
        wt, yh = np.full_like(y, -7.0), np.full((P, len(hi), 3), -7.0, np.float32)
        wh, fl, st = np.full_like(yh, -7.0), np.zeros(P, np.uint16), np.full((P, 5), -7.0)
        args = [obs, var, ui, hi, core._is_unweighted(var), y, wt, yh, wh, fl, st]
        if fn is core._prepare_tile_rows:
            valid = np.zeros((P, len(ui)), bool)
            args.append(valid)
        fn(*args)
        out.append((y, wt, yh, wh, fl, st))
    (y0, w0, yh0, wh0, f0, s0), (y1, w1, yh1, wh1, f1, s1) = out
    for a, b in ((y0, y1), (w0, w1), (yh0, yh1), (wh0, wh1), (f0, f1)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(s0[:, :2], s1[:, :2])          # counts
    np.testing.assert_allclose(s0[:, 2:], s1[:, 2:], rtol=1e-12)  # sums (blocked order)
    np.testing.assert_array_equal(valid, np.all(w0 > 0, axis=2))
    assert f1[0] & core.FLAG_NEGATIVE and (f1 & core.FLAG_NAN).any() and s1[3 * w + 3, 0] == 0
    assert f1[4 * w + 5] & core.FLAG_NAN and f1[4 * w + 6] & core.FLAG_NEGATIVE


def test_light_solid_angles_match_numpy_kernel_density():
    ld = ogm_light_dirs(theta_step=6.0, phi_step=10.0)
    bw = 1.5 * np.sqrt(2.0 * np.pi / len(ld))
    inv = 1.0 / (2.0 * bw * bw)
    c = np.clip(ld @ ld.T, -1.0, 1.0)
    ref = 1.0 / (np.exp(-2.0 * (1.0 - c) * inv).sum(axis=1) * inv / np.pi)
    np.testing.assert_allclose(light_solid_angles(ld), ref, rtol=1e-13)
