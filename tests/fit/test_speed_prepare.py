"""The tile preparation (core._prepare_tile_rows) against its numpy reference
(core.prepare_tile_reference), and the vectorised light solid angles against a numpy
kernel density."""

import numpy as np
import pytest

from takigi.fit import core
from takigi.fit.bundles import PreparedTile
from takigi.fit.init import light_solid_angles
from takigi.fit.synthetic import ogm_light_dirs


def _run_both(obs, var, ui, hi, aligned=False):
    """The compiled preparation (aligned: y, w on 64-byte lines, as fit_tile's buffers, so
    that it streams its stores where L % 16 == 0) against the reference, element for element."""
    P = obs.shape[1] * obs.shape[2]
    shape = (P, 3, len(ui))
    if aligned:
        y, wt = core.aligned_empty(shape, np.float32), core.aligned_empty(shape, np.float32)
        y[...] = wt[...] = -7.0
        assert y.ctypes.data % 64 == 0 and wt.ctypes.data % 64 == 0
    else:
        y = np.full(shape, -7.0, np.float32)
        wt = np.full_like(y, -7.0)
    yh = np.full((P, len(hi), 3), -7.0, np.float32)
    wh, f1, s1 = np.full_like(yh, -7.0), np.zeros(P, np.uint16), np.full((P, 5), -7.0)
    valid = np.zeros((P, len(ui)), bool)
    out = PreparedTile(y, wt, yh, wh, valid, f1, s1)
    streamed = core._prepare_tile_rows(obs, var, ui, hi, core._is_unweighted(var), out, core.ERROR_FLOOR ** 2)
    assert streamed == (aligned and len(ui) % 16 == 0)
    y0, w0, yh0, wh0, f0, s0 = core.prepare_tile_reference(obs, var, ui, hi, core.ERROR_FLOOR ** 2)
    y0, w0 = core.to_planar(y0), core.to_planar(w0)
    for a, b in ((y0, y), (w0, wt), (yh0, yh), (wh0, wh), (f0, f1)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(s0[:, :2], s1[:, :2])          # counts
    np.testing.assert_allclose(s0[:, 2:], s1[:, 2:], rtol=1e-12)  # sums (blocked order)
    np.testing.assert_array_equal(valid, np.all(w0 > 0, axis=1))
    return f1, s1


def _tile(rng, L, h, w, mean):
    obs = rng.normal(mean, 0.3, (L, h, w, 3)).astype(np.float32)
    var = rng.uniform(1e-4, 1e-2, (L, h, w, 3)).astype(np.float32)
    return obs, var


@pytest.mark.parametrize("unit_var", [False, True])
def test_prepare_rows_matches_reference(unit_var):
    rng = np.random.default_rng(9)
    # 128 texels wide: light blocks of PREP_VALUES // 384 = 128 lights, so the 264 fitted
    # lights take 3 blocks (the last partial); mean 0.3 +- 0.3: most light runs hold a
    # negative value (the elementwise rules)
    L, h, w = 330, 3, 128
    assert core.PREP_VALUES // (3 * w) < 264
    obs, var = _tile(rng, L, h, w, 0.3)
    obs[3, 1, 2, 0] = np.nan
    obs[70, 2, 6, 2] = np.inf
    obs[5, 0, 0, 1] = -1.0
    var[7, 2, 4, 2] = np.inf
    var[90, 1, 1, 0] = 0.0
    var[:, 1, 3] = np.nan                       # a texel with nothing usable
    obs[300, 2, 5, 1] = np.nan                  # a fitted light of the last block
    obs[4, 2, 6, 0] = -1.0                      # a held-out light
    if unit_var:
        var = np.where(np.isfinite(var), 1.0, var).astype(np.float32)
    use = np.arange(L) % 5 != 4
    f1, s1 = _run_both(obs, var, np.flatnonzero(use), np.flatnonzero(~use))
    assert f1[0] & core.FLAG_NEGATIVE and (f1 & core.FLAG_NAN).any() and s1[w + 3, 0] == 0
    assert f1[2 * w + 5] & core.FLAG_NAN and f1[2 * w + 6] & core.FLAG_NEGATIVE


@pytest.mark.parametrize("unit_var", [False, True])
def test_prepare_rows_plain_runs_match_reference(unit_var):
    # bright tile: nearly every light's run is "plain" (all usable, no negative value), the
    # fast path of _prep_block; a few runs broken by NaN / inf / zero variance / negatives,
    # on a non-contiguous tile (a window of a wider array, as ArrayObservations.read_tile gives)
    rng = np.random.default_rng(11)
    L, h, w = 200, 4, 40
    obs, var = _tile(rng, L, h, w + 3, 2.0)
    obs, var = obs[:, :, 1:w + 1], var[:, :, 1:w + 1]
    assert not obs.flags.c_contiguous
    assert (obs >= 0).reshape(L, h, -1).all(axis=2).mean() > 0.9
    obs[10, 0, 3, 1] = np.nan
    obs[11, 1, 5, 0] = -0.5                      # usable: -0.5 > -5 sigma
    obs[12, 2, 7, 2] = -5.0                      # excluded: < -5 sigma
    var[13, 3, 9, 0] = 0.0
    var[14, 0, 11, 1] = np.inf
    obs[15, 1, 13, 2] = -0.0                     # usable, kept as -0.0
    var[16, 2, 15, 0] = 1e-40                    # subnormal variance: usable (1 / var > FLT_MAX)
    var[17, 3, 17, 1] = 3e38                     # huge variance: usable (1 / var subnormal)
    if unit_var:
        var = np.where(np.isfinite(var), 1.0, var).astype(np.float32)
    use = np.arange(L) % 7 != 3
    f1, s1 = _run_both(obs, var, np.flatnonzero(use), np.flatnonzero(~use))
    assert f1[0 * w + 3] & core.FLAG_NAN and f1[2 * w + 7] & core.FLAG_NEGATIVE
    assert (f1 == 0).mean() > 0.9
    # any other layout (here Fortran order: the channel axis not contiguous) is copied first
    f2, s2 = _run_both(np.asfortranarray(obs), np.asfortranarray(var), np.flatnonzero(use), np.flatnonzero(~use))
    np.testing.assert_array_equal(f2, f1)
    np.testing.assert_array_equal(s2, s1)


@pytest.mark.parametrize("unit_var", [False, True])
def test_prepare_rows_streamed_match_reference(unit_var):
    # y, w on 64-byte lines and 432 fitted lights (a multiple of 16): the planar rows are
    # written by 16 x 16 register transposes with streaming stores. 40 texels wide: 120
    # values per light, 7 whole column blocks and 8 values by the element loop; blocks of
    # 400 lights (PREP_VALUES // 120, down to a multiple of 16), the second partial
    rng = np.random.default_rng(13)
    L, h, w = 520, 2, 40
    assert core.PREP_VALUES // (3 * w) // 16 * 16 == 400
    obs, var = _tile(rng, L, h, w, 1.0)
    obs[3, 1, 2, 0] = np.nan
    obs[450, 0, 39, 2] = -5.0                   # the last block, the element loop's values
    var[7, 1, 38, 1] = 0.0
    var[:, 0, 5] = np.nan                        # a texel with nothing usable
    if unit_var:
        var = np.where(np.isfinite(var), 1.0, var).astype(np.float32)
    use = np.sort(rng.choice(L, 432, replace=False))
    hold = np.setdiff1d(np.arange(L), use)
    f1, s1 = _run_both(obs, var, use, hold, aligned=True)
    assert s1[5, 0] == 0 and (f1 != 0).sum() >= 2


def test_transpose16_matches_numpy():
    from numba import njit

    from takigi.fit.transpose import store_fence, transpose16, transpose16_stream

    @njit
    def blocks(a, out, stream):
        n, m = a.shape
        af, of = a.reshape(-1), out.reshape(-1)
        for i in range(0, n, 16):
            for j in range(0, m, 16):
                if stream:
                    transpose16_stream(af, i * m + j, m, of, j * n + i, n)
                else:
                    transpose16(af, i * m + j, m, of, j * n + i, n)
        store_fence()

    rng = np.random.default_rng(3)
    for dtype in (np.float32, np.uint8, np.bool_):
        a = (rng.random((48, 32)) * 200).astype(dtype)
        for stream in (False, True):
            out = core.aligned_empty((32, 48), dtype)
            out[...] = 0
            blocks(a, out, stream)
            np.testing.assert_array_equal(out, a.T)


def test_light_solid_angles_match_numpy_kernel_density():
    ld = ogm_light_dirs(theta_step=6.0, phi_step=10.0)
    bw = 1.5 * np.sqrt(2.0 * np.pi / len(ld))
    inv = 1.0 / (2.0 * bw * bw)
    c = np.clip(ld @ ld.T, -1.0, 1.0)
    ref = 1.0 / (np.exp(-2.0 * (1.0 - c) * inv).sum(axis=1) * inv / np.pi)
    np.testing.assert_allclose(light_solid_angles(ld), ref, rtol=1e-13)
