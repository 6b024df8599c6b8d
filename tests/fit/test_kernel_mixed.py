"""The fit's mixed-precision LM (kernel.lm_texel_mixed: float32 steps, float64 cost) against
the float64 fast path (lm_tile(..., mixed=False)) and its pieces against theirs: the float32
exp, the float32 rows, the float32 normal equations."""

import numpy as np
import pytest
from numba import njit

from takigi.fit import core, kernel
from takigi.fit.bundles import Lights, Observations, TexelFits, model_config
from takigi.fit.init import initialise_fast, light_solid_angles
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.frames import dir_from_angles_deg, normalize
from takigi.models import beckmann, geometry as geo

LD = ogm_light_dirs(theta_step=6.0, phi_step=10.0)   # 540 lights


@njit
def _exp32_loop(E, out):
    for i in range(E.shape[0]):
        out[i] = geo.exp_neg32(E[i])


def test_exp_neg32_matches_numpy():
    E = np.concatenate([np.linspace(0.0, geo.EXP_NEG_MAX, 200001), [1e-30, 0.5 * np.log(2.0)]]).astype(np.float32)
    out = np.empty_like(E)
    _exp32_loop(E, out)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, np.exp(-E.astype(np.float64)), rtol=3e-7, atol=0)
    big = np.array([geo.EXP_NEG_MAX + 1.0, 1e6, -1.0], np.float32)   # clamped to the documented range
    ob = np.empty_like(big)
    _exp32_loop(big, ob)
    np.testing.assert_allclose(ob, [np.exp(-geo.EXP_NEG_MAX)] * 2 + [1.0], rtol=3e-7)


def _rows_pair(rng, view):
    vd = np.tile(view, (len(LD), 1))
    hd = normalize(LD + vd)
    gs = geo.light_soa(LD, vd, hd)
    a, b = rng.normal(0, 0.25, 2)
    psi, sx, sy = rng.uniform(0, np.pi), *rng.uniform(0.05, 0.5, 2)
    fr = np.zeros((12, 3))
    geo.frame_grad(a, b, psi, fr)
    gv = np.empty(6)
    gv[0] = beckmann.g1_dir(vd[0, 0], vd[0, 1], vd[0, 2], fr, sx, sy, gv, 1)
    r64 = np.zeros((geo.ROWS_GRAD, len(LD)))
    r32 = np.zeros((geo.ROWS_GRAD, len(LD)), np.float32)
    beckmann._rows_fixed_view(gs, fr, sx, sy, kernel.E_SKIP_FIT, gv, r64, True)
    beckmann.rows_fixed_view_f32(gs.astype(np.float32), fr, sx, sy, kernel.E_SKIP_FIT, gv, r32)
    return gs, r64, r32


def test_rows_f32_match_rows_f64():
    """Every row to float32 rounding: |err| <= 3e-6 of the largest value of its kind
    (A and dA against A's scale, S and dS against S's: a derivative that vanishes, e.g.
    dS/dpsi of a round lobe, is then compared at the scale of S)."""
    rng = np.random.default_rng(31)
    for view in ((0.0, 0.0, 1.0), dir_from_angles_deg(20.0, 40.0)):
        for _ in range(5):
            _, r64, r32 = _rows_pair(rng, view)
            for k, scale in enumerate(_row_scales(r64)):
                np.testing.assert_allclose(r32[k], r64[k], rtol=0, atol=3e-6 * scale, err_msg=f"row {k}")
            # the lights the specular skip turns off are the same (both exactly zero)
            assert np.mean((r32[geo.RW_S] == 0) == (r64[geo.RW_S] == 0)) > 0.995


