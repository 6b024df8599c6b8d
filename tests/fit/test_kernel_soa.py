"""The fit's fast structure-of-arrays path (takigi.fit.kernel.lm_tile) against its reference
(lm_tile_reference on the models' basis_lights): the vectorisable exp, the SoA basis rows,
the colour solve, the normal equations, and whole fits for both models, both options and a
varying view."""

import numpy as np
import pytest
from numba import njit

from takigi.fit import kernel
from takigi.fit.bundles import Lights, Observations, TexelFits, model_config
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.frames import dir_from_angles_deg, normalize
from takigi.models import beckmann, geometry as geo, get_model

LD = ogm_light_dirs(theta_step=6.0, phi_step=10.0)   # 540 lights


@njit
def _exp_loop(E, out):
    for i in range(E.shape[0]):
        out[i] = geo.exp_neg(E[i])


def test_exp_neg_matches_numpy():
    E = np.concatenate([np.linspace(0.0, geo.EXP_NEG_MAX, 200001), [1e-300, 1e-12, 0.5 * np.log(2.0)]])
    out = np.empty_like(E)
    _exp_loop(E, out)
    np.testing.assert_allclose(out, np.exp(-E), rtol=3e-15, atol=0)
    big = np.array([geo.EXP_NEG_MAX + 1.0, 1e6, -1.0])     # clamped to the documented range
    ob = np.empty(3)
    _exp_loop(big, ob)
    np.testing.assert_allclose(ob, [np.exp(-geo.EXP_NEG_MAX), np.exp(-geo.EXP_NEG_MAX), 1.0], rtol=3e-15)


def _geometry(rng, const_view):
    if const_view:
        vd = np.tile(dir_from_angles_deg(rng.uniform(0, 30), rng.uniform(0, 360)), (len(LD), 1))
    else:
        vd = dir_from_angles_deg(rng.uniform(0, 50, len(LD)), rng.uniform(0, 360, len(LD)))
    return vd, normalize(LD + vd)


CASES = [("paper", 0.0, 0.0), ("beckmann", 1.0, 0.0), ("beckmann", 1.0, 1.0), ("beckmann", 0.0, 0.0),
         ("beckmann", 0.0, 1.0)]


@pytest.mark.parametrize("name,opt_g,opt_f", CASES)
@pytest.mark.parametrize("const_view", [True, False])
def test_spec_rows_match_basis_lights(name, opt_g, opt_f, const_view):
    """A, S and their derivatives == basis_lights' A and B + C (B = (1 - w) S, C = w S)."""
    m = get_model(name)
    rng = np.random.default_rng(21)
    for _ in range(4):
        vd, hd = _geometry(rng, const_view)
        a, b = rng.normal(0, 0.25, 2)
        psi, sx, sy = rng.uniform(0, np.pi), *rng.uniform(0.05, 0.5, 2)
        fr = np.zeros((12, 3))
        geo.frame_grad(a, b, psi, fr)
        gv = np.full(6, -1.0)
        if const_view and name == "beckmann" and opt_g:
            gv[0] = beckmann.g1_dir(*vd[0], fr, sx, sy, gv, 1)
        ref = np.zeros((len(LD), 18))
        m.basis_lights(LD, vd, hd, fr, sx, sy, opt_g, opt_f, kernel.E_SKIP_FIT, gv, ref)
        gs, fw = kernel.light_rows(LD, vd, hd, m.MODEL_ID, opt_f)
        rows = np.zeros((geo.ROWS_GRAD, len(LD)))
        m.spec_rows(gs, fr, sx, sy, opt_g, kernel.E_SKIP_FIT, gv, rows, True)
        vals = np.zeros((geo.ROWS_VALUE, len(LD)))
        m.spec_rows(gs, fr, sx, sy, opt_g, kernel.E_SKIP_FIT, gv, vals, False)
        S = ref[:, 1] + ref[:, 2]
        want = np.stack([ref[:, 0], S, ref[:, 3], ref[:, 4]] + [ref[:, 8 + k] + ref[:, 13 + k] for k in range(5)])
        scale = np.abs(want).max(axis=1, keepdims=True) + 1e-300
        assert np.abs(rows - want).max(axis=1).max() <= 1e-12 * scale.max()
        np.testing.assert_allclose(rows, want, rtol=1e-11, atol=1e-13 * scale.max())
        np.testing.assert_allclose(vals, rows[:2], rtol=1e-13, atol=1e-15 * scale.max())
        np.testing.assert_allclose((1 - fw) * rows[1], ref[:, 1], rtol=1e-11, atol=1e-13 * scale.max())
        np.testing.assert_allclose(fw * rows[1], ref[:, 2], rtol=1e-11, atol=1e-13 * scale.max())
        assert (rows[1] > 0).mean() > 0.1          # the lobe is actually exercised


