"""Reflectance models: hand values, kernels vs numpy references, Jacobians vs finite
differences, Beckmann D / G1 against independently written literature formulas,
reciprocity and the white furnace."""

import math

import numpy as np
import pytest
from scipy.special import erf

from takigi.frames import dir_from_angles_deg, normalize
from takigi.models import get_model, geometry as geo
from takigi.models import beckmann, paper
from takigi.errors import InputError


def kernel_eval(model, l, v, n, psi, sx, sy, opt_g=1.0, opt_f=0.0):
    """Evaluate the numba kernel for one texel, many directions; returns (A, B, C, grads)."""
    a, b = geo.slopes_from_normal(n)
    fr = np.zeros((12, 3))
    geo.frame_grad(float(a), float(b), float(psi), fr)
    g = np.zeros((6, 4))
    out = np.zeros(18)
    work, work3 = np.zeros(32), np.zeros((2, 3, 4))
    res = []
    for li, vi in zip(l, v):
        h = normalize(li + vi)
        model.basis_grad(li, vi, h, fr, sx, sy, opt_g, opt_f, g, work, work3, out)
        res.append(out.copy())
    return np.array(res)


def random_config(rng):
    n = normalize(np.array([rng.normal(0, 0.3), rng.normal(0, 0.3), 1.0]))
    psi = rng.uniform(0, np.pi)
    sx, sy = rng.uniform(0.08, 0.5, size=2)
    l = dir_from_angles_deg(rng.uniform(0, 80, 64), rng.uniform(0, 360, 64))
    v = dir_from_angles_deg(rng.uniform(0, 60, 64), rng.uniform(0, 360, 64))
    return n, psi, sx, sy, l, v


def test_get_model():
    assert get_model("paper").NAME == "paper"
    assert get_model("beckmann").NAME == "beckmann"
    with pytest.raises(InputError, match="paper, beckmann"):
        get_model("ggx")


def test_paper_hand_values():
    # light at theta 30, phi 0; camera overhead; flat texel; lobe x along +x.
    l = dir_from_angles_deg(30.0, 0.0)
    v = np.array([0.0, 0.0, 1.0])
    n = v
    r = paper.reflectance(l, v, n, 0.0, 0.3, 0.1, np.array([0.2] * 3), np.array([0.1] * 3))
    th = math.radians(15.0)  # theta_h = theta_i / 2 for an overhead camera; phi_h = 0
    d = math.exp(-math.tan(th) ** 2 / 0.3 ** 2)
    expect = 0.2 * math.cos(math.radians(30)) + 0.1 * d / math.cos(math.radians(30))
    assert r[0] == pytest.approx(expect, rel=1e-12)
    assert r[0] == pytest.approx(0.225205, abs=2e-6)   # written out by hand
    # light at phi 90: phi_h = 90 deg so sigma_y governs
    l2 = dir_from_angles_deg(40.0, 90.0)
    r2 = paper.reflectance(l2, v, n, 0.0, 0.3, 0.1, np.zeros(3), np.ones(3))
    d2 = math.exp(-math.tan(math.radians(20)) ** 2 / 0.1 ** 2)
    assert r2[1] == pytest.approx(d2 / math.cos(math.radians(40)), rel=1e-12)
    # rotating the lobe by psi = 90 deg swaps the roles of sigma_x and sigma_y
    r3 = paper.reflectance(l2, v, n, np.pi / 2, 0.1, 0.3, np.zeros(3), np.ones(3))
    assert r3[1] == pytest.approx(r2[1], rel=1e-12)
    # grazing guard: cos clamps at COS_MIN, facet below the light gives 0
    lg = dir_from_angles_deg(89.5, 0.0)
    rg = paper.reflectance(lg, v, n, 0.0, 1.0, 1.0, np.zeros(3), np.ones(3))
    dg = math.exp(-math.tan(math.radians(44.75)) ** 2)
    assert rg[0] == pytest.approx(dg / paper.COS_MIN, rel=1e-9)
    tilted = normalize(np.array([-1.0, 0.0, 1.0]))
    assert np.all(paper.reflectance(dir_from_angles_deg(60, 0), v, tilted, 0, .3, .3, np.ones(3), np.ones(3)) == 0)


def test_tangent_frame_is_gram_schmidt():
    n = normalize(np.array([0.3, -0.2, 1.0]))
    t, b = geo.tangent_frame(n, 0.7)
    t0 = np.array([np.cos(0.7), np.sin(0.7), 0.0])
    expect = normalize(t0 - t0.dot(n) * n)
    np.testing.assert_allclose(t, expect, atol=1e-14)
    np.testing.assert_allclose(b, np.cross(n, t), atol=1e-14)
    np.testing.assert_allclose([t.dot(n), b.dot(n), t.dot(b)], 0, atol=1e-14)


@pytest.mark.parametrize("name,opts", [("paper", {}), ("beckmann", {"shadowing": True, "fresnel": False}),
                                       ("beckmann", {"shadowing": False, "fresnel": True}),
                                       ("beckmann", {"shadowing": True, "fresnel": True})])
