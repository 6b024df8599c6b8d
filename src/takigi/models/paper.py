"""`paper`: equation (1) of Tanaka et al. (METHOD.md section 2), as the paper writes it.

Source: Tanaka, Wakita, Hachimura, Tanaka, "Reproducing Takigi Noh by anisotropic
reflectance rendering of woven fabrics under dynamic lighting", section 3.2, eq. (1),
which cites Ashikhmin, Premoze and Shirley, "A microfacet-based BRDF generator",
SIGGRAPH 2000:

    R = rho_d cos(theta_i) + rho_s D / (cos(theta_i) cos(theta_r))
    D = exp(-tan^2(theta_h) (cos^2(phi_h) / sigma_x^2 + sin^2(phi_h) / sigma_y^2))

Convention (docs/conventions.md, docs/models.md): the value of eq. (1) *is* the
reflectance factor R = pi f_r cos(theta_i) that the OGM measures relative to the white
board; the paper fits eq. (1) directly to those normalised measurements. Angles are taken
about the micro-facet normal N: cos(theta_i) = l.N, cos(theta_r) = v.N, and (theta_h,
phi_h) are the half vector's angles in the lobe frame (T, B, N) of takigi.models.geometry.

Guard at grazing angles (the paper gives none): R = 0 where l.N <= 0 or v.N <= 0 (light or
camera below the facet), and the specular denominator uses max(cos, COS_MIN) with
COS_MIN = 0.05 (87.13 degrees), just past the OGM's largest elevation of 87 degrees
(cos 87 = 0.0523), so measured OGM geometry over a flat texel is never clamped and
1/cos never exceeds 20.

Implied BRDF: f_r = rho_d / pi + rho_s D / (pi cos^2(theta_i) cos(theta_r)) -- not
reciprocal and not energy-bounded; this module exists to reproduce the paper.

Lobe mass in slope space (for the pyramid, issue 4): D is an unnormalised Gaussian in the
lobe-frame slopes (hx/hz, hy/hz), whose integral over the slope plane is
pi sigma_x sigma_y, so the mass of the specular lobe is  MASS_CONSTANT * rho_s sigma_x
sigma_y  with MASS_CONSTANT = pi (per colour channel).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from takigi.models import geometry as geo

NAME = "paper"
MODEL_ID = 0
COS_MIN = 0.05
MASS_CONSTANT = np.pi
DEFAULT_OPTIONS: dict = {}


def lobe_mass(rho_s, sigma_x, sigma_y):
    """Slope-space mass of the specular lobe: pi rho_s sigma_x sigma_y (per channel)."""
    return MASS_CONSTANT * np.asarray(rho_s) * (np.asarray(sigma_x) * np.asarray(sigma_y))[..., None]


def distribution(h_local, sigma_x, sigma_y):
    """The paper's D for half vectors given in lobe-frame coordinates (..., 3)."""
    hx, hy, hz = h_local[..., 0], h_local[..., 1], h_local[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        tan2 = (hx * hx + hy * hy) / (hz * hz)
        phi = np.arctan2(hy, hx)
        d = np.exp(-tan2 * (np.cos(phi) ** 2 / sigma_x ** 2 + np.sin(phi) ** 2 / sigma_y ** 2))
    return np.where(hz > 0, d, 0.0)


def reflectance(light, view, normal, psi, sigma_x, sigma_y, rho_d, rho_s, **options):
    """Reflectance factor R (..., 3) of eq. (1); inputs broadcast (module docstring)."""
    if options:
        raise TypeError(f"model 'paper' takes no options, got {sorted(options)}")
    l = np.asarray(light, dtype=np.float64)
    v = np.asarray(view, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    t, b = geo.tangent_frame(n, psi)
    h = geo.half_vector(l, v)
    hl = np.stack(geo.local(h, t, b, n), axis=-1)
    ci = geo.dot3(l, n)
    co = geo.dot3(v, n)
    sx = np.asarray(sigma_x, dtype=np.float64)
    sy = np.asarray(sigma_y, dtype=np.float64)
    d = distribution(hl, sx, sy)
    spec = d / (np.maximum(ci, COS_MIN) * np.maximum(co, COS_MIN))
    lit = (ci > 0) & (co > 0)
    r = (np.asarray(rho_d) * np.where(lit, ci, 0.0)[..., None]
         + np.asarray(rho_s) * np.where(lit, spec, 0.0)[..., None])
    return r


@njit(cache=True, fastmath=geo.FASTMATH)
def basis_grad(l, v, h, fr, sx, sy, opt_g, opt_f, g, work, work3, out):
    """Kernel form: R_c = rho_d,c * A + rho_s,c * B + C, with out = [A, B, C, dA(5), dB(5), dC(5)],
    derivatives with respect to (a, b, psi, log sigma_x, log sigma_y) (geometry module).
    opt_g / opt_f / work / work3 are unused here (shared signature with beckmann)."""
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
    cim = ci if ci > COS_MIN else COS_MIN
    com = co if co > COS_MIN else COS_MIN
    bv = np.exp(-g[geo.G_E, 0]) / (cim * com)
    out[1] = bv
    for k in range(3):
        dci = g[geo.G_CI, k + 1] / cim if ci > COS_MIN else 0.0
        dco = g[geo.G_CO, k + 1] / com if co > COS_MIN else 0.0
        out[8 + k] = bv * (-g[geo.G_E, k + 1] - dci - dco)
    out[11] = -bv * dEx
    out[12] = -bv * dEy


@njit(cache=True, fastmath=geo.FASTMATH)
def basis_grad_fast(ld, vd, hd, i, fr, sx, sy, opt_g, opt_f, e_skip, gv_pre, work, out):
    """The fit's form of `basis_grad` for light i of (L, 3) arrays, into row i of out (L, 18):
    same outputs and maths; lights with lobe exponent E > e_skip cost only the diffuse term.
    gv_pre unused (shared signature with beckmann); work: scratch >= 3."""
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
    for k in range(3):
        r = geo.ROW_DN + k
        work[k] = l0 * fr[r, 0] + l1 * fr[r, 1] + l2 * fr[r, 2]
    out[i, 3] = work[0]
    out[i, 4] = work[1]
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
    cim = ci if ci > COS_MIN else COS_MIN
    com = co if co > COS_MIN else COS_MIN
    bv = np.exp(-E) / (cim * com)
    out[i, 1] = bv
    for k in range(3):
        rT, rB, rN = geo.ROW_DT + k, geo.ROW_DB + k, geo.ROW_DN + k
        dhx = h0 * fr[rT, 0] + h1 * fr[rT, 1] + h2 * fr[rT, 2]
        dhy = h0 * fr[rB, 0] + h1 * fr[rB, 1] + h2 * fr[rB, 2]
        dhz = h0 * fr[rN, 0] + h1 * fr[rN, 1] + h2 * fr[rN, 2]
        dco = v0 * fr[rN, 0] + v1 * fr[rN, 1] + v2 * fr[rN, 2]
        dE = (2.0 * hx * dhx * ix2 + 2.0 * hy * dhy * iy2) * ihz2 - 2.0 * E * dhz * ihz
        a = work[k] / cim if ci > COS_MIN else 0.0
        b = dco / com if co > COS_MIN else 0.0
        out[i, 8 + k] = bv * (-dE - a - b)
    out[i, 11] = bv * 2.0 * hx * hx * ix2 * ihz2
    out[i, 12] = bv * 2.0 * hy * hy * iy2 * ihz2


@njit(cache=True, fastmath=geo.FASTMATH)
def basis_lights(ld, vd, hd, fr, sx, sy, opt_g, opt_f, e_skip, gv_pre, out):
    """`basis_grad_fast` for all lights (rows of out (L, 18)), one loop without calls
    (shared signature with beckmann.basis_lights)."""
    work = np.empty(3)
    for i in range(ld.shape[0]):
        basis_grad_fast(ld, vd, hd, i, fr, sx, sy, opt_g, opt_f, e_skip, gv_pre, work, out)


# --- structure-of-arrays form for the fit (takigi.fit.kernel; see beckmann.spec_rows) ------

@njit(cache=True, fastmath=geo.FASTMATH)
def fresnel_row(ld, hd, opt_f, out):
    """No Fresnel factor in eq. (1): the per-light weight is 0 (shared form with beckmann)."""
    for i in range(ld.shape[0]):
        out[i] = 0.0


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def spec_rows(gs, fr, sx, sy, opt_g, e_skip, gv_pre, out, grad):
    """SoA basis of eq. (1) for all lights (the maths of basis_lights, branch-free lights
    loop): gs (9, L) from geo.light_soa; out rows geo.RW_*: A = l.N, S = exp(-E) /
    (max(l.N, COS_MIN) max(v.N, COS_MIN)) (and with grad their derivatives). opt_g, gv_pre
    unused (shared signature with beckmann.spec_rows)."""
    F = geo.frame_tuple(fr)
    ix2 = 1.0 / (sx * sx)
    iy2 = 1.0 / (sy * sy)
    lx, ly, lz = gs[0], gs[1], gs[2]
    vx, vy, vz = gs[3], gs[4], gs[5]
    hx_, hy_, hz_ = gs[6], gs[7], gs[8]
    rA, rS = out[geo.RW_A], out[geo.RW_S]
    if not grad:
        for i in range(gs.shape[1]):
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
            E = (hx * hx * ix2 + hy * hy * iy2) * ihz * ihz
            inl = lit and hz > 0.0 and E <= e_skip
            S = geo.exp_neg(E) / (max(ci, COS_MIN) * max(co, COS_MIN))
            rA[i] = ci if lit else 0.0
            rS[i] = S if inl else 0.0
        return
    ra0, ra1 = out[geo.RW_DA], out[geo.RW_DA + 1]
    rs0, rs1, rs2, rs3, rs4 = (out[geo.RW_DS], out[geo.RW_DS + 1], out[geo.RW_DS + 2], out[geo.RW_DS + 3],
                               out[geo.RW_DS + 4])
    for i in range(gs.shape[1]):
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
        ex2 = hx * hx * ix2 * ihz2
        ey2 = hy * hy * iy2 * ihz2
        E = ex2 + ey2
        inl = lit and hz > 0.0 and E <= e_skip
        cim = max(ci, COS_MIN)
        com = max(co, COS_MIN)
        S = geo.exp_neg(E) / (cim * com)
        # derivative rows of the frame in F: dN_k at 9 + 3k, dT_k at 18 + 3k, dB_k at 27 + 3k
        dci0 = l0 * F[9] + l1 * F[10] + l2 * F[11]
        dci1 = l0 * F[12] + l1 * F[13] + l2 * F[14]
        dci2 = l0 * F[15] + l1 * F[16] + l2 * F[17]
        dco0 = v0 * F[9] + v1 * F[10] + v2 * F[11]
        dco1 = v0 * F[12] + v1 * F[13] + v2 * F[14]
        dco2 = v0 * F[15] + v1 * F[16] + v2 * F[17]
        dhx0 = h0 * F[18] + h1 * F[19] + h2 * F[20]
        dhx1 = h0 * F[21] + h1 * F[22] + h2 * F[23]
        dhx2 = h0 * F[24] + h1 * F[25] + h2 * F[26]
        dhy0 = h0 * F[27] + h1 * F[28] + h2 * F[29]
        dhy1 = h0 * F[30] + h1 * F[31] + h2 * F[32]
        dhy2 = h0 * F[33] + h1 * F[34] + h2 * F[35]
        dhz0 = h0 * F[9] + h1 * F[10] + h2 * F[11]
        dhz1 = h0 * F[12] + h1 * F[13] + h2 * F[14]
        dhz2 = h0 * F[15] + h1 * F[16] + h2 * F[17]
        px = 2.0 * hx * ix2 * ihz2
        py = 2.0 * hy * iy2 * ihz2
        q = 2.0 * E * ihz
        # d ln S / d theta_k = -dE_k - [ci > COS_MIN] dci_k / ci - [co > COS_MIN] dco_k / co
        ici = 1.0 / cim if ci > COS_MIN else 0.0
        ico = 1.0 / com if co > COS_MIN else 0.0
        dS0 = S * (q * dhz0 - (px * dhx0 + py * dhy0) - dci0 * ici - dco0 * ico)
        dS1 = S * (q * dhz1 - (px * dhx1 + py * dhy1) - dci1 * ici - dco1 * ico)
        dS2 = S * (q * dhz2 - (px * dhx2 + py * dhy2) - dci2 * ici - dco2 * ico)
        dS3 = S * 2.0 * ex2
        dS4 = S * 2.0 * ey2
        if not inl:
            S, dS0, dS1, dS2, dS3, dS4 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if not lit:
            ci, dci0, dci1 = 0.0, 0.0, 0.0
        rA[i], rS[i], ra0[i], ra1[i] = ci, S, dci0, dci1
        rs0[i], rs1[i], rs2[i], rs3[i], rs4[i] = dS0, dS1, dS2, dS3, dS4