@pytest.mark.parametrize("name,opt_g,opt_f", CASES)
def test_colour_and_normal_equations_match_reference(name, opt_g, opt_f):
    m = get_model(name)
    rng = np.random.default_rng(22)
    vd, hd = _geometry(rng, True)
    L = len(LD)
    theta = np.array([0.1, -0.05, 0.6, np.log(0.2), np.log(0.1)])
    y = rng.uniform(0, 1, (L, 3))
    w = rng.uniform(0.5, 2, (L, 3))
    w[::7, 1] = 0.0
    y[::7, 1] = 0.0
    basis = np.empty((L, 18))
    fr = np.empty((12, 3))
    lights, config = Lights(LD, vd, hd), model_config(m.MODEL_ID, opt_g, opt_f, True)
    kernel._basis(lights, config, theta, fr, np.empty(32), basis)
    rho, gram, free = np.empty(6), np.empty((3, 3)), np.empty((3, 2))
    cost = kernel._solve_colour(y, w, basis, rho, gram, free)
    gs, fw = kernel.light_rows(LD, vd, hd, m.MODEL_ID, opt_f)
    rows = np.empty((geo.ROWS_GRAD, L))
    kernel._rows_at(config, gs, theta, fr, np.empty(6), rows, True)
    sums = np.empty((3, 6))
    ys, ws = (np.ascontiguousarray(a.T) for a in (y, w))
    kernel._colour_sums(ys, ws, fw, rows, sums)
    rho2, gram2, free2 = np.empty(6), np.empty((3, 3)), np.empty((3, 2))
    cost2 = kernel._colour_from_sums(sums, rho2, gram2, free2)
    assert cost2 == pytest.approx(cost, rel=1e-12)
    np.testing.assert_allclose(rho2, rho, rtol=1e-10, atol=1e-14)
    np.testing.assert_array_equal(free2, free)
    # normal equations at a colour with every parameter free, and at the NNLS colour
    for r, f in ((np.array([0.3, 0.2, 0.1, 0.5, 0.4, 0.3]), np.ones((3, 2))), (rho, free)):
        JtJ, Jtr = np.empty((5, 5)), np.empty(5)
        kernel._normal_equations(y, w, basis, r, gram, f, JtJ, Jtr)
        ne = kernel.NormalEquations(np.empty((5, 5)), np.empty(5), np.empty(35), np.empty(42), np.empty((3, 2, 5)))
        kernel._normal_equations_rows(ws, ys, fw, rows, kernel.Colour(r, gram, f), r, 1.0, ne)
        J2, r2 = ne.JtJ, ne.Jtr
        np.testing.assert_allclose(J2, JtJ, rtol=1e-9, atol=1e-11 * np.abs(JtJ).max())
        np.testing.assert_allclose(r2, Jtr, rtol=1e-9, atol=1e-11 * np.abs(Jtr).max())