def test_kernel_matches_reference(name, opts):
    model = get_model(name)
    rng = np.random.default_rng(1)
    for _ in range(5):
        n, psi, sx, sy, l, v = random_config(rng)
        rd, rs = rng.uniform(0, 1, 3), rng.uniform(0, 1, 3)
        ref = model.reflectance(l, v, n, psi, sx, sy, rd, rs, **opts)
        k = kernel_eval(model, l, v, n, psi, sx, sy, float(opts.get("shadowing", 0)), float(opts.get("fresnel", 0)))
        r = rd[None] * k[:, 0:1] + rs[None] * k[:, 1:2] + k[:, 2:3]
        np.testing.assert_allclose(r, ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name,opt_g,opt_f", [("paper", 0, 0), ("beckmann", 1, 0), ("beckmann", 0, 1),
                                              ("beckmann", 1, 1)])
def test_jacobian_matches_finite_differences(name, opt_g, opt_f):
    model = get_model(name)
    rng = np.random.default_rng(2)
    for _ in range(5):
        n, psi, sx, sy, l, v = random_config(rng)
        a, b = geo.slopes_from_normal(n)
        p0 = np.array([a, b, psi, np.log(sx), np.log(sy)])

        def basis(p):
            nn = geo.normal_from_slopes(p[0], p[1])
            return kernel_eval(model, l, v, nn, p[2], np.exp(p[3]), np.exp(p[4]), opt_g, opt_f)[:, :3]

        k = kernel_eval(model, l, v, n, psi, sx, sy, opt_g, opt_f)
        scale = np.abs(k[:, :3]).max()
        for j in range(5):
            e = np.zeros(5)
            e[j] = 1e-6
            fd = (basis(p0 + e) - basis(p0 - e)) / 2e-6
            ana = k[:, [3 + j, 8 + j, 13 + j]]
            # points at a clamp / kink (paper's COS_MIN, G1's a = 1.6) are excluded
            ok = np.all(np.abs(fd - ana) <= 1e-5 * scale + 1e-4 * np.abs(ana), axis=1)
            assert ok.mean() > 0.95, (j, np.abs(fd - ana).max())


def test_beckmann_d_against_heitz_slope_form_and_normalised():
    # H14 eq. (86), written independently: slopes x~ = -m_x/m_z, y~ = -m_y/m_z,
    # P22 = exp(-(x~^2/ax^2 + y~^2/ay^2)) / (pi ax ay), D = P22 / cos^4 theta_m.
    ax, ay = 0.25, 0.12
    th = np.linspace(0, 1.2, 7)
    ph = np.linspace(0, 6, 7)
    TH, PH = np.meshgrid(th, ph)
    m = np.stack([np.sin(TH) * np.cos(PH), np.sin(TH) * np.sin(PH), np.cos(TH)], -1)
    xs, ys = -m[..., 0] / m[..., 2], -m[..., 1] / m[..., 2]
    p22 = np.exp(-(xs ** 2 / ax ** 2 + ys ** 2 / ay ** 2)) / (np.pi * ax * ay)
    np.testing.assert_allclose(beckmann.distribution(m, ax, ay), p22 / np.cos(TH) ** 4, rtol=1e-12)
    # normalisation: int D(m) cos(theta_m) d omega_m = 1 over the hemisphere
    t = (np.arange(2000) + 0.5) * (np.pi / 2 / 2000)
    p = (np.arange(720) + 0.5) * (2 * np.pi / 720)
    T, P = np.meshgrid(t, p, indexing="ij")
    m = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    integral = np.sum(beckmann.distribution(m, ax, ay) * np.cos(T) * np.sin(T)) * (np.pi / 2 / 2000) * (2 * np.pi / 720)
    assert integral == pytest.approx(1.0, abs=2e-3)


def test_beckmann_g1_rational_vs_exact_smith():
    # H14 eq. (80) for Beckmann, written independently with a = 1 / (alpha tan theta)
    theta = np.linspace(0.01, 1.5, 200)
    for alpha in (0.05, 0.2, 0.5):
        w = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], -1)
        a = 1.0 / (alpha * np.tan(theta))
        lam = (erf(a) - 1) / 2 + np.exp(-a * a) / (2 * a * np.sqrt(np.pi))
        exact = 1 / (1 + lam)
        np.testing.assert_allclose(beckmann.smith_g1(w, alpha, 0.7, exact=True), exact, rtol=1e-10)
        np.testing.assert_allclose(beckmann.smith_g1(w, alpha, 0.7), exact, rtol=6e-3)


