"""The LM's second start (init.ALT_NOISE, kernel.lm_tile's theta_alt): broad lobes whose
residual peak does not stand out of the photometric-stereo scatter start from their moments
where those fit better than the flat default."""

import numpy as np
import pytest

from takigi.fit import core, kernel
from takigi.fit.bundles import Lights, Observations, TexelFits, model_config
from takigi.fit.init import initialise_fast, light_solid_angles
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.frames import normalize

LD = ogm_light_dirs(theta_step=6.0, phi_step=10.0)   # 540 lights


def _broad_tile(seed=3, S=8):
    rng = np.random.default_rng(seed)
    gt = random_parameters((S, S), rng)
    gt["sigma_x"] = rng.uniform(0.3, 0.45, (S, S))               # broad: absorbed into the albedo
    gt["sigma_y"] = gt["sigma_x"] / rng.uniform(1.2, 1.8, (S, S))
    cap = render(gt, LD, rng=rng)
    y, w, valid, _ = core.prepare_tile(*cap.read_tile(0, S, 0, S))
    vd = np.asarray(cap.view_dirs, np.float64)
    return y, w, valid, vd, normalize(LD + vd)


def _lm(y, w, vd, hd, th, max_iter=100, alt=None, active=None, mixed=True):
    """lm_tile from th (and the second starts alt); returns (final theta, outputs, took)."""
    P = y.shape[0]
    fits = TexelFits.zeros(P, th.copy())
    took = np.ones(P, bool)
    kernel.lm_tile(Observations(y, w), Lights(LD, vd, hd), model_config(1, 1.0, 0.0, True), max_iter,
                   np.ones(P, bool) if active is None else active, fits, mixed, None, alt, took)
    return fits.theta, fits[1:], took


@pytest.mark.parametrize("mixed", [True, False])
def test_the_lm_takes_the_cheaper_start_and_saves_steps(mixed):
    y, w, valid, vd, hd = _broad_tile()
    th, has, alt = initialise_fast(y, valid, LD, vd, light_solid_angles(LD), "beckmann", alt=True)
    second = np.all(np.isfinite(alt), axis=1)
    assert second.sum() >= 5 and not (second & has).any()
    # 0 iterations: the choice of start and the colour solve there
    picked, (_, c_pick, *_), took = _lm(y, w, vd, hd, th, 0, alt, mixed=mixed)
    assert took.any() and not took[~second].any()
    np.testing.assert_array_equal(picked[took], alt[took])      # in the LM's box already
    # the choice is the lower cost at the start (each start's cost from a call without a second
    # start: another compiled specialisation; one compiled in this process and one loaded from
    # numba's cache can differ at the float32 rows' rounding, ~4e-7 of the cost: docs/fit.md)
    c_def = _lm(y, w, vd, hd, th, 0, mixed=mixed)[1][1]
    c_alt = _lm(y, w, vd, hd, np.where(second[:, None], alt, th), 0, mixed=mixed)[1][1]
    clear = np.abs(c_alt / c_def - 1) > 2e-6
    np.testing.assert_array_equal(took[clear], (second & (c_alt < c_def))[clear])
    np.testing.assert_allclose(c_pick, np.minimum(c_def, np.where(second, c_alt, np.inf)), rtol=2e-6)
    # from the chosen starts the LM needs fewer steps and ends no higher (both end points'
    # costs in float64: the float64 path's colour solve there, 0 iterations)
    (e_def, o_def, t0), (e_pick, o_pick, t1) = (_lm(y, w, vd, hd, th, mixed=mixed),
                                                _lm(y, w, vd, hd, th, alt=alt, mixed=mixed))
    assert not t0.any()
    np.testing.assert_array_equal(t1, took)
    assert o_pick[2][took].sum() < 0.8 * o_def[2][took].sum()
    rel = _lm(y, w, vd, hd, e_pick, 0, mixed=False)[1][1] / _lm(y, w, vd, hd, e_def, 0, mixed=False)[1][1] - 1
    assert np.median(rel) <= 1e-9 and np.mean(rel <= 1e-6) >= 0.95
    # texels without a second start run as without theta_alt (up to the rounding of another
    # compiled specialisation, above)
    np.testing.assert_allclose(o_pick[1][~second], o_def[1][~second], rtol=2e-6)


def test_texels_without_a_second_start_are_left_alone():
    y, w, valid, vd, hd = _broad_tile(seed=4, S=4)
    P = y.shape[0]
    th = np.tile([0.0, 0.0, 0.0, np.log(0.3), np.log(0.3)], (P, 1))
    alt = np.full((P, 5), np.nan)
    alt[1] = [0.1, 0.0, 0.5, np.log(0.3), np.log(0.2)]
    alt[2] = [0.1, 0.0, np.nan, np.log(0.3), np.log(0.2)]    # one NaN: no second start
    active = np.ones(P, bool)
    active[1] = False                       # inactive: untouched even with a second start
    out, _, took = _lm(y, w, vd, hd, th, 0, alt, active)
    np.testing.assert_array_equal(out, th)
    assert not took.any()