def _lm_tile_runner(name, opt_g, opt_f, const_view, seed=23):
    """A 4 x 4 tile of synthetic texels and a function running one of the single-lobe LMs on
    it from a given start: run(fn, theta) -> (cost, rho, diag, status, iters, theta end)."""
    from takigi.fit import core
    from takigi.fit.init import initialise_fast, light_solid_angles
    rng = np.random.default_rng(seed)
    gt = random_parameters((4, 4), rng, kind="gold" if name == "paper" else "mixed")
    opts = {} if name == "paper" else {"shadowing": bool(opt_g), "fresnel": bool(opt_f)}
    cap = render(gt, LD, view_dir=(0.0, 0.0, 1.0), model=name, rng=rng, **opts)
    obs, var = cap.read_tile(0, 4, 0, 4)
    P = 16
    o = np.moveaxis(obs, 0, 2).reshape(P, len(LD), 3)
    y, w, _, _ = core.prepare_weights(o, np.moveaxis(var, 0, 2).reshape(P, len(LD), 3))
    vd = np.asarray(cap.view_dirs, dtype=np.float64)
    if not const_view:   # a camera that moves slightly per light (the same data, another geometry)
        vd = normalize(vd + rng.normal(0, 0.02, vd.shape))
    hd = normalize(LD + vd)
    yp, wp = core.to_planar(y), core.to_planar(w)          # lm_tile's layout; the reference takes (P, L, 3)
    th0, _ = initialise_fast(yp, np.all(w > 0, axis=2), LD, vd, light_solid_angles(LD), name)

    def run(fn, start, max_iter=100):
        # lm_tile in float64 throughout (mixed=False): the mixed-precision path, which the first
        # case would otherwise take, has its own tests (test_kernel_mixed.py)
        fits = TexelFits.zeros(P, start.copy())
        ref = fn is kernel.lm_tile_reference
        fn(Observations(*((y, w) if ref else (yp, wp))), Lights(LD, vd, hd),
           model_config(get_model(name).MODEL_ID, opt_g, opt_f, const_view), max_iter, np.ones(P, bool), fits,
           *(() if ref else (False,)))
        return fits.cost, fits.rho, fits.diag, fits.status, fits.iterations, fits.theta

    return th0, run


def chaotic_texels(run, th0, c0, draws=8, rel=1e-10, seed=99):
    """Texels whose reference LM ends somewhere else when its start moves by rounding: from
    `draws` starts within `rel` of th0 it stops at a cost more than 1e-6 (its stopping rule's
    reach) away from c0. There the end point is a property of the compile, not of the maths:
    a start a few ulps away, or one sum added in another order, walks elsewhere through a
    flat, curved valley (measured: 17 of the 2,080 texels of seeds 0-25 of the cases below,
    ends from the true minimum to 400x it, for both LMs alike; docs/fit.md, "Vector width")."""
    prng = np.random.default_rng(seed)
    ends = np.array([run(kernel.lm_tile_reference, th0 * (1 + prng.normal(0, rel, th0.shape)))[0]
                     for _ in range(draws)])
    return np.any(np.abs(ends / c0 - 1) > 1e-6, axis=0)


@pytest.mark.parametrize("name,opt_g,opt_f,const_view", [("beckmann", 1.0, 0.0, True), ("beckmann", 1.0, 0.0, False),
                                                         ("beckmann", 0.0, 1.0, True), ("paper", 0.0, 0.0, True),
                                                         ("paper", 0.0, 0.0, False)])
