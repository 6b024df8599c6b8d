"""The K-lobe LM's fast path (extra_lobes.lm_texel_k_soa, what lm_tile_k runs) against its
reference: the colour solve and normal equations from the SoA rows against the AoS forms
(_solve_colour_k, _normal_equations_k) at the same point. Whole fits against a frozen copy
of lm_tile_k before the fast path, on the calls add_lobes makes for a simulated kinran
swatch: `python bench/bench_extra_lobes.py --check --size 10` (most of its time is the
frozen copy's compile, so it is not part of `make test`)."""

import numpy as np
import pytest

from takigi.fit import extra_lobes as el, kernel
from takigi.fit.bundles import Lights, model_config
from takigi.fit.synthetic import ogm_light_dirs
from takigi.models import geometry as geo, get_model

LD_COARSE = ogm_light_dirs(theta_step=6.0, phi_step=10.0)   # 540 lights
THETA3 = np.array([0.05, -0.03, 0.4, np.log(0.12), np.log(0.07),
                   0.35, 0.10, 1.2, np.log(0.09), np.log(0.15),
                   -0.25, 0.20, 2.0, np.log(0.2), np.log(0.1)])
RHO3 = np.array([[0.3, 0.5, 0.4, 0.2], [0.2, 0.4, 0.3, 0.2], [0.1, 0.2, 0.2, 0.1]])


def _dirs(ld):
    vd = np.tile([0.0, 0.0, 1.0], (len(ld), 1))
    hd = ld + vd
    return vd, hd / np.linalg.norm(hd, axis=1, keepdims=True)


@pytest.mark.parametrize("model,opts", [("beckmann", {"shadowing": True, "fresnel": False}),
                                        ("beckmann", {"shadowing": False, "fresnel": True}),
                                        ("paper", {})])
@pytest.mark.parametrize("K", [1, 2, 3])
def test_colour_and_normal_equations_match_the_aos_reference(model, opts, K):
    m = get_model(model)
    ld = LD_COARSE
    vd, hd = _dirs(ld)
    L, n, ng = len(ld), K + 1, 5 * K
    g, f = float(opts.get("shadowing", False)), float(opts.get("fresnel", False))
    th = THETA3[:ng].copy()
    basis = np.empty((K, L, 18))
    lights, config = Lights(ld, vd, hd), model_config(m.MODEL_ID, g, f, True)
    el._bases(lights, config, th, K, np.empty((12, 3)), np.empty(32), basis)
    rng = np.random.default_rng(K)
    # colours with negative components: NNLS clips them, so the free sets are partial
    truth = RHO3[:, :n].copy()
    truth[1, -1] = -0.2
    truth[2, 0] = -0.05
    R = truth[None, :, 0] * basis[0, :, 0, None] + sum(truth[None, :, k + 1] * basis[k, :, 1, None]
                                                       + basis[k, :, 2, None] for k in range(K))
    y = (R + rng.normal(0, 0.01, R.shape)).astype(np.float32)
    w = rng.uniform(0.5, 2.0, y.shape).astype(np.float32)
    w[rng.random(w.shape) < 0.05] = 0.0           # unusable observations
    # the reference in float64 weights (with float32 ones its sqrt(w) is rounded to float32)
    w64 = w.astype(np.float64)
    colour = el.ColourK(np.empty((3, n)), np.empty((3, n, n)), np.empty((3, n)))
    rho, gram, free = colour
    nnls = el.NNLSWork(np.empty((n, n)), np.empty(n), np.empty(n))
    cost = el._solve_colour_k(y, w64, basis, K, colour, nnls)
    # the fast path at the same point
    gs, fw = kernel.light_rows(ld, vd, hd, m.MODEL_ID, f)
    ys, ws, wys = np.empty((3, L)), np.empty((3, L)), np.empty((3, L))
    kernel._load_planar64(np.ascontiguousarray(y.T), np.ascontiguousarray(w.T), ys, ws, wys)
    rows = np.empty((K, geo.ROWS_GRAD, L))
    el._rows_k(config, gs, th, K, np.empty((12, 3)), np.empty(6), rows)
    cols = el.ColumnsK(np.empty((n, L)), np.empty(L))
    colour2 = el.ColourK(np.empty((3, n)), np.empty((3, n, n)), np.empty((3, n)))
    rho2, gram2, free2 = colour2
    cost2 = el._colour_k_soa(ys, ws, fw, rows, K, cols, colour2, el.ColourSumsK(np.empty((3, L)), np.empty((3, n)),
                                                                               np.empty(3)), nnls)
    assert cost2 == pytest.approx(cost, rel=1e-9)
    np.testing.assert_array_equal(free2, free)
    assert 0 < free.sum() < free.size                 # a partial free set is exercised
    np.testing.assert_allclose(rho2, rho, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(gram2, gram, rtol=1e-9, atol=1e-12 * np.abs(gram).max())
    JtJ, Jtr = np.empty((ng, ng)), np.empty(ng)
    jac = el.JacobianK(np.empty((n, ng)), np.empty((ng, 3 * L)), np.empty((n, 3 * L)), np.empty(3 * L))
    Jc, Rv = jac.Jc, jac.Rv
    el._normal_equations_k(y, w64, basis, K, colour, JtJ, Jtr, jac, nnls)
    ne = el.NormalEquationsK(np.empty((ng, ng)), np.empty(ng), np.empty((3 * K, L)),
                             np.empty((1 + K + K * (K + 1) // 2, L)), np.empty((1 + K, L)), np.empty((3, L)),
                             np.ones(L), np.empty((3, n, ng)), np.empty(10))
    el._normal_equations_k_soa(ws, wys, fw, rows, cols, K, colour, ne, nnls)
    JtJ2, Jtr2 = ne.JtJ, ne.Jtr
    np.testing.assert_allclose(JtJ2, JtJ, rtol=1e-7, atol=1e-9 * np.abs(JtJ).max())
    # the gradient cancels between lights: compare on the scale of its terms, sum |J| |r|
    scale = np.abs(Jc) @ np.abs(Rv)
    assert np.all(np.abs(Jtr2 - Jtr) <= 1e-9 * scale), np.abs(Jtr2 - Jtr) / scale
    assert np.all(np.abs(Jtr) > 0)
