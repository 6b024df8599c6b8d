"""`beckmann`: normalised, reciprocal anisotropic microfacet BRDF (Beckmann distribution).

Sources, each formula cited where it is implemented below:
- Walter, Marschner, Li, Torrance, "Microfacet models for refraction through rough
  surfaces", EGSR 2007 (W07): the microfacet BRDF f = F G D / (4 |l.n| |v.n|) (eq. 20),
  the Beckmann D (eq. 25) and its Smith G1 with the rational approximation (eq. 27).
- Heitz, "Understanding the masking-shadowing function in microfacet-based BRDFs",
  JCGT 3(2) 2014 (H14): the anisotropic Beckmann D in slope space (eq. 86 form
  D = P22(slope) / cos^4 theta_m) and the exact Smith Lambda (eq. 80 / 86).
- Mitsuba 3 `src/bsdfs/roughconductor.cpp` + `include/mitsuba/render/microfacet.h`: the
  same D with alpha_u = sigma_x, alpha_v = sigma_y, separable G = G1(l) G1(v) using the
  W07 rational G1 (what `smith_g1` computes for Beckmann), value = F D G / (4 cos_o).
  With `material = "none"` Mitsuba uses F = 1; that is this module's default.
- Schlick, "An inexpensive BRDF model for physically-based rendering", CGF 13(3) 1994:
  F = F0 + (1 - F0)(1 - l.h)^5, here with F0 = rho_s per channel (option fresnel=True).

The BRDF, with all angles about the micro-facet normal N and lobe frame (T, B, N) of
takigi.models.geometry:

    f_r = rho_d / pi + rho_s * F * D(h) G(l, v) / (4 (l.N) (v.N))           [1/sr]
    D(h) = exp(-(hx^2/sigma_x^2 + hy^2/sigma_y^2) / hz^2) / (pi sigma_x sigma_y hz^4)

and the reflectance factor returned by `reflectance` (docs/conventions.md):

    R = pi f_r (l.N) = rho_d (l.N) + rho_s * pi F D G / (4 (v.N))

Zero where l.N <= 0 or v.N <= 0. Options: shadowing (default True: Smith G, rational W07
approximation, as Mitsuba; False: G = 1), fresnel (default False: F = 1, as Mitsuba's
`material="none"`; True: Schlick with F0 = rho_s, so F scales towards 1 at grazing).

Properties the tests check: reciprocity f_r(l, v) = f_r(v, l); white furnace
int f_r cos d omega <= 1 for rho_d = 0, rho_s = 1; D normalised, int D (h.N) d omega_h = 1.

Lobe mass in slope space (issue 4): D(h) hz^4 is a normalised Gaussian density in the
lobe-frame slopes (hx/hz, hy/hz) (H14 eq. 86: P22 integrates to 1), so the specular
lobe's mass is MASS_CONSTANT * rho_s with MASS_CONSTANT = 1; equivalently its
*amplitude* is rho_s / (pi sigma_x sigma_y). In the paper's unnormalised form
(takigi.models.paper) the mass is pi rho_s sigma_x sigma_y.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.special import erf

from takigi.models import geometry as geo

NAME = "beckmann"
MODEL_ID = 1
MASS_CONSTANT = 1.0
DEFAULT_OPTIONS = {"shadowing": True, "fresnel": False}
# W07 eq. (27): rational fit of the Beckmann G1, exact to ~0.4 % (Mitsuba uses it too).
_G1_A_MAX = 1.6
# The fit's rows skip the Smith term on the leading lights where it is 1
# (_fixed_view_grad_loop): a multiple of G1_BLOCK lights (one AVX-512 float32 vector)
# within the angle g1_cut gives; its margins (relative in sigma, absolute in the cosine)
# are far above float32 rounding (~1e-7), so that every one of them has a >= 1.6 as the
# full loop computes it.
G1_BLOCK = 16
G1_SIGMA_MARGIN = 1e-4
G1_COS_EPS = 1e-6


def lobe_mass(rho_s, sigma_x, sigma_y):
    """Slope-space mass of the specular lobe: rho_s (per channel); see module docstring."""
    return MASS_CONSTANT * np.asarray(rho_s) * np.ones_like(np.asarray(sigma_x) * np.asarray(sigma_y))[..., None]


def distribution(h_local, sigma_x, sigma_y):
    """Anisotropic Beckmann D(m), m given in lobe-frame coordinates (..., 3) [1/sr].

    W07 eq. (25), anisotropic form as H14 eq. (86): P22(slope) / cos^4(theta_m)."""
    return _distribution(h_local[..., 0], h_local[..., 1], h_local[..., 2], sigma_x, sigma_y)


def _distribution(hx, hy, hz, sigma_x, sigma_y):
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        e = (hx * hx / sigma_x ** 2 + hy * hy / sigma_y ** 2) / (hz * hz)
        d = np.exp(-e) / (np.pi * sigma_x * sigma_y * hz ** 4)
    return np.where(hz > 0, d, 0.0)


def smith_g1(w_local, sigma_x, sigma_y, exact: bool = False):
    """Smith masking G1(w) for the anisotropic Beckmann distribution (w in the lobe frame).

    a = cos(theta) / (tan-projected roughness) = w_z / sqrt((sigma_x w_x)^2 + (sigma_y w_y)^2).
    exact=False: W07 eq. (27) rational approximation (as Mitsuba 3); exact=True: H14
    Lambda(a) = (erf(a) - 1) / 2 + exp(-a^2) / (2 a sqrt(pi)), G1 = 1 / (1 + Lambda)."""
    return _smith_g1(w_local[..., 0], w_local[..., 1], w_local[..., 2], sigma_x, sigma_y, exact)


def _smith_g1(wx, wy, wz, sigma_x, sigma_y, exact: bool = False):
    q = (sigma_x * wx) ** 2 + (sigma_y * wy) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        a = wz / np.sqrt(q)
        if exact:
            lam = (erf(a) - 1.0) / 2.0 + np.exp(-a * a) / (2.0 * a * np.sqrt(np.pi))
            g = 1.0 / (1.0 + lam)
        else:
            g = np.where(a >= _G1_A_MAX, 1.0,
                         (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a))
    g = np.where(q == 0, 1.0, g)
    return np.where(wz > 0, g, 0.0)


def _specular_terms(light, view, normal, psi, sigma_x, sigma_y, shadowing, fresnel_weight):
    l = np.asarray(light, dtype=np.float64)
    v = np.asarray(view, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    t, b = geo.tangent_frame(n, psi)
    h = geo.half_vector(l, v)
    sx = np.asarray(sigma_x, dtype=np.float64)
    sy = np.asarray(sigma_y, dtype=np.float64)
    d = _distribution(*geo.local(h, t, b, n), sx, sy)
    if shadowing:
        g = _smith_g1(*geo.local(l, t, b, n), sx, sy) * _smith_g1(*geo.local(v, t, b, n), sx, sy)
    else:
        g = 1.0
    ci = geo.dot3(l, n)
    co = geo.dot3(v, n)
    lit = (ci > 0) & (co > 0)
    w5 = (1.0 - np.clip(geo.dot3(l, h), 0.0, 1.0)) ** 5 if fresnel_weight else None
    return d * g, ci, co, lit, w5


def _check_options(options):
    unknown = set(options) - set(DEFAULT_OPTIONS)
    if unknown:
        raise TypeError(f"model 'beckmann' has options {sorted(DEFAULT_OPTIONS)}, got {sorted(unknown)}")
    return {**DEFAULT_OPTIONS, **options}


def brdf(light, view, normal, psi, sigma_x, sigma_y, rho_d, rho_s, **options):
    """f_r (..., 3) in 1/sr (W07 eq. 20 plus a Lambertian term), for checks against Mitsuba."""
    o = _check_options(options)
    dg, ci, co, lit, w5 = _specular_terms(light, view, normal, psi, sigma_x, sigma_y,
                                          o["shadowing"], o["fresnel"])
    rho_s = np.asarray(rho_s, dtype=np.float64)
    f = rho_s if w5 is None else rho_s + (1.0 - rho_s) * w5[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        spec = np.where(lit, dg / (4.0 * ci * co), 0.0)
    return np.asarray(rho_d) / np.pi * lit[..., None] + f * spec[..., None]


def reflectance(light, view, normal, psi, sigma_x, sigma_y, rho_d, rho_s, **options):
    """Reflectance factor R = pi f_r (l.N) (..., 3); inputs broadcast (module docstring)."""
    o = _check_options(options)
    dg, ci, co, lit, w5 = _specular_terms(light, view, normal, psi, sigma_x, sigma_y,
                                          o["shadowing"], o["fresnel"])
    rho_s = np.asarray(rho_s, dtype=np.float64)
    f = rho_s if w5 is None else rho_s + (1.0 - rho_s) * w5[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        spec = np.where(lit, np.pi * dg / (4.0 * co), 0.0)
    return np.asarray(rho_d) * np.where(lit, ci, 0.0)[..., None] + f * spec[..., None]


@njit(cache=True, fastmath=geo.FASTMATH)
def _g1_grad(wz, wx, wy, dwz, dwx, dwy, sx, sy, dg):
    """Rational W07 G1 and its derivatives (a, b, psi, log sx, log sy) into dg[5]."""
    for k in range(5):
        dg[k] = 0.0
    if wz <= 0.0:
        return 0.0
    q = sx * sx * wx * wx + sy * sy * wy * wy
    if q <= 0.0:
        return 1.0
    a = wz / np.sqrt(q)
    if a >= _G1_A_MAX:
        return 1.0
    num = 3.535 * a + 2.181 * a * a
    den = 1.0 + 2.276 * a + 2.577 * a * a
    g = num / den
    dgda = ((3.535 + 4.362 * a) * den - num * (2.276 + 5.154 * a)) / (den * den)
    for k in range(3):
        dq = 2.0 * sx * sx * wx * dwx[k] + 2.0 * sy * sy * wy * dwy[k]
        dg[k] = dgda * a * (dwz[k] / wz - dq / (2.0 * q))
    dg[3] = dgda * a * (-(sx * sx * wx * wx) / q)
    dg[4] = dgda * a * (-(sy * sy * wy * wy) / q)
    return g


@njit(cache=True, fastmath=geo.FASTMATH)
def _local_w(w, fr, out):
    """out (3, 4): (x, y, z) of w in the frame and their d/da, d/db, d/dpsi."""
    for k in range(4):
        if k == 0:
            rT, rB, rN = geo.ROW_T, geo.ROW_B, geo.ROW_N
        else:
            rT, rB, rN = geo.ROW_DT + k - 1, geo.ROW_DB + k - 1, geo.ROW_DN + k - 1
        out[0, k] = w[0] * fr[rT, 0] + w[1] * fr[rT, 1] + w[2] * fr[rT, 2]
        out[1, k] = w[0] * fr[rB, 0] + w[1] * fr[rB, 1] + w[2] * fr[rB, 2]
        out[2, k] = w[0] * fr[rN, 0] + w[1] * fr[rN, 1] + w[2] * fr[rN, 2]


@njit(cache=True, fastmath=geo.FASTMATH)
def basis_grad(l, v, h, fr, sx, sy, opt_g, opt_f, g, work, work3, out):
    """Kernel form: R_c = rho_d,c * A + rho_s,c * B + C, out = [A, B, C, dA(5), dB(5), dC(5)],
    derivatives with respect to (a, b, psi, log sigma_x, log sigma_y). opt_g > 0: Smith
    shadowing; opt_f > 0: Schlick Fresnel (B = (1 - w) S, C = w S, w = (1 - l.h)^5).
    g (6, 4), work (>= 25,), work3 (2, 3, 4): caller-owned scratch (no allocation here)."""
    for i in range(18):
        out[i] = 0.0
    dEx, dEy = geo.local_grad(l, v, h, fr, sx, sy, g)
    ci, co, hz = g[geo.G_CI, 0], g[geo.G_CO, 0], g[geo.G_HZ, 0]
    if ci <= 0.0 or co <= 0.0:
        return
    out[0] = ci
    out[3] = g[geo.G_CI, 1]
    out[4] = g[geo.G_CI, 2]
    if hz <= 0.0 or g[geo.G_E, 0] > geo.E_SKIP:
        return
    hz2 = hz * hz
    D = np.exp(-g[geo.G_E, 0]) / (np.pi * sx * sy * hz2 * hz2)
    dlnD = work[0:5]
    for k in range(3):
        dlnD[k] = -g[geo.G_E, k + 1] - 4.0 * g[geo.G_HZ, k + 1] / hz
    dlnD[3] = -dEx - 1.0
    dlnD[4] = -dEy - 1.0
    G = 1.0
    dG = work[5:10]
    for k in range(5):
        dG[k] = 0.0
    if opt_g > 0.0:
        wl = work3[0]
        wv = work3[1]
        _local_w(l, fr, wl)
        _local_w(v, fr, wv)
        dgl = work[10:15]
        dgv = work[15:20]
        gl = _g1_grad(wl[2, 0], wl[0, 0], wl[1, 0], wl[2, 1:], wl[0, 1:], wl[1, 1:], sx, sy, dgl)
        gv = _g1_grad(wv[2, 0], wv[0, 0], wv[1, 0], wv[2, 1:], wv[0, 1:], wv[1, 1:], sx, sy, dgv)
        G = gl * gv
        for k in range(5):
            dG[k] = dgl[k] * gv + gl * dgv[k]
    c = np.pi / (4.0 * co)
    S = c * D * G
    dS = work[20:25]
    for k in range(5):
        dco = g[geo.G_CO, k + 1] / co if k < 3 else 0.0
        dS[k] = S * (dlnD[k] - dco) + c * D * dG[k]
    if opt_f > 0.0:
        lh = l[0] * h[0] + l[1] * h[1] + l[2] * h[2]
        w5 = (1.0 - min(max(lh, 0.0), 1.0)) ** 5
    else:
        w5 = 0.0
    out[1] = (1.0 - w5) * S
    out[2] = w5 * S
    for k in range(5):
        out[8 + k] = (1.0 - w5) * dS[k]
        out[13 + k] = w5 * dS[k]


@njit(cache=True, fastmath=geo.FASTMATH)
def g1_dir(w0, w1, w2, fr, sx, sy, dg, off):
    """Rational W07 G1 of direction w in the lobe frame `fr` and its derivatives in
    (a, b, psi, log sx, log sy) into dg[off:off+5] (same maths as _g1_grad, fused for the
    fit; scalars and offsets instead of array views, which cost a reference count each)."""
    wx = w0 * fr[geo.ROW_T, 0] + w1 * fr[geo.ROW_T, 1] + w2 * fr[geo.ROW_T, 2]
    wy = w0 * fr[geo.ROW_B, 0] + w1 * fr[geo.ROW_B, 1] + w2 * fr[geo.ROW_B, 2]
    wz = w0 * fr[geo.ROW_N, 0] + w1 * fr[geo.ROW_N, 1] + w2 * fr[geo.ROW_N, 2]
    for k in range(5):
        dg[off + k] = 0.0
    if wz <= 0.0:
        return 0.0
    q = sx * sx * wx * wx + sy * sy * wy * wy
    if q <= 0.0:
        return 1.0
    a = wz / np.sqrt(q)
    if a >= _G1_A_MAX:
        return 1.0
    num = 3.535 * a + 2.181 * a * a
    den = 1.0 + 2.276 * a + 2.577 * a * a
    dgda_a = a * ((3.535 + 4.362 * a) * den - num * (2.276 + 5.154 * a)) / (den * den)
    iq = 1.0 / q
    iwz = 1.0 / wz
    for k in range(3):
        rT, rB, rN = geo.ROW_DT + k, geo.ROW_DB + k, geo.ROW_DN + k
        dwx = w0 * fr[rT, 0] + w1 * fr[rT, 1] + w2 * fr[rT, 2]
        dwy = w0 * fr[rB, 0] + w1 * fr[rB, 1] + w2 * fr[rB, 2]
        dwz = w0 * fr[rN, 0] + w1 * fr[rN, 1] + w2 * fr[rN, 2]
        dq = 2.0 * sx * sx * wx * dwx + 2.0 * sy * sy * wy * dwy
        dg[off + k] = dgda_a * (dwz * iwz - 0.5 * dq * iq)
    dg[off + 3] = -dgda_a * sx * sx * wx * wx * iq
    dg[off + 4] = -dgda_a * sy * sy * wy * wy * iq
    return num / den


@njit(cache=True, fastmath=geo.FASTMATH)
def basis_grad_fast(ld, vd, hd, i, fr, sx, sy, opt_g, opt_f, e_skip, gv_pre, work, out):
    """The fit's form of `basis_grad` for light i of (L, 3) arrays ld, vd, hd, into row i of
    out (L, 18): same outputs, same maths, ordered so that lights outside the lobe
    (exponent E > e_skip) cost only the diffuse term, taking G1(v) precomputed in
    gv_pre = [G1(v), dG1(v)(5)] when gv_pre[0] >= 0 (a fixed camera). work: scratch >= 25.
    No array views inside (each would cost an atomic reference count per light)."""
    for j in range(18):
        out[i, j] = 0.0
    l0, l1, l2 = ld[i, 0], ld[i, 1], ld[i, 2]
    v0, v1, v2 = vd[i, 0], vd[i, 1], vd[i, 2]
    h0, h1, h2 = hd[i, 0], hd[i, 1], hd[i, 2]
    rn = geo.ROW_N
    ci = l0 * fr[rn, 0] + l1 * fr[rn, 1] + l2 * fr[rn, 2]
    co = v0 * fr[rn, 0] + v1 * fr[rn, 1] + v2 * fr[rn, 2]
    if ci <= 0.0 or co <= 0.0:
        return
    out[i, 0] = ci
    for k in range(2):
        r = geo.ROW_DN + k
        out[i, 3 + k] = l0 * fr[r, 0] + l1 * fr[r, 1] + l2 * fr[r, 2]
    hz = h0 * fr[rn, 0] + h1 * fr[rn, 1] + h2 * fr[rn, 2]
    if hz <= 0.0:
        return
    rt, rb = geo.ROW_T, geo.ROW_B
    hx = h0 * fr[rt, 0] + h1 * fr[rt, 1] + h2 * fr[rt, 2]
    hy = h0 * fr[rb, 0] + h1 * fr[rb, 1] + h2 * fr[rb, 2]
    ix2 = 1.0 / (sx * sx)
    iy2 = 1.0 / (sy * sy)
    ihz = 1.0 / hz
    ihz2 = ihz * ihz
    E = (hx * hx * ix2 + hy * hy * iy2) * ihz2
    if E > e_skip:
        return
    _fast_specular(ld, vd, hd, i, fr, sx, sy, opt_g, opt_f, gv_pre, work, out, hx, hy, hz, E, co)


@njit(cache=True, fastmath=geo.FASTMATH)
def _fast_specular(ld, vd, hd, i, fr, sx, sy, opt_g, opt_f, gv_pre, work, out, hx, hy, hz, E, co):
    """Specular part of basis_grad_fast (kept out of line so the common, skipped path stays small)."""
    l0, l1, l2 = ld[i, 0], ld[i, 1], ld[i, 2]
    v0, v1, v2 = vd[i, 0], vd[i, 1], vd[i, 2]
    h0, h1, h2 = hd[i, 0], hd[i, 1], hd[i, 2]
    ix2 = 1.0 / (sx * sx)
    iy2 = 1.0 / (sy * sy)
    ihz = 1.0 / hz
    ihz2 = ihz * ihz
    D = np.exp(-E) * ihz2 * ihz2 / (np.pi * sx * sy)
    ico = 1.0 / co
    # work[0:5] dlnD, work[5:8] dco, work[10:15] dG, work[15:20] dG1(l), work[20:25] dG1(v)
    for k in range(3):
        rT, rB, rN = geo.ROW_DT + k, geo.ROW_DB + k, geo.ROW_DN + k
        dhx = h0 * fr[rT, 0] + h1 * fr[rT, 1] + h2 * fr[rT, 2]
        dhy = h0 * fr[rB, 0] + h1 * fr[rB, 1] + h2 * fr[rB, 2]
        dhz = h0 * fr[rN, 0] + h1 * fr[rN, 1] + h2 * fr[rN, 2]
        work[5 + k] = v0 * fr[rN, 0] + v1 * fr[rN, 1] + v2 * fr[rN, 2]
        dE = (2.0 * hx * dhx * ix2 + 2.0 * hy * dhy * iy2) * ihz2 - 2.0 * E * dhz * ihz
        work[k] = -dE - 4.0 * dhz * ihz
    work[3] = 2.0 * hx * hx * ix2 * ihz2 - 1.0
    work[4] = 2.0 * hy * hy * iy2 * ihz2 - 1.0
    c = 0.25 * np.pi * ico
    G = 1.0
    for k in range(5):
        work[10 + k] = 0.0
    if opt_g > 0.0:
        gl = g1_dir(l0, l1, l2, fr, sx, sy, work, 15)
        if gv_pre[0] >= 0.0:
            gv = gv_pre[0]
            for k in range(5):
                work[20 + k] = gv_pre[1 + k]
        else:
            gv = g1_dir(v0, v1, v2, fr, sx, sy, work, 20)
        G = gl * gv
        for k in range(5):
            work[10 + k] = work[15 + k] * gv + gl * work[20 + k]
    S = c * D * G
    if opt_f > 0.0:
        lh = l0 * h0 + l1 * h1 + l2 * h2
        w5 = (1.0 - min(max(lh, 0.0), 1.0)) ** 5
    else:
        w5 = 0.0
    out[i, 1] = (1.0 - w5) * S
    out[i, 2] = w5 * S
    for k in range(5):
        dS = S * (work[k] - (work[5 + k] * ico if k < 3 else 0.0)) + c * D * work[10 + k]
        out[i, 8 + k] = (1.0 - w5) * dS
        out[i, 13 + k] = w5 * dS


@njit(cache=True, fastmath=geo.FASTMATH)
def basis_lights(ld, vd, hd, fr, sx, sy, opt_g, opt_f, e_skip, gv_pre, out):
    """`basis_grad_fast` for all lights at once (rows of out (L, 18)), written as one loop
    with no calls inside: a call with array arguments costs reference counting per light,
    which dominated the fit. Same maths line by line (tests hold it to basis_grad)."""
    pi = np.pi
    rn, rt, rb = geo.ROW_N, geo.ROW_T, geo.ROW_B
    N0, N1, N2 = fr[rn, 0], fr[rn, 1], fr[rn, 2]
    T0, T1, T2 = fr[rt, 0], fr[rt, 1], fr[rt, 2]
    B0, B1, B2 = fr[rb, 0], fr[rb, 1], fr[rb, 2]
    ix2 = 1.0 / (sx * sx)
    iy2 = 1.0 / (sy * sy)
    sx2 = sx * sx
    sy2 = sy * sy
    dlnD = np.empty(5)
    dco = np.zeros(5)
    dgw = np.empty((2, 5))
    gw = np.empty(2)
    dG = np.empty(5)
    pre = gv_pre[0] >= 0.0
    for i in range(ld.shape[0]):
        for j in range(18):
            out[i, j] = 0.0
        l0, l1, l2 = ld[i, 0], ld[i, 1], ld[i, 2]
        v0, v1, v2 = vd[i, 0], vd[i, 1], vd[i, 2]
        h0, h1, h2 = hd[i, 0], hd[i, 1], hd[i, 2]
        ci = l0 * N0 + l1 * N1 + l2 * N2
        co = v0 * N0 + v1 * N1 + v2 * N2
        if ci <= 0.0 or co <= 0.0:
            continue
        out[i, 0] = ci
        out[i, 3] = l0 * fr[geo.ROW_DN, 0] + l1 * fr[geo.ROW_DN, 1] + l2 * fr[geo.ROW_DN, 2]
        out[i, 4] = l0 * fr[geo.ROW_DN + 1, 0] + l1 * fr[geo.ROW_DN + 1, 1] + l2 * fr[geo.ROW_DN + 1, 2]
        hz = h0 * N0 + h1 * N1 + h2 * N2
        if hz <= 0.0:
            continue
        hx = h0 * T0 + h1 * T1 + h2 * T2
        hy = h0 * B0 + h1 * B1 + h2 * B2
        ihz = 1.0 / hz
        ihz2 = ihz * ihz
        E = (hx * hx * ix2 + hy * hy * iy2) * ihz2
        if E > e_skip:
            continue
        D = np.exp(-E) * ihz2 * ihz2 / (pi * sx * sy)
        ico = 1.0 / co
        for k in range(3):
            rT, rB, rN = geo.ROW_DT + k, geo.ROW_DB + k, geo.ROW_DN + k
            dhx = h0 * fr[rT, 0] + h1 * fr[rT, 1] + h2 * fr[rT, 2]
            dhy = h0 * fr[rB, 0] + h1 * fr[rB, 1] + h2 * fr[rB, 2]
            dhz = h0 * fr[rN, 0] + h1 * fr[rN, 1] + h2 * fr[rN, 2]
            dco[k] = v0 * fr[rN, 0] + v1 * fr[rN, 1] + v2 * fr[rN, 2]
            dE = (2.0 * hx * dhx * ix2 + 2.0 * hy * dhy * iy2) * ihz2 - 2.0 * E * dhz * ihz
            dlnD[k] = -dE - 4.0 * dhz * ihz
        dlnD[3] = 2.0 * hx * hx * ix2 * ihz2 - 1.0
        dlnD[4] = 2.0 * hy * hy * iy2 * ihz2 - 1.0
        c = 0.25 * pi * ico
        G = 1.0
        for k in range(5):
            dG[k] = 0.0
        if opt_g > 0.0:
            # W07 rational G1 for w = l (which = 0) and w = v (which = 1), unless precomputed
            for which in range(2):
                if which == 1 and pre:
                    gw[1] = gv_pre[0]
                    for k in range(5):
                        dgw[1, k] = gv_pre[1 + k]
                    continue
                if which == 0:
                    w0, w1, w2 = l0, l1, l2
                else:
                    w0, w1, w2 = v0, v1, v2
                wx = w0 * T0 + w1 * T1 + w2 * T2
                wy = w0 * B0 + w1 * B1 + w2 * B2
                wz = w0 * N0 + w1 * N1 + w2 * N2
                for k in range(5):
                    dgw[which, k] = 0.0
                q = sx2 * wx * wx + sy2 * wy * wy
                if wz <= 0.0:
                    gw[which] = 0.0
                    continue
                if q <= 0.0:
                    gw[which] = 1.0
                    continue
                a = wz / np.sqrt(q)
                if a >= _G1_A_MAX:
                    gw[which] = 1.0
                    continue
                num = 3.535 * a + 2.181 * a * a
                den = 1.0 + 2.276 * a + 2.577 * a * a
                dgda_a = a * ((3.535 + 4.362 * a) * den - num * (2.276 + 5.154 * a)) / (den * den)
                iq = 1.0 / q
                iwz = 1.0 / wz
                for k in range(3):
                    rT, rB, rN = geo.ROW_DT + k, geo.ROW_DB + k, geo.ROW_DN + k
                    dwx = w0 * fr[rT, 0] + w1 * fr[rT, 1] + w2 * fr[rT, 2]
                    dwy = w0 * fr[rB, 0] + w1 * fr[rB, 1] + w2 * fr[rB, 2]
                    dwz = w0 * fr[rN, 0] + w1 * fr[rN, 1] + w2 * fr[rN, 2]
                    dq = 2.0 * sx2 * wx * dwx + 2.0 * sy2 * wy * dwy
                    dgw[which, k] = dgda_a * (dwz * iwz - 0.5 * dq * iq)
                dgw[which, 3] = -dgda_a * sx2 * wx * wx * iq
                dgw[which, 4] = -dgda_a * sy2 * wy * wy * iq
                gw[which] = num / den
            G = gw[0] * gw[1]
            for k in range(5):
                dG[k] = dgw[0, k] * gw[1] + gw[0] * dgw[1, k]
        S = c * D * G
        if opt_f > 0.0:
            lh = l0 * h0 + l1 * h1 + l2 * h2
            w5 = (1.0 - min(max(lh, 0.0), 1.0)) ** 5
        else:
            w5 = 0.0
        out[i, 1] = (1.0 - w5) * S
        out[i, 2] = w5 * S
        for k in range(5):
            dS = S * (dlnD[k] - dco[k] * ico) + c * D * dG[k]
            out[i, 8 + k] = (1.0 - w5) * dS
            out[i, 13 + k] = w5 * dS


# --- structure-of-arrays form for the fit (takigi.fit.kernel) ----------------------------
# The same maths as basis_lights, arranged for SIMD: lights are the inner, branch-free loop
# (masks are selects), the frame is held in registers (geo.frame_tuple), exp is
# geo.exp_neg. Outputs are rows (geo.RW_*) of S = pi D G / (4 v.N), the specular term
# without Fresnel; with Schlick F the fit's basis is B = (1 - w) S, C = w S with the
# per-light weight w of `fresnel_row` (l.h does not depend on the texel's parameters).

@njit(cache=True, fastmath=geo.FASTMATH)
def fresnel_row(ld, hd, opt_f, out):
    """Schlick weight w = (1 - clamp(l.h, 0, 1))^5 per light into out (L,) (0 if opt_f == 0)."""
    for i in range(ld.shape[0]):
        lh = ld[i, 0] * hd[i, 0] + ld[i, 1] * hd[i, 1] + ld[i, 2] * hd[i, 2]
        out[i] = (1.0 - min(max(lh, 0.0), 1.0)) ** 5 if opt_f > 0.0 else 0.0


@njit(cache=True, fastmath=geo.FASTMATH, inline="always", error_model="numpy")
def _g1_value(wx, wy, wz, sx2, sy2):
    """W07 eq. (27) rational G1 (as g1_dir) from local coordinates; branch-free."""
    q = max(sx2 * wx * wx + sy2 * wy * wy, 1e-300)
    a = wz / np.sqrt(q)
    g = (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a)
    g = 1.0 if a >= _G1_A_MAX else g
    return g if wz > 0.0 else 0.0


@njit(cache=True, fastmath=geo.FASTMATH, inline="always", error_model="numpy")
def _g1_grad_soa(w0, w1, w2, F, sx2, sy2):
    """W07 rational G1 of direction w and its derivatives in (a, b, psi, log sx, log sy)
    (the maths of g1_dir), branch-free, frame F = geo.frame_tuple(fr)."""
    wx = w0 * F[3] + w1 * F[4] + w2 * F[5]
    wy = w0 * F[6] + w1 * F[7] + w2 * F[8]
    wz = w0 * F[0] + w1 * F[1] + w2 * F[2]
    q = max(sx2 * wx * wx + sy2 * wy * wy, 1e-300)
    iq = 1.0 / q
    a = wz * np.sqrt(iq)
    num = 3.535 * a + 2.181 * a * a
    den = 1.0 + 2.276 * a + 2.577 * a * a
    iden = 1.0 / den
    g = num * iden
    dgda_a = a * ((3.535 + 4.362 * a) * den - num * (2.276 + 5.154 * a)) * iden * iden
    use = wz > 0.0 and a < _G1_A_MAX
    dgda_a = dgda_a if use else 0.0
    g = g if use else (1.0 if wz > 0.0 else 0.0)
    iwz = 1.0 / (wz if wz > 0.0 else 1.0)
    # rows of the frame derivatives in F: dN_k at 9 + 3k, dT_k at 18 + 3k, dB_k at 27 + 3k
    dwx0 = w0 * F[18] + w1 * F[19] + w2 * F[20]
    dwx1 = w0 * F[21] + w1 * F[22] + w2 * F[23]
    dwx2 = w0 * F[24] + w1 * F[25] + w2 * F[26]
    dwy0 = w0 * F[27] + w1 * F[28] + w2 * F[29]
    dwy1 = w0 * F[30] + w1 * F[31] + w2 * F[32]
    dwy2 = w0 * F[33] + w1 * F[34] + w2 * F[35]
    dwz0 = w0 * F[9] + w1 * F[10] + w2 * F[11]
    dwz1 = w0 * F[12] + w1 * F[13] + w2 * F[14]
    dwz2 = w0 * F[15] + w1 * F[16] + w2 * F[17]
    cx = sx2 * wx * iq
    cy = sy2 * wy * iq
    d0 = dgda_a * (dwz0 * iwz - (cx * dwx0 + cy * dwy0))
    d1 = dgda_a * (dwz1 * iwz - (cx * dwx1 + cy * dwy1))
    d2 = dgda_a * (dwz2 * iwz - (cx * dwx2 + cy * dwy2))
    d3 = -dgda_a * cx * wx
    d4 = -dgda_a * cy * wy
    return g, d0, d1, d2, d3, d4


@njit(cache=True, fastmath=geo.FASTMATH, inline="always", error_model="numpy")
def _spec_grad_light(l0, l1, l2, v0, v1, v2, h0, h1, h2, F, sx, sy, ix2, iy2, cnorm, e_skip, opt_g,
                     gv, dgv0, dgv1, dgv2, dgv3, dgv4):
    """One light of spec_rows with derivatives: (A, S, dA/da, dA/db, dS(5)); G1(v) given."""
    ci = l0 * F[0] + l1 * F[1] + l2 * F[2]
    co = v0 * F[0] + v1 * F[1] + v2 * F[2]
    hz = h0 * F[0] + h1 * F[1] + h2 * F[2]
    hx = h0 * F[3] + h1 * F[4] + h2 * F[5]
    hy = h0 * F[6] + h1 * F[7] + h2 * F[8]
    lit = ci > 0.0 and co > 0.0
    dci0 = l0 * F[9] + l1 * F[10] + l2 * F[11]
    dci1 = l0 * F[12] + l1 * F[13] + l2 * F[14]
    ihz = 1.0 / (hz if hz > 0.0 else 1.0)
    ihz2 = ihz * ihz
    ex2 = hx * hx * ix2 * ihz2
    ey2 = hy * hy * iy2 * ihz2
    E = ex2 + ey2
    inl = lit and hz > 0.0 and E <= e_skip
    D = geo.exp_neg(E) * ihz2 * ihz2 * cnorm            # cnorm = 1 / (pi sx sy)
    ico = 1.0 / (co if co > 0.0 else 1.0)
    c = 0.25 * np.pi * ico
    # d/da, d/db, d/dpsi of hx, hy, hz (frame derivative rows) and of co
    dhx0 = h0 * F[18] + h1 * F[19] + h2 * F[20]
    dhx1 = h0 * F[21] + h1 * F[22] + h2 * F[23]
    dhx2 = h0 * F[24] + h1 * F[25] + h2 * F[26]
    dhy0 = h0 * F[27] + h1 * F[28] + h2 * F[29]
    dhy1 = h0 * F[30] + h1 * F[31] + h2 * F[32]
    dhy2 = h0 * F[33] + h1 * F[34] + h2 * F[35]
    dhz0 = h0 * F[9] + h1 * F[10] + h2 * F[11]
    dhz1 = h0 * F[12] + h1 * F[13] + h2 * F[14]
    dhz2 = h0 * F[15] + h1 * F[16] + h2 * F[17]
    dco0 = v0 * F[9] + v1 * F[10] + v2 * F[11]
    dco1 = v0 * F[12] + v1 * F[13] + v2 * F[14]
    dco2 = v0 * F[15] + v1 * F[16] + v2 * F[17]
    px = 2.0 * hx * ix2 * ihz2
    py = 2.0 * hy * iy2 * ihz2
    q = (2.0 * E - 4.0) * ihz
    # dlnD_k = -dE_k - 4 dhz_k / hz, dE_k = px dhx_k + py dhy_k - 2 E dhz_k / hz
    dl0 = q * dhz0 - (px * dhx0 + py * dhy0)
    dl1 = q * dhz1 - (px * dhx1 + py * dhy1)
    dl2 = q * dhz2 - (px * dhx2 + py * dhy2)
    dl3 = 2.0 * ex2 - 1.0
    dl4 = 2.0 * ey2 - 1.0
    if opt_g > 0.0:
        gl, dgl0, dgl1, dgl2, dgl3, dgl4 = _g1_grad_soa(l0, l1, l2, F, sx * sx, sy * sy)
    else:
        gl, dgl0, dgl1, dgl2, dgl3, dgl4 = 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    G = gl * gv
    S = c * D * G
    cD = c * D
    dS0 = S * (dl0 - dco0 * ico) + cD * (dgl0 * gv + gl * dgv0)
    dS1 = S * (dl1 - dco1 * ico) + cD * (dgl1 * gv + gl * dgv1)
    dS2 = S * (dl2 - dco2 * ico) + cD * (dgl2 * gv + gl * dgv2)
    dS3 = S * dl3 + cD * (dgl3 * gv + gl * dgv3)
    dS4 = S * dl4 + cD * (dgl4 * gv + gl * dgv4)
    if not inl:
        S, dS0, dS1, dS2, dS3, dS4 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if not lit:
        ci, dci0, dci1 = 0.0, 0.0, 0.0
    return ci, S, dci0, dci1, dS0, dS1, dS2, dS3, dS4


# W07 eq. (27) written in (w_z, s) with s = sqrt(q), a = w_z / s, so that G1, its derivative
# and 1/h_z share one division per light (the fast path of spec_rows):
#   G1 = (C1 wz s + C2 wz^2) / D',  D' = q + D1 wz s + D2 wz^2,
#   dG1/dtheta = K (2 q dwz - wz dq),  K = (C1 q + 2 C2 wz s + E2 wz^2) / (2 s D'^2),
# from n'd - n d' = C1 + 2 C2 a + (C2 D1 - C1 D2) a^2 for n = C1 a + C2 a^2, d = 1 + D1 a + D2 a^2.
_C1, _C2, _D1, _D2 = 3.535, 2.181, 2.276, 2.577
_E2 = _C2 * _D1 - _C1 * _D2


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _fixed_view_setup(gs, fr, sx, sy):
    """The per-evaluation scalars of _rows_fixed_view (and its float32 twin): the frame
    rotation rates, 1/sigma^2, sigma^2, the constant view's v.N derivatives and the
    S and D prefactors."""
    F = geo.frame_tuple(fr)
    # mu_k = dN_k . T, nu_k = dN_k . B, alpha_k = dT_k . B  (k = a, b, psi; dN_psi = 0)
    m0 = F[9] * F[3] + F[10] * F[4] + F[11] * F[5]
    m1 = F[12] * F[3] + F[13] * F[4] + F[14] * F[5]
    n0 = F[9] * F[6] + F[10] * F[7] + F[11] * F[8]
    n1 = F[12] * F[6] + F[13] * F[7] + F[14] * F[8]
    al0 = F[18] * F[6] + F[19] * F[7] + F[20] * F[8]
    al1 = F[21] * F[6] + F[22] * F[7] + F[23] * F[8]
    al2 = F[24] * F[6] + F[25] * F[7] + F[26] * F[8]
    cnorm = 1.0 / (np.pi * sx * sy)
    v0, v1, v2 = gs[3, 0], gs[4, 0], gs[5, 0]
    co = v0 * F[0] + v1 * F[1] + v2 * F[2]
    vx = v0 * F[3] + v1 * F[4] + v2 * F[5]
    vy = v0 * F[6] + v1 * F[7] + v2 * F[8]
    ico = 1.0 / co if co > 0.0 else 0.0
    dco0 = (m0 * vx + n0 * vy) * ico
    dco1 = (m1 * vx + n1 * vy) * ico
    kD = 0.25 * np.pi * ico * cnorm               # c D = kD exp(-E) / hz^4
    return (m0, m1, n0, n1, al0, al1, al2, 1.0 / (sx * sx), 1.0 / (sy * sy), sx * sx, sy * sy, dco0, dco1, kD,
            co > 0.0)


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _fixed_view_scalars(gs, fr, sx, sy, e_skip, gv_pre):
    """The scalars _fixed_view_grad_loop reads (float64): _fixed_view_setup's, G1(v) and its
    derivatives (gv_pre), the exponent cut-off, and whether the camera sees the texel."""
    m0, m1, n0, n1, al0, al1, al2, ix2, iy2, sx2, sy2, dco0, dco1, kD, cop = _fixed_view_setup(gs, fr, sx, sy)
    return (m0, m1, n0, n1, al0, al1, al2, ix2, iy2, sx2, sy2, dco0, dco1, kD, gv_pre[0], gv_pre[1], gv_pre[2],
            gv_pre[3], gv_pre[4], gv_pre[5], float(e_skip), cop)


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _rows_fixed_view(gs, fr, sx, sy, e_skip, gv_pre, out, grad, zmin=None):
    """spec_rows for the common case: Smith G on and a fixed camera (G1(v), v.N constant).
    zmin (with grad): the lights' running minimum z, to skip the Smith term on the leading
    lights where it is 1 (_fixed_view_grad_loop); None: the full loop on every light.

    Derivatives of local coordinates come from the frame's own rotation: with
    dN = mu T + nu B, dT = alpha B - mu N, dB = -alpha T - nu N (orthonormality), a direction
    with local coordinates (x_T, x_B, x_N) has d x_N = mu x_T + nu x_B,
    d x_T = alpha x_B - mu x_N, d x_B = -alpha x_T - nu x_N: 6 dot products per light
    instead of 24. Same maths as basis_lights otherwise."""
    F = geo.frame_tuple(fr)
    sc = _fixed_view_scalars(gs, fr, sx, sy, e_skip, gv_pre)
    if grad:
        if zmin is None:
            _fixed_view_grad_loop(gs, (F[0], F[1], F[2], F[3], F[4], F[5], F[6], F[7], F[8]), sc, _K64, out)
        else:
            _fixed_view_grad_loop(gs, (F[0], F[1], F[2], F[3], F[4], F[5], F[6], F[7], F[8]), sc, _K64, out, zmin,
                                  g1_cut(sx, sy))
        return
    ix2, iy2, sx2, sy2, kD, gv, cop = sc[7], sc[8], sc[9], sc[10], sc[13], sc[14], sc[21]
    L = gs.shape[1]
    kS = kD * gv                                  # S = kS exp(-E) G1(l) / hz^4
    lx_, ly_, lz_ = gs[0], gs[1], gs[2]
    hx_, hy_, hz_ = gs[6], gs[7], gs[8]
    rA, rS = out[geo.RW_A], out[geo.RW_S]
    for i in range(L):
        l0, l1, l2 = lx_[i], ly_[i], lz_[i]
        h0, h1, h2 = hx_[i], hy_[i], hz_[i]
        ci = l0 * F[0] + l1 * F[1] + l2 * F[2]
        lx = l0 * F[3] + l1 * F[4] + l2 * F[5]
        ly = l0 * F[6] + l1 * F[7] + l2 * F[8]
        hz = h0 * F[0] + h1 * F[1] + h2 * F[2]
        hx = h0 * F[3] + h1 * F[4] + h2 * F[5]
        hy = h0 * F[6] + h1 * F[7] + h2 * F[8]
        lit = ci > 0.0 and cop
        hzs = hz if hz > 0.0 else 1.0
        q = max(sx2 * lx * lx + sy2 * ly * ly, 1e-300)
        s = np.sqrt(q)
        cz = ci if ci > 0.0 else 0.0
        Dp = q + _D1 * cz * s + _D2 * cz * cz
        R = 1.0 / (Dp * hzs * hzs)                 # the one division
        ihz2 = R * Dp
        gl = (_C1 * cz * s + _C2 * cz * cz) * R * hzs * hzs
        gl = 1.0 if cz >= _G1_A_MAX * s else gl
        E = (hx * hx * ix2 + hy * hy * iy2) * ihz2
        inl = lit and hz > 0.0 and E <= e_skip
        S = kS * geo.exp_neg(E) * ihz2 * ihz2 * gl
        rA[i] = ci if lit else 0.0
        rS[i] = S if inl else 0.0


_F32 = np.float32
# the constants of _fixed_view_grad_loop: 0, 1, 2, 4, 1/2, the floor of q, C1, C2, D1, D2, E2,
# the G1 cut-off; float64 and float32 (whose floor is 1e-30: 1e-300 is 0 there)
_K64 = (0.0, 1.0, 2.0, 4.0, 0.5, 1e-300, _C1, _C2, _D1, _D2, _E2, _G1_A_MAX)
_K32 = tuple(_F32(c) for c in (0.0, 1.0, 2.0, 4.0, 0.5, 1e-30, _C1, _C2, _D1, _D2, _E2, _G1_A_MAX))


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def g1_cut(sx, sy):
    """(cos a, sin a) of the angle a from the normal within which every light has G1(l) = 1
    for lobe widths sx, sy: W07's cut-off a_l = cos / (sigma(phi) sin) >= 1.6 holds where
    cot(theta) >= 1.6 max(sx, sy), since sigma(phi) = sqrt(sx^2 cos^2 + sy^2 sin^2) <= max."""
    t = _G1_A_MAX * max(sx, sy) * (1.0 + G1_SIGMA_MARGIN)       # cot a
    r = 1.0 / np.sqrt(1.0 + t * t)
    return t * r, r


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy", inline="always")
def _fixed_view_grad_loop(gs, F, sc, k, out, zmin=None, cut=(2.0, 0.0)):
    """The loop of _rows_fixed_view with derivatives, written once for both precisions: the
    light geometry gs, the frame F (its first 9 entries), the per-evaluation scalars sc
    (_fixed_view_scalars) and the constants k (_K64 / _K32) are all float64 or all float32,
    and numba compiles one loop for each (inlined, so that the constants fold).

    zmin (optional): the running minimum of the lights' z (kernel.light_zmin); cut = (cos,
    sin) of the angle a from N within which every light has G1(l) = 1 (g1_cut). The leading
    lights within a - (N's tilt) of the zenith, and so within a of N (g1_free_prefix, rounded
    down to whole vectors), take the loop without the Smith term (G1 = 1, dG1 = 0: what the
    full loop computes there, W07's cut-off), the rest the full loop; the same values up to
    rounding (tests/fit/test_kernel_mixed.py). A fit orders its lights by falling z
    (fitlights.fit_order), so that the prefix is as long as the light set allows: on the
    bench tile 1.13x less LM time (docs/fit.md, "Speed against scipy")."""
    L = gs.shape[1]
    n = 0
    if zmin is not None:
        n = g1_free_prefix(zmin, np.float64(F[2]), cut[0], cut[1])
        n -= n % G1_BLOCK       # whole vectors: the run's vector loop has no scalar remainder
    if n > 0:
        _grad_run(gs, F, sc, k, out, 0, n, False)
    _grad_run(gs, F, sc, k, out, n, L, True)


@njit(cache=True, error_model="numpy")
def g1_free_prefix(zmin, nz, ca, sa):
    """How many leading lights are within the angle a (cos ca, sin sa) of the normal, whose z
    is nz: those with z >= cos(a - tilt) (tilt = angle(N, zenith); angle(l, N) <= angle(l,
    zenith) + tilt), by bisection on the running minimum zmin of the lights' z; 0 where a
    <= tilt. The threshold carries G1_COS_EPS for rounding."""
    st = np.sqrt(max(0.0, 1.0 - nz * nz))
    if ca > nz:             # a < tilt
        return 0
    thr = ca * nz + sa * st + G1_COS_EPS      # cos(a - tilt)
    lo = 0
    hi = zmin.shape[0]
    while lo < hi:          # first index with zmin < thr (zmin does not increase)
        mid = (lo + hi) >> 1
        if zmin[mid] >= thr:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy", inline="always")
def _tangent_rates(m0, m1, n0, n1, al0, al1, al2, xt, xb, xn):
    """d x_T / d(a, b, psi) and d x_B / d(a, b, psi) of a direction with local coordinates
    (x_T, x_B, x_N), from the frame's rotation rates (_rows_fixed_view): d x_T = alpha x_B -
    mu x_N, d x_B = -alpha x_T - nu x_N (mu, nu zero for psi)."""
    return (al0 * xb - m0 * xn, al1 * xb - m1 * xn, al2 * xb, -al0 * xt - n0 * xn, -al1 * xt - n1 * xn,
            -al2 * xt)


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _grad_run(gs, F, sc, k, out, i0, i1, smith):
    """Lights i0..i1-1 of _fixed_view_grad_loop; smith False: G1(l) = 1 on all of them (the
    caller knows), its terms left out."""
    m0, m1, n0, n1, al0, al1, al2, ix2, iy2, sx2, sy2, dco0, dco1, kD, gv, dgv0, dgv1, dgv2, dgv3, dgv4, esk, cop = sc
    zero, one, two, four, half, tiny, c1, c2, d1, d2, e2, gmax = k
    # slices, so that the index is a counter from 0 (no negative-index wraparound code,
    # which would keep the loop scalar)
    lx_, ly_, lz_ = gs[0, i0:i1], gs[1, i0:i1], gs[2, i0:i1]
    hx_, hy_, hz_ = gs[6, i0:i1], gs[7, i0:i1], gs[8, i0:i1]
    rA, rS = out[geo.RW_A, i0:i1], out[geo.RW_S, i0:i1]
    ra0, ra1 = out[geo.RW_DA, i0:i1], out[geo.RW_DA + 1, i0:i1]
    rs0, rs1, rs2, rs3, rs4 = (out[geo.RW_DS, i0:i1], out[geo.RW_DS + 1, i0:i1], out[geo.RW_DS + 2, i0:i1],
                               out[geo.RW_DS + 3, i0:i1], out[geo.RW_DS + 4, i0:i1])
    for i in range(i1 - i0):
        l0, l1, l2 = lx_[i], ly_[i], lz_[i]
        h0, h1, h2 = hx_[i], hy_[i], hz_[i]
        ci = l0 * F[0] + l1 * F[1] + l2 * F[2]
        lx = l0 * F[3] + l1 * F[4] + l2 * F[5]
        ly = l0 * F[6] + l1 * F[7] + l2 * F[8]
        hz = h0 * F[0] + h1 * F[1] + h2 * F[2]
        hx = h0 * F[3] + h1 * F[4] + h2 * F[5]
        hy = h0 * F[6] + h1 * F[7] + h2 * F[8]
        lit = ci > zero and cop
        dci0 = m0 * lx + n0 * ly
        dci1 = m1 * lx + n1 * ly
        hzs = hz if hz > zero else one
        if smith:
            q = max(sx2 * lx * lx + sy2 * ly * ly, tiny)
            s = np.sqrt(q)
            cz = ci if ci > zero else zero
            Dp = q + d1 * cz * s + d2 * cz * cz
            R = one / (s * Dp * Dp * hzs)
            ihz = R * s * Dp * Dp
            full = cz >= gmax * s
            gl = (c1 * cz * s + c2 * cz * cz) * R * s * Dp * hzs
            K = half * (c1 * q + two * c2 * cz * s + e2 * cz * cz) * R * hzs
            gl = one if full else gl
            K = zero if full else K
            dlx0, dlx1, dlx2, dly0, dly1, dly2 = _tangent_rates(m0, m1, n0, n1, al0, al1, al2, lx, ly, ci)
            ux = two * sx2 * lx
            uy = two * sy2 * ly
            dgl0 = K * (two * q * dci0 - cz * (ux * dlx0 + uy * dly0))
            dgl1 = K * (two * q * dci1 - cz * (ux * dlx1 + uy * dly1))
            dgl2 = -K * cz * (ux * dlx2 + uy * dly2)
            dgl3 = -K * cz * ux * lx
            dgl4 = -K * cz * uy * ly
        else:
            ihz = one / hzs
            gl = one
            dgl0 = dgl1 = dgl2 = dgl3 = dgl4 = zero
        ihz2 = ihz * ihz
        ex2 = hx * hx * ix2 * ihz2
        ey2 = hy * hy * iy2 * ihz2
        E = ex2 + ey2
        inl = lit and hz > zero and E <= esk
        cD = kD * geo.exp_neg_t(E) * ihz2 * ihz2
        dhz0 = m0 * hx + n0 * hy
        dhz1 = m1 * hx + n1 * hy
        dhx0, dhx1, dhx2, dhy0, dhy1, dhy2 = _tangent_rates(m0, m1, n0, n1, al0, al1, al2, hx, hy, hz)
        px = two * hx * ix2 * ihz2
        py = two * hy * iy2 * ihz2
        qq = (two * E - four) * ihz
        S = cD * gl * gv
        if smith:
            dS0 = S * (qq * dhz0 - (px * dhx0 + py * dhy0) - dco0) + cD * (dgl0 * gv + gl * dgv0)
            dS1 = S * (qq * dhz1 - (px * dhx1 + py * dhy1) - dco1) + cD * (dgl1 * gv + gl * dgv1)
            dS2 = -S * (px * dhx2 + py * dhy2) + cD * (dgl2 * gv + gl * dgv2)
            dS3 = S * (two * ex2 - one) + cD * (dgl3 * gv + gl * dgv3)
            dS4 = S * (two * ey2 - one) + cD * (dgl4 * gv + gl * dgv4)
        else:
            dS0 = S * (qq * dhz0 - (px * dhx0 + py * dhy0) - dco0) + cD * dgv0
            dS1 = S * (qq * dhz1 - (px * dhx1 + py * dhy1) - dco1) + cD * dgv1
            dS2 = -S * (px * dhx2 + py * dhy2) + cD * dgv2
            dS3 = S * (two * ex2 - one) + cD * dgv3
            dS4 = S * (two * ey2 - one) + cD * dgv4
        if not inl:
            S, dS0, dS1, dS2, dS3, dS4 = zero, zero, zero, zero, zero, zero
        if not lit:
            ci, dci0, dci1 = zero, zero, zero
        rA[i], rS[i], ra0[i], ra1[i] = ci, S, dci0, dci1
        rs0[i], rs1[i], rs2[i], rs3[i], rs4[i] = dS0, dS1, dS2, dS3, dS4


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def rows_fixed_view_f32(gs32, fr, sx, sy, e_skip, gv_pre, out32, zmin=None):
    """_rows_fixed_view with derivatives, in float32: gs32 (9, L) float32 light geometry,
    out32 (geo.ROWS_GRAD, L) float32. The same loop (_fixed_view_grad_loop) on float32
    scalars (computed in float64 by _fixed_view_setup, then rounded): every operation in it
    is float32, so AVX2 runs 8 lights per vector instead of 4. For the fit's mixed-precision
    LM (takigi.fit.kernel.lm_texel_mixed), which uses these rows for its steps and the
    float64 rows for its reported cost. Tests hold it to _rows_fixed_view. zmin: the running
    minimum of the lights' z (kernel.light_zmin), to skip the Smith term on the leading lights where
    it is 1 (_fixed_view_grad_loop); None: the full loop on every light."""
    F = geo.frame_tuple(fr)
    F32 = (_F32(F[0]), _F32(F[1]), _F32(F[2]), _F32(F[3]), _F32(F[4]), _F32(F[5]), _F32(F[6]), _F32(F[7]),
           _F32(F[8]))
    sc = _fixed_view_scalars(gs32, fr, sx, sy, e_skip, gv_pre)
    sc32 = (_F32(sc[0]), _F32(sc[1]), _F32(sc[2]), _F32(sc[3]), _F32(sc[4]), _F32(sc[5]), _F32(sc[6]),
            _F32(sc[7]), _F32(sc[8]), _F32(sc[9]), _F32(sc[10]), _F32(sc[11]), _F32(sc[12]), _F32(sc[13]),
            _F32(sc[14]), _F32(sc[15]), _F32(sc[16]), _F32(sc[17]), _F32(sc[18]), _F32(sc[19]), _F32(sc[20]),
            sc[21])
    if zmin is None:
        _fixed_view_grad_loop(gs32, F32, sc32, _K32, out32)
    else:
        _fixed_view_grad_loop(gs32, F32, sc32, _K32, out32, zmin, g1_cut(sx, sy))


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def spec_rows(gs, fr, sx, sy, opt_g, e_skip, gv_pre, out, grad, zmin=None):
    """SoA basis for all lights: gs (9, L) light geometry (geo.light_soa), frame fr from
    geo.frame_grad; out rows geo.RW_*: A, S (and with grad, dA/da, dA/db, dS (5)).
    gv_pre as in basis_lights (gv_pre[0] >= 0: G1(v) and its derivatives precomputed, a
    fixed camera). Lights with E > e_skip (<= geo.EXP_NEG_MAX) get S = 0, as basis_lights.
    Tests hold it to basis_lights (B + C = S, dB + dC = dS). zmin: the lights' running
    minimum z (kernel.light_zmin), used on the fixed-camera path with grad (_rows_fixed_view)."""
    if opt_g > 0.0 and gv_pre[0] >= 0.0:
        _rows_fixed_view(gs, fr, sx, sy, e_skip, gv_pre, out, grad, zmin)
        return
    F = geo.frame_tuple(fr)
    L = gs.shape[1]
    ix2 = 1.0 / (sx * sx)
    iy2 = 1.0 / (sy * sy)
    sx2 = sx * sx
    sy2 = sy * sy
    cnorm = 1.0 / (np.pi * sx * sy)
    pre = gv_pre[0] >= 0.0 or opt_g <= 0.0
    if opt_g > 0.0 and gv_pre[0] >= 0.0:
        gv, dgv0, dgv1, dgv2, dgv3, dgv4 = gv_pre[0], gv_pre[1], gv_pre[2], gv_pre[3], gv_pre[4], gv_pre[5]
    else:
        gv, dgv0, dgv1, dgv2, dgv3, dgv4 = 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    lx, ly, lz = gs[0], gs[1], gs[2]
    vx, vy, vz = gs[3], gs[4], gs[5]
    hx_, hy_, hz_ = gs[6], gs[7], gs[8]
    rA, rS = out[geo.RW_A], out[geo.RW_S]
    if not grad:
        for i in range(L):
            l0, l1, l2 = lx[i], ly[i], lz[i]
            v0, v1, v2 = vx[i], vy[i], vz[i]
            h0, h1, h2 = hx_[i], hy_[i], hz_[i]
            ci = l0 * F[0] + l1 * F[1] + l2 * F[2]
            co = v0 * F[0] + v1 * F[1] + v2 * F[2]
            hz = h0 * F[0] + h1 * F[1] + h2 * F[2]
            hx = h0 * F[3] + h1 * F[4] + h2 * F[5]
            hy = h0 * F[6] + h1 * F[7] + h2 * F[8]
            lit = ci > 0.0 and co > 0.0
            ihz = 1.0 / (hz if hz > 0.0 else 1.0)
            ihz2 = ihz * ihz
            E = (hx * hx * ix2 + hy * hy * iy2) * ihz2
            inl = lit and hz > 0.0 and E <= e_skip
            G = 1.0
            if opt_g > 0.0:
                G = _g1_value(l0 * F[3] + l1 * F[4] + l2 * F[5], l0 * F[6] + l1 * F[7] + l2 * F[8], ci, sx2, sy2)
                if pre:
                    G *= gv
                else:
                    G *= _g1_value(v0 * F[3] + v1 * F[4] + v2 * F[5], v0 * F[6] + v1 * F[7] + v2 * F[8], co,
                                   sx2, sy2)
            S = 0.25 * np.pi / (co if co > 0.0 else 1.0) * geo.exp_neg(E) * ihz2 * ihz2 * cnorm * G
            rA[i] = ci if lit else 0.0
            rS[i] = S if inl else 0.0
        return
    ra0, ra1 = out[geo.RW_DA], out[geo.RW_DA + 1]
    rs0, rs1, rs2, rs3, rs4 = (out[geo.RW_DS], out[geo.RW_DS + 1], out[geo.RW_DS + 2], out[geo.RW_DS + 3],
                               out[geo.RW_DS + 4])
    if pre:
        for i in range(L):
            A, S, a0, a1, s0, s1, s2, s3, s4 = _spec_grad_light(
                lx[i], ly[i], lz[i], vx[i], vy[i], vz[i], hx_[i], hy_[i], hz_[i], F, sx, sy, ix2, iy2, cnorm,
                e_skip, opt_g, gv, dgv0, dgv1, dgv2, dgv3, dgv4)
            rA[i], rS[i], ra0[i], ra1[i] = A, S, a0, a1
            rs0[i], rs1[i], rs2[i], rs3[i], rs4[i] = s0, s1, s2, s3, s4
    else:
        for i in range(L):
            g, d0, d1, d2, d3, d4 = _g1_grad_soa(vx[i], vy[i], vz[i], F, sx2, sy2)
            A, S, a0, a1, s0, s1, s2, s3, s4 = _spec_grad_light(
                lx[i], ly[i], lz[i], vx[i], vy[i], vz[i], hx_[i], hy_[i], hz_[i], F, sx, sy, ix2, iy2, cnorm,
                e_skip, opt_g, g, d0, d1, d2, d3, d4)
            rA[i], rS[i], ra0[i], ra1[i] = A, S, a0, a1
            rs0[i], rs1[i], rs2[i], rs3[i], rs4[i] = s0, s1, s2, s3, s4