def _g1_free_case(rng, ld, view, a, b, sx, sy):
    vd = np.tile(view, (len(ld), 1))
    gs = geo.light_soa(ld, vd, normalize(ld + vd))
    fr = np.zeros((12, 3))
    geo.frame_grad(a, b, rng.uniform(0, np.pi), fr)
    gv = np.empty(6)
    gv[0] = beckmann.g1_dir(vd[0, 0], vd[0, 1], vd[0, 2], fr, sx, sy, gv, 1)
    full = np.zeros((geo.ROWS_GRAD, len(ld)), np.float32)
    pre = np.zeros((geo.ROWS_GRAD, len(ld)), np.float32)
    r64 = np.zeros((geo.ROWS_GRAD, len(ld)))
    gs32 = gs.astype(np.float32)
    beckmann.rows_fixed_view_f32(gs32, fr, sx, sy, kernel.E_SKIP_FIT, gv, full)
    beckmann.rows_fixed_view_f32(gs32, fr, sx, sy, kernel.E_SKIP_FIT, gv, pre, kernel.light_zmin(gs))
    beckmann._rows_fixed_view(gs, fr, sx, sy, kernel.E_SKIP_FIT, gv, r64, True)
    return gs, fr, gv, full, pre, r64


def _g1_free_cases(seed):
    """(sx, sy, gs, fr, gv, full, pre, r64, n) of _g1_free_case over tilted normals, extreme
    widths, a tilted camera and a light order that is not by falling z (a shorter prefix,
    never a wrong one); n: the G1-free prefix's length."""
    rng = np.random.default_rng(seed)
    shuffled = LD[rng.permutation(len(LD))]
    for ld in (LD, shuffled):
        for view in ((0.0, 0.0, 1.0), dir_from_angles_deg(20.0, 40.0)):
            for sx, sy in ((0.005, 0.005), (0.05, 0.2), (0.3, 0.1), (2.0, 0.5), *rng.uniform(0.05, 0.5, (4, 2))):
                a, b = rng.normal(0, 0.4, 2)
                gs, fr, gv, full, pre, r64 = _g1_free_case(rng, ld, view, a, b, sx, sy)
                n = beckmann.g1_free_prefix(kernel.light_zmin(gs), fr[0, 2], *beckmann.g1_cut(sx, sy))
                yield sx, sy, gs, fr, gv, full, pre, r64, n


def _row_scales(r64):
    """Each row's comparison scale: A's largest value for A and dA, S's (or the row's own,
    if larger) for S and dS (a derivative that vanishes is compared at the scale of S)."""
    sa = np.abs(r64[:geo.RW_S]).max()
    ss = np.abs(r64[geo.RW_S]).max()
    return [sa if k in (geo.RW_A, geo.RW_DA, geo.RW_DA + 1) else max(ss, np.abs(r64[k]).max())
            for k in range(geo.ROWS_GRAD)]


def test_rows_f32_without_the_smith_term_on_the_leading_lights_match_the_full_loop():
    """The rows with the G1-free prefix (kernel.light_zmin) against the full loop and the
    float64 rows, to float32 rounding (_g1_free_cases)."""
    used = 0
    for sx, sy, gs, fr, gv, full, pre, r64, n in _g1_free_cases(41):
        used += n
        for k, scale in enumerate(_row_scales(r64)):
            np.testing.assert_allclose(pre[k], full[k], rtol=0, atol=3e-6 * scale, err_msg=f"row {k}")
            if min(sx, sy) >= 0.05:      # (the full loop's own float32 accuracy: test_rows_f32_match_rows_f64)
                np.testing.assert_allclose(pre[k], r64[k], rtol=0, atol=3e-6 * scale, err_msg=f"row {k}")
    assert used > 0


def test_rows_f64_without_the_smith_term_on_the_leading_lights_match_the_full_loop():
    """The float64 rows with the G1-free prefix (spec_rows(..., zmin), which the K-lobe LM
    uses) against the full loop, to float64 rounding, over the same cases."""
    used = 0
    for sx, sy, gs, fr, gv, _, _, r64, n in _g1_free_cases(43):
        used += n
        pre = np.zeros_like(r64)
        beckmann.spec_rows(gs, fr, sx, sy, 1.0, kernel.E_SKIP_FIT, gv, pre, True, kernel.light_zmin(gs))
        for k, scale in enumerate(_row_scales(r64)):
            np.testing.assert_allclose(pre[k], r64[k], rtol=0, atol=1e-12 * scale, err_msg=f"row {k}")
    assert used > 0


