"""Single-lobe fits narrower than the light set resolves are refitted (extra_lobes.widen_needles)."""

import numpy as np

from takigi.fit.bundles import LMSetup, Observations, TexelFits
from takigi.fit import core, extra_lobes as el, kernel
from takigi.fit.init import initialise_fast, light_solid_angles
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.models import get_model

LD = ogm_light_dirs()                      # full OGM protocol: floor ~0.033


def test_a_needle_lobe_is_refitted_from_its_start_within_the_floor():
    rng = np.random.default_rng(5)
    gt = random_parameters((1, 3), rng)
    gt["sigma_x"][:] = 0.12
    gt["sigma_y"][:] = 0.06
    cap = render(gt, LD, rng=rng)
    obs, var = cap.read_tile(0, 1, 0, 3)
    m = get_model("beckmann")
    vd = np.asarray(cap.view_dirs, np.float64)
    hd = (LD + vd) / np.linalg.norm(LD + vd, axis=1, keepdims=True)
    P, L = 3, len(LD)
    y = np.ascontiguousarray(np.moveaxis(obs, 0, 2).reshape(P, L, 3))
    v = np.moveaxis(var, 0, 2).reshape(P, L, 3)
    y, wt, _, _ = core.prepare_weights(y, v, core.ERROR_FLOOR ** 2)
    valid = np.all(wt > 0, axis=2)
    y, wt = core.to_planar(y), core.to_planar(wt)          # the fit's tile layout
    start, _ = initialise_fast(y, valid, LD, vd, light_solid_angles(LD), "beckmann")
    setup = LMSetup.of(LD, vd, hd, m, 1.0, 0.0, True, 100)
    fits = TexelFits.zeros(P, start.copy())
    obs = Observations(y, wt)
    kernel.lm_tile(obs, setup.lights, setup.config, setup.max_iter, np.ones(P, bool), fits)
    theta, rho, cost = fits.theta, fits.rho, fits.cost
    good_theta, good_cost = theta.copy(), cost.copy()
    # texel 1 as if LM had shrunk its lobe to a needle between the lights
    theta[1, 3:] = np.log(0.006)
    rho[1, 3:] = 30.0
    cost[1] = 0.5 * good_cost[1]
    done = el.widen_needles(obs, setup, np.ones(P, bool), start, fits)
    assert done.tolist() == [1]
    floor = el.sigma_floor(hd)
    assert np.exp(theta[1, 3:]).min() >= min(floor, np.exp(start[1, 3:]).min()) * (1 - 1e-9)
    # back at the well-determined fit: same lobe, same cost to fit precision
    np.testing.assert_allclose(np.exp(theta[1, 3:]), np.exp(good_theta[1, 3:]), rtol=0.02)
    np.testing.assert_allclose(cost[1], good_cost[1], rtol=1e-3)
    np.testing.assert_array_equal(theta[[0, 2]], good_theta[[0, 2]])   # the others untouched
