"""takigi.fit.fitlights: one fit's per-light constants, built once and shared by its tiles."""

import numpy as np
import pytest

from takigi.fit import extra_lobes, fitlights
from takigi.fit.init import init_light_constants, light_solid_angles
from takigi.fit.synthetic import ogm_light_dirs

LD = ogm_light_dirs(theta_step=10.0, phi_step=20.0)
VD = np.tile([0.0, 0.0, 1.0], (len(LD), 1))


def test_constants_are_those_of_the_fitted_lights():
    use = np.arange(len(LD)) % 5 != 4
    ls = fitlights.FitLights.build(LD, VD, use, "beckmann")
    h = (LD + VD) / np.linalg.norm(LD + VD, axis=1, keepdims=True)
    # the OGM order (theta-major) is already the fit's (falling z)
    np.testing.assert_array_equal(ls.use_idx, np.flatnonzero(use))
    np.testing.assert_array_equal(ls.hold_idx, np.flatnonzero(~use))
    np.testing.assert_allclose(ls.h, h[use], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ls.h_hold, h[~use], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(ls.l, LD[use])
    np.testing.assert_array_equal(ls.omega, light_solid_angles(LD[use]))
    assert ls.const_view
    assert ls.log_sigma_floor == pytest.approx(np.log(extra_lobes.sigma_floor(h[use])), rel=1e-15)
    for a, b in zip(ls.init, init_light_constants(LD[use], VD[use], ls.omega, "beckmann")):
        np.testing.assert_array_equal(a, b)


def test_fitted_lights_are_ordered_by_falling_z_ties_in_capture_order():
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(LD))
    ld = LD[perm]
    use = np.arange(len(LD)) % 7 != 0
    ls = fitlights.FitLights.build(ld, VD, use, "beckmann")
    assert sorted(ls.use_idx) == list(np.flatnonzero(use))
    z = ld[ls.use_idx, 2]
    assert np.all(np.diff(z) <= 0)
    for zz in np.unique(z):          # equal z (a ring of the protocol): capture order
        same = ls.use_idx[z == zz]
        assert np.all(np.diff(same) > 0)
    np.testing.assert_array_equal(ls.l, ld[ls.use_idx])
    np.testing.assert_array_equal(ls.hold_idx, np.flatnonzero(~use))


def test_arrays_are_read_only():
    ls = fitlights.FitLights.build(LD, VD, np.ones(len(LD), bool), "beckmann")
    for a in (ls.l, ls.h, ls.omega, *ls.init):
        with pytest.raises(ValueError):
            a[0] = 0.0


def test_a_moving_camera_is_not_a_fixed_view():
    vd = VD.copy()
    vd[0] = [0.0, np.sin(0.1), np.cos(0.1)]
    assert not fitlights.FitLights.build(LD, vd, np.ones(len(LD), bool), "beckmann").const_view


def test_cached_builds_once_per_key_mask_and_model():
    fitlights._CACHE.clear()
    use = np.ones(len(LD), bool)
    a = fitlights.cached("k", LD, VD, use, "beckmann")
    assert fitlights.cached("k", LD, VD, use.copy(), "beckmann") is a
    hold = use.copy()
    hold[3] = False
    assert fitlights.cached("k", LD, VD, hold, "beckmann") is not a
    other = fitlights.cached("k", LD, VD, use, "paper")
    assert other is not a
    # the half-vector conversion differs between the models (init step 2)
    assert not np.array_equal(other.init[4], a.init[4])