def test_g1_free_prefix_holds_only_lights_with_g1_one():
    """Every light of the prefix has W07's a = cos / (sigma(phi) sin) above the cut-off 1.6
    (float64, with room to spare for float32 rounding), and the prefix is long where the
    lobe is narrow and the normal upright (most of the OGM lights)."""
    rng = np.random.default_rng(42)
    gs = geo.light_soa(LD, np.tile([0.0, 0.0, 1.0], (len(LD), 1)), LD)
    zmin = kernel.light_zmin(gs)
    for _ in range(300):
        a, b = rng.normal(0, 0.5, 2)
        sx, sy = np.exp(rng.uniform(np.log(0.005), np.log(2.0), 2))
        fr = np.zeros((12, 3))
        geo.frame_grad(a, b, rng.uniform(0, np.pi), fr)
        n = beckmann.g1_free_prefix(zmin, fr[0, 2], *beckmann.g1_cut(sx, sy))
        l = LD[:n]
        cz = l @ fr[0]
        s = np.sqrt(sx ** 2 * (l @ fr[1]) ** 2 + sy ** 2 * (l @ fr[2]) ** 2)
        assert np.all(cz >= beckmann._G1_A_MAX * s * (1 + 1e-5))
    fr = np.zeros((12, 3))
    geo.frame_grad(0.0, 0.0, 0.3, fr)
    assert beckmann.g1_free_prefix(zmin, fr[0, 2], *beckmann.g1_cut(0.1, 0.05)) > 0.7 * len(LD)


def test_normal_equations_f32_match_f64():
    rng = np.random.default_rng(32)
    gs, r64, r32 = _rows_pair(rng, (0.0, 0.0, 1.0))
    L = len(LD)
    y = rng.uniform(0.05, 0.6, (3, L)) * r64[geo.RW_A] + 0.3 * r64[geo.RW_S]
    ws = 1.0 / (0.01 * y + 1e-3) ** 2
    fw = np.zeros(L)
    rho = np.array([0.3, 0.2, 0.1, 0.25, 0.3, 0.35])
    gram, free = np.zeros((3, 3)), np.ones((3, 2))
    sums = np.zeros((3, 6))
    kernel._colour_sums(y, ws, fw, r64, sums)
    kernel._colour_from_sums(sums, rho, gram, free)
    out = []
    for args in ((ws, y, fw, r64, rho, rho, 1.0),
                 (ws.astype(np.float32), y.astype(np.float32), fw.astype(np.float32), r32, rho,
                  rho.astype(np.float32), np.float32(1.0))):
        out.append(_normal_equations(args, gram, free))
    (J64, g64), (J32, g32) = out
    assert np.linalg.norm(J32 - J64) <= 1e-4 * np.linalg.norm(J64)
    assert np.linalg.norm(g32 - g64) <= 1e-4 * np.linalg.norm(g64)
    # Fresnel off as the LM runs it (fw None: the channels' sums in _ne_channels_plain), both
    # precisions, against the general loops with zero weights
    for (Jref, gref), args in zip(out, ((ws, y, None, r64, rho, rho, 1.0),
                                        (ws.astype(np.float32), y.astype(np.float32), None, r32, rho,
                                         rho.astype(np.float32), np.float32(1.0)))):
        JtJ, Jtr = _normal_equations(args, gram, free)
        f64 = args[3].dtype == np.float64
        # J^T J: the Kaufman projection cancels most of it, so rounding-level changes in the
        # channels' sums show at ~1e-8 of it in float64
        assert np.linalg.norm(JtJ - Jref) <= (1e-7 if f64 else 1e-4) * np.linalg.norm(Jref)
        np.testing.assert_allclose(Jtr, gref, rtol=1e-12 if f64 else 1e-5)  # the same loop, without zero weights
        # the gradient alone (the LM's convergence test after a small step) is the same sum
        g = np.zeros(5)
        kernel._gradient_k(args[0], args[1], args[2], args[3], args[5], g, args[6])
        np.testing.assert_allclose(g, gref, rtol=1e-12 if f64 else 1e-5, atol=1e-6 * np.abs(gref).max())