def test_beckmann_reciprocity():
    rng = np.random.default_rng(3)
    for _ in range(10):
        n, psi, sx, sy, l, v = random_config(rng)
        rd, rs = rng.uniform(0, 1, 3), rng.uniform(0, 1, 3)
        for opts in ({}, {"fresnel": True}, {"shadowing": False}):
            f1 = beckmann.brdf(l, v, n, psi, sx, sy, rd, rs, **opts)
            f2 = beckmann.brdf(v, l, n, psi, sx, sy, rd, rs, **opts)
            np.testing.assert_allclose(f1, f2, rtol=1e-12, atol=1e-14)
            r = beckmann.reflectance(l, v, n, psi, sx, sy, rd, rs, **opts)
            np.testing.assert_allclose(r, np.pi * f1 * np.clip(l @ n, 0, None)[:, None], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("sx,sy", [(0.1, 0.1), (0.3, 0.1), (0.6, 0.4)])
@pytest.mark.parametrize("view_theta", [0.0, 45.0, 75.0])
def test_beckmann_white_furnace(sx, sy, view_theta):
    nt, npp = 900, 720
    t = (np.arange(nt) + 0.5) * (np.pi / 2 / nt)
    p = (np.arange(npp) + 0.5) * (2 * np.pi / npp)
    T, P = np.meshgrid(t, p, indexing="ij")
    l = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    v = dir_from_angles_deg(view_theta, 30.0)
    n = np.array([0.0, 0.0, 1.0])
    r = beckmann.reflectance(l, v, n, 0.4, sx, sy, np.zeros(3), np.ones(3))[:, 0]
    # albedo = int f_r cos d omega_i = int R / pi d omega_i
    albedo = np.sum(r / np.pi * np.sin(T).ravel()) * (np.pi / 2 / nt) * (2 * np.pi / npp)
    assert albedo <= 1.0 + 2e-3
    assert albedo > (0.9 if view_theta < 60 and sx < 0.5 else 0.6)
    # without shadowing-masking the microfacet BRDF can exceed 1 at grazing view: G matters
    if view_theta == 75.0 and sx >= 0.3:
        r2 = beckmann.reflectance(l, v, n, 0.4, sx, sy, np.zeros(3), np.ones(3), shadowing=False)[:, 0]
        assert np.sum(r2 / np.pi * np.sin(T).ravel()) * (np.pi / 2 / nt) * (2 * np.pi / npp) > albedo


def test_lobe_mass():
    assert paper.lobe_mass(np.ones(3), 0.2, 0.1)[0] == pytest.approx(np.pi * 0.02)
    assert beckmann.lobe_mass(np.full(3, 0.5), 0.2, 0.1)[0] == pytest.approx(0.5)


@pytest.mark.parametrize("name,opt_g,opt_f", [("paper", 0.0, 0.0), ("beckmann", 1.0, 0.0), ("beckmann", 1.0, 1.0),
                                              ("beckmann", 0.0, 0.0)])
@pytest.mark.parametrize("pre", [False, True])
def test_fast_kernel_matches_basis_grad(name, opt_g, opt_f, pre):
    """basis_grad_fast (the fit's form) == basis_grad, with and without precomputed G1(v)."""
    model = get_model(name)
    rng = np.random.default_rng(5)
    for _ in range(5):
        n, psi, sx, sy, l, _v = random_config(rng)
        v = np.tile(dir_from_angles_deg(rng.uniform(0, 50), rng.uniform(0, 360)), (len(l), 1))
        ref = kernel_eval(model, l, v, n, psi, sx, sy, opt_g, opt_f)
        a, b = geo.slopes_from_normal(n)
        fr = np.zeros((12, 3))
        geo.frame_grad(float(a), float(b), float(psi), fr)
        gv = np.full(6, -1.0)
        if pre and name == "beckmann":
            gv[0] = beckmann.g1_dir(*v[0], fr, sx, sy, gv, 1)
        work, out = np.zeros(32), np.zeros((len(l), 18))
        h = normalize(l + v)
        for i in range(len(l)):
            model.basis_grad_fast(l, v, h, i, fr, sx, sy, opt_g, opt_f, 40.0, gv, work, out)
        np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("name,opt_g,opt_f", [("paper", 0.0, 0.0), ("beckmann", 1.0, 0.0), ("beckmann", 1.0, 1.0),
                                              ("beckmann", 0.0, 0.0)])
@pytest.mark.parametrize("pre", [False, True])
def test_basis_lights_matches_basis_grad(name, opt_g, opt_f, pre):
    """basis_lights (the fit's all-lights loop) == basis_grad light by light."""
    model = get_model(name)
    rng = np.random.default_rng(6)
    for _ in range(5):
        n, psi, sx, sy, l, v = random_config(rng)
        if pre:
            v = np.tile(v[0], (len(l), 1))
        ref = kernel_eval(model, l, v, n, psi, sx, sy, opt_g, opt_f)
        a, b = geo.slopes_from_normal(n)
        fr = np.zeros((12, 3))
        geo.frame_grad(float(a), float(b), float(psi), fr)
        gv = np.full(6, -1.0)
        if pre and name == "beckmann":
            gv[0] = beckmann.g1_dir(*v[0], fr, sx, sy, gv, 1)
        out = np.zeros((len(l), 18))
        model.basis_lights(l, v, normalize(l + v), fr, sx, sy, opt_g, opt_f, 40.0, gv, out)
        np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