def test_lm_tile_matches_reference(name, opt_g, opt_f, const_view):
    """Whole fits: the fast path reaches the reference's cost (it may stop one step
    earlier or later on the stopping rule, so costs agree to ~1e-6, not bit for bit), on
    every texel whose end the maths determines; and wherever the fast path says it has
    converged, the reference started there finds nothing lower (no early stop)."""
    th0, run = _lm_tile_runner(name, opt_g, opt_f, const_view)
    c0, _, d0, s0, _, _ = run(kernel.lm_tile_reference, th0)
    c1, _, d1, s1, _, th1 = run(kernel.lm_tile, th0)
    assert np.median(np.abs(c1 / c0 - 1)) < 1e-7
    chaotic = chaotic_texels(run, th0, c0)
    assert chaotic.mean() <= 0.25, "most texels' ends must be determined by their start"
    worse = ~chaotic & ~(c1 <= c0 * (1 + 1e-4))
    assert not worse.any(), f"texels {np.flatnonzero(worse)}: fast {c1[worse]} above reference {c0[worse]}"
    cr, _, _, _, _, _ = run(kernel.lm_tile_reference, th1)
    early = (s1 == kernel.STATUS_CONVERGED) & ~(cr >= c1 * (1 - 1e-4))
    assert not early.any(), f"texels {np.flatnonzero(early)}: the reference lowers the fast path's end {c1[early]} to {cr[early]}"
    assert np.mean(s1 == kernel.STATUS_CONVERGED) >= np.mean(s0 == kernel.STATUS_CONVERGED) - 0.07
    np.testing.assert_allclose(d1[:, 1], d0[:, 1], rtol=1e-6)   # sum y^2 (the reference squares in float32)
    same = np.abs(c1 / c0 - 1) < 1e-7           # texels where both stopped at the same point
    assert same.mean() >= 0.75
    np.testing.assert_allclose(d1[same, 0], d0[same, 0], rtol=2e-3)   # unweighted: more sensitive to the stop
    # and the fast path's first colour solve (max_iter 0) equals the reference's
    (z0, r0, *_), (z1, r1, *_) = (run(fn, th0, max_iter=0) for fn in (kernel.lm_tile_reference, kernel.lm_tile))
    np.testing.assert_allclose(z1, z0, rtol=1e-11)
    np.testing.assert_allclose(r1, r0, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name,opt_g,opt_f", CASES)
def test_full_model_jacobian_matches_basis_and_differences(name, opt_g, opt_f):
    """The 11-parameter R and Jacobian (scipy's baseline) == the reference basis, and J ==
    central differences of R; model_values == R."""
    m = get_model(name)
    rng = np.random.default_rng(24)
    vd, hd = _geometry(rng, True)
    L = len(LD)
    q = np.array([0.1, -0.05, 0.6, np.log(0.2), np.log(0.1), 0.3, 0.2, 0.1, 0.5, 0.4, 0.3])
    R, J = np.empty((L, 3)), np.empty((L, 3, 11))
    lights, config = Lights(LD, vd, hd), model_config(m.MODEL_ID, opt_g, opt_f, True)
    kernel.full_model_jacobian(lights, config, q, R, J)
    basis = np.empty((L, 18))
    kernel._basis(lights, config, q[:5], np.empty((12, 3)), np.empty(32), basis)
    Rref = q[5:8] * basis[:, :1] + q[8:11] * basis[:, 1:2] + basis[:, 2:3]
    np.testing.assert_allclose(R, Rref, rtol=1e-11, atol=1e-14)
    R2 = np.empty((L, 3))
    kernel.model_values(lights, config, q, R2)
    np.testing.assert_allclose(R2, R, rtol=1e-12, atol=1e-15)
    Rp, Rm, Jd = np.empty((L, 3)), np.empty((L, 3)), np.empty((L, 3, 11))
    for k in range(11):
        e = np.zeros(11)
        e[k] = 1e-6
        kernel.full_model_jacobian(lights, config, q + e, Rp, Jd)
        kernel.full_model_jacobian(lights, config, q - e, Rm, Jd)
        num = (Rp - Rm) / 2e-6
        # the E > E_SKIP_FIT cut and the G1 branch at a = 1.6 make R non-smooth at a few lights
        ok = np.abs(num - J[:, :, k]) <= 1e-5 * (np.abs(J[:, :, k]) + np.abs(R).max())
        assert ok.mean() > 0.995, (k, ok.mean())