def _normal_equations(args, gram, free):
    """kernel._normal_equations_rows for args = (ws, ys, fw, rows, rho, rho in the sums'
    precision, one); returns (J^T J, J^T r)."""
    ws, ys, fw, rows, rho, rk, one = args
    ne = kernel.NormalEquations(np.zeros((5, 5)), np.zeros(5), np.zeros(35), np.zeros(42), np.zeros((3, 2, 5)))
    kernel._normal_equations_rows(ws, ys, fw, rows, kernel.Colour(rho, gram, free), rk, one, ne)
    return ne.JtJ, ne.Jtr


def _tile(seed, S, view=(0.0, 0.0, 1.0), ld=LD):
    rng = np.random.default_rng(seed)
    cap = render(random_parameters((S, S), rng), ld, view_dir=view, rng=rng)
    y, w, valid, _ = core.prepare_tile(*cap.read_tile(0, S, 0, S))
    vd = np.asarray(cap.view_dirs, np.float64)
    th0, _ = initialise_fast(y, valid, ld, vd, light_solid_angles(ld), "beckmann")
    return y, w, vd, normalize(ld + vd), th0


def _fit(y, w, vd, hd, th0, mixed, ld=LD, opt_g=1.0, model_id=1, max_iter=100, opt_f=0.0):
    P = y.shape[0]
    fits = TexelFits.zeros(P, th0.copy())
    kernel.lm_tile(Observations(y, w), Lights(ld, vd, hd), model_config(model_id, opt_g, opt_f, True), max_iter,
                   np.ones(P, bool), fits, mixed)
    return fits.theta, fits[1:]


@pytest.mark.parametrize("view,opt_f", [((0.0, 0.0, 1.0), 0.0), (tuple(dir_from_angles_deg(25.0, 70.0)), 0.0),
                                         ((0.0, 0.0, 1.0), 1.0)])
def test_mixed_lm_reaches_the_float64_cost(view, opt_f):
    """Whole fits on 2,160 lights (the OGM protocol): the mixed path's end point, evaluated
    in float64, has the float64 path's cost to 1e-9 on the median texel and to 1e-6 on
    every texel, and its colour, normal and diagnostics agree; the cost it reports is that
    float64 cost where it polished, else its float32 rows' to ~1e-6. Fresnel off (the sums
    compiled without its weights) and on."""
    ld = ogm_light_dirs()
    y, w, vd, hd, th0 = _tile(41, 6, view, ld)
    (t0, (r0, c0, i0, s0, d0)), (t1, (r1, c1, i1, s1, d1)) = (_fit(y, w, vd, hd, th0, m, ld, opt_f=opt_f)
                                                              for m in (False, True))
    _, (_, c1_64, *_) = _fit(y, w, vd, hd, t1, False, ld, max_iter=0, opt_f=opt_f)   # float64 cost at the mixed end
    rel = c1_64 / c0 - 1
    assert np.median(np.abs(rel)) < 1e-9
    assert np.all(rel < 1e-6)
    assert np.all(np.abs(c1 / c1_64 - 1) < 1e-5)
    assert np.mean(c1 == c1_64) < 1.0                   # some texels report the float32 phase's cost
    assert np.all(s1 == kernel.STATUS_CONVERGED)
    np.testing.assert_allclose(t1[:, :2], t0[:, :2], atol=1e-4)           # normal slopes
    np.testing.assert_allclose(r1, r0, rtol=1e-3, atol=1e-5)
    np.testing.assert_allclose(d1, d0, rtol=1e-4)
    # max_iter 0: the cost at the start, from the float32 rows there
    _, (_, cz0, *_) = _fit(y, w, vd, hd, th0, False, ld, max_iter=0, opt_f=opt_f)
    _, (_, cz1, *_) = _fit(y, w, vd, hd, th0, True, ld, max_iter=0, opt_f=opt_f)
    np.testing.assert_allclose(cz1, cz0, rtol=1e-5)


def test_mixed_lm_on_isotropic_lobes_reaches_the_float64_cost():
    """Isotropic lobes (sigma_x = sigma_y: psi has no signal, J^T J is singular along it) are
    where a convergence test or a polish step with the previous point's J^T J (after a
    small step, GRAD_CHECK_REL) can fall short, and where one Gauss-Newton polish from
    a predicted decrease of ~1e-6 does (without the damped steps after it, 27 of these 64
    texels end more than 1e-8 above the float64 path's cost, four of them above 1e-6): the
    mixed end point, in float64, is within 1e-6 of the float64 path's cost on every texel
    and within 1e-9 on the median one. (Both paths stop at ~1e-8 tolerances. With kernels
    loaded from numba's cache they end within 7e-9 on every texel; freshly compiled in the
    process, texel 21 ends 1.3e-7 above: the two builds differ in rounding (the float64
    path's costs in the 17th digit), and these flat valleys
    amplify it.)"""
    ld = ogm_light_dirs()
    rng = np.random.default_rng(44)
    gt = random_parameters((8, 8), rng)
    gt["sigma_y"] = gt["sigma_x"].copy()
    cap = render(gt, ld, rng=rng)
    y, w, valid, _ = core.prepare_tile(*cap.read_tile(0, 8, 0, 8))
    vd = np.asarray(cap.view_dirs, np.float64)
    hd = normalize(ld + vd)
    th0, _ = initialise_fast(y, valid, ld, vd, light_solid_angles(ld), "beckmann")
    (t0, (_, c0, *_)), (t1, (_, c1, *_)) = (_fit(y, w, vd, hd, th0, m, ld) for m in (False, True))
    _, (_, c1_64, *_) = _fit(y, w, vd, hd, t1, False, ld, max_iter=0)
    rel = c1_64 / c0 - 1
    assert rel.max() < 1e-6, (rel.max(), int(rel.argmax()))
    assert np.median(np.abs(rel)) < 1e-9


def test_mixed_only_where_it_applies():
    """Smith G off (no fixed-view rows in float32): mixed=True runs the float64 path, bit for bit."""
    y, w, vd, hd, th0 = _tile(42, 3)
    (t0, o0), (t1, o1) = (_fit(y, w, vd, hd, th0, m, opt_g=0.0) for m in (False, True))
    np.testing.assert_array_equal(t0, t1)
    for a, b in zip(o0, o1):
        np.testing.assert_array_equal(a, b)


def test_weights_beyond_float32_range_take_the_float64_path():
    """A texel whose weights would overflow the float32 sums (variance ~1e-30 without an error
    floor) is fitted by the float64 path, bit for bit; its neighbours stay mixed."""
    y, w, vd, hd, th0 = _tile(43, 3)
    w = w.copy()
    w[4] *= np.float32(1e25)                       # weights ~1e30
    (t0, o0), (t1, o1) = (_fit(y, w, vd, hd, th0, m) for m in (False, True))
    np.testing.assert_array_equal(t1[4], t0[4])
    for a, b in zip(o0, o1):
        np.testing.assert_array_equal(a[4], b[4])
        assert np.isfinite(b[4]).all()
    assert not np.array_equal(o0[1][:4], o1[1][:4])   # the others ran the mixed path (rounding differs)


def _rows_at(gs, theta, dtype):
    """Rows with derivatives at theta (float64 or float32), as the LM computes them."""
    fr, gvw = np.empty((12, 3)), np.empty(6)
    rows = np.empty((geo.ROWS_GRAD, gs.shape[1]), dtype)
    if dtype == np.float32:
        kernel._rows_at32(gs, gs.astype(np.float32), theta, fr, gvw, rows)
    else:
        kernel._rows_at(model_config(1, 1.0, 0.0, True), gs, theta, fr, gvw, rows, True)
    return rows


def _cost(ys, ws, rows, rho):
    """1/2 sum w (R - y)^2 in float64 over rows (no Fresnel) with colour rho (6,)."""
    R = rho[:3, None] * rows[geo.RW_A].astype(np.float64) + rho[3:, None] * rows[geo.RW_S].astype(np.float64)
    return 0.5 * np.sum(ws.astype(np.float64) * (R - ys.astype(np.float64)) ** 2)


def test_polish_change_matches_float64_where_float32_costs_cannot_resolve_it():
    """The polish step's cost change from float32 rows (kernel.polish_change) against the
    same change from float64 rows, for steps of 1e-6 to 1e-3 in every parameter and colour
    on converged texels, and for a step that moves a light across the terminator: within 1 %
    of the change or of 1e-8 of the cost (the LM's PRED_TOL), whichever is larger, on the
    median step (3 % at worst), where the float32 costs' own difference is off by more than
    a tenth at the 1e-6 steps."""
    rng = np.random.default_rng(5)
    cap = render(random_parameters((4, 4), rng), LD, rng=rng)
    y, w, valid, _ = core.prepare_tile(*cap.read_tile(0, 4, 0, 4))
    vd = np.asarray(cap.view_dirs, np.float64)
    hd = normalize(LD + vd)
    gs, _ = kernel.light_rows(LD, vd, hd, 1, 0.0)
    th, _ = initialise_fast(y, valid, LD, vd, light_solid_angles(LD), "beckmann")
    P = len(th)
    fits = TexelFits.zeros(P, th)
    kernel.lm_tile(Observations(y, w), Lights(LD, vd, hd), model_config(1, 1.0, 0.0, True), 100, np.ones(P, bool),
                   fits, False)
    out = fits[1:]
    err, err32, crossed = [], [], 0
    for p in range(P):
        steps = [s * rng.normal(size=5) for s in (1e-6, 1e-5, 1e-4, 1e-3)]
        # across the terminator: a slope step that takes the least lit light to the other side
        ci = LD @ geo.normal_from_slopes(th[p, 0], th[p, 1])
        j = np.argmin(np.where(ci > 0, ci, np.inf))
        for k in (0, 1):
            d = np.zeros(5)
            d[k] = 1e-6
            dci = (LD[j] @ geo.normal_from_slopes(th[p, 0] + d[0], th[p, 1] + d[1]) - ci[j]) / 1e-6
            if abs(dci) > 1e-3 and 2 * ci[j] / abs(dci) < 0.05:
                d[k] = -2 * ci[j] / dci
                steps.append(d)
                crossed += 1
        for n, d in enumerate(steps):
            t0, t1 = th[p], th[p] + d
            rho0 = out[0][p]
            rho1 = rho0 * (1 + np.abs(d).max() * rng.normal(size=6))
            r0, r1 = _rows_at(gs, t0, np.float32), _rows_at(gs, t1, np.float32)
            got = kernel.polish_change(y[p], w[p], gs, None, r0, r1, rho0, rho1, t0, t1)
            exact = (_cost(y[p], w[p], _rows_at(gs, t1, np.float64), rho1)
                     - _cost(y[p], w[p], _rows_at(gs, t0, np.float64), rho0))
            scale = max(abs(exact), kernel.PRED_TOL * out[1][p])
            err.append(abs(got - exact) / scale)
            if n == 0:      # the 1e-6 step
                err32.append(abs(_cost(y[p], w[p], r1, rho1) - _cost(y[p], w[p], r0, rho0) - exact) / scale)
    err, err32 = np.array(err), np.array(err32)
    assert crossed >= P // 2
    assert err.max() < 3e-2, err
    assert np.median(err) < 1e-3, np.median(err)
    assert np.median(err32) > 0.1, np.median(err32)     # float32 costs cannot judge these steps
