"""Robust initialisation of the per-texel fit (issue 3), vectorised over a tile (numpy).

1. Normal and diffuse albedo: Lambertian photometric stereo (Woodham 1980) on the luminance
   Y = mean(R, G, B), using only lights that are neither shadowed nor specular: among valid
   lights with theta_l <= 75 deg, those whose apparent albedo Y / l_z lies between the
   10th and 50th percentile of the texel's own values (shadowed lights fall below,
   specular ones above), then one re-fit on the inliers |Y - g.l| < 3 MAD.
2. Specular lobe: the residual s = Y - rho_d,Y max(l.N, 0) (clipped at 0) is turned into
   samples of the slope-space lobe density at the half vectors' slopes
   (h_x/h_z, h_y/h_z), with each light's area in slope space,
   Omega_l / (4 (l.h) h_z^3) (Omega_l the light's solid angle: kernel density estimate
   over the light set). Over the lights where the density exceeds exp(-TRUNC) of its
   peak: the first moment is the lobe axis (the half vector at the specular peak, to
   sub-sample precision: it gives N where a lobe is present), the second moments give
   sigma_x, sigma_y, psi: for a Gaussian exp(-rho^2) truncated at rho^2 < a the second
   moment along an axis is (k(a)/2) sigma^2, k(a) = (1 - (1+a) e^-a) / (1 - e^-a).
   Approximations: macro cosines (l_z, v_z) in the density conversion, G = 1, the sample
   frame's slope plane instead of the (unknown) lobe frame's.
3. Where no lobe stands out of the noise (peak residual < 5 robust sigma of the
   photometric residual, or < 2 % of the diffuse level), N is the photometric normal and
   the lobe starts isotropic at sigma = 0.3.
"""

from __future__ import annotations

import numpy as np

TRUNC = 2.0
_K = (1.0 - (1.0 + TRUNC) * np.exp(-TRUNC)) / (1.0 - np.exp(-TRUNC))
SIGMA_INIT_MIN = 0.02
SIGMA_INIT_MAX = 1.0
SIGMA_DEFAULT = 0.3


def light_solid_angles(light_dirs: np.ndarray) -> np.ndarray:
    """Solid angle (sr) represented by each light: 1 / (kernel density of the light set).

    A Gaussian kernel of width ~1.5 x the mean spacing, normalised over the sphere;
    repeated directions (the OGM's 72 lights at theta = 0) share one cell."""
    l = np.asarray(light_dirs, dtype=np.float64)
    n = len(l)
    bw = 1.5 * np.sqrt(2.0 * np.pi / max(n, 1))
    out = np.empty(n)
    for s in range(0, n, 512):
        cosang = np.clip(l[s:s + 512] @ l.T, -1.0, 1.0)
        d2 = 2.0 * (1.0 - cosang)               # chord^2 ~ angle^2 for small angles
        out[s:s + 512] = np.exp(-d2 / (2 * bw * bw)).sum(axis=1) / (2 * np.pi * bw * bw)
    return 1.0 / out


def initialise(y, valid, light_dirs, view_dirs, omega, model_name: str):
    """Initial geometry theta (P, 5) = (a, b, psi, log sx, log sy) for a tile.

    y (P, L, 3) observations; valid (P, L) bool (all channels usable); light_dirs,
    view_dirs (L, 3); omega (L,) light solid angles. Also returns has_lobe (P,) bool."""
    P, L, _ = y.shape
    ld = np.asarray(light_dirs, dtype=np.float64)
    vd = np.asarray(view_dirs, dtype=np.float64)
    Y = np.where(valid, y.mean(axis=2), np.nan).astype(np.float64)
    lz = ld[:, 2]
    cand = valid & (lz >= np.cos(np.deg2rad(75.0)))[None, :]
    q = np.where(cand, Y / np.maximum(lz, 1e-6)[None, :], np.nan)
    with np.errstate(all="ignore"):
        lo = np.nanpercentile(q, 10, axis=1)
        hi = np.nanpercentile(q, 50, axis=1)
    sel = cand & (q >= lo[:, None]) & (q <= hi[:, None])
    g = _lstsq_normal(Y, sel, ld)
    with np.errstate(all="ignore"):
        pred = np.einsum("pk,lk->pl", g, ld)
        res = Y - np.maximum(pred, 0.0)
        mad = np.nanmedian(np.abs(np.where(sel, res, np.nan)), axis=1) * 1.4826
    mad = np.where(np.isfinite(mad), mad, 0.0)
    inl = cand & (np.abs(res) <= 3 * mad[:, None] + 1e-12) & (pred > 0)
    enough = inl.sum(axis=1) >= 6
    g2 = _lstsq_normal(Y, inl, ld)
    g = np.where(enough[:, None], g2, g)
    albedo = np.linalg.norm(g, axis=1)
    n_ps = np.where((g[:, 2] > 1e-9)[:, None], g / np.maximum(albedo, 1e-300)[:, None], [0.0, 0.0, 1.0])
    albedo = np.where(g[:, 2] > 1e-9, albedo, 0.0)
    # noise of the diffuse fit, re-estimated on the final inliers
    with np.errstate(all="ignore"):
        pred = np.maximum(np.einsum("pk,lk->pl", n_ps * albedo[:, None], ld), 0.0)
        res = Y - pred
        noise = np.nanmedian(np.abs(np.where(cand, res, np.nan)), axis=1) * 1.4826
    noise = np.where(np.isfinite(noise), noise, 0.0)

    # specular lobe moments in slope space
    h = ld + vd
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    sx_h, sy_h = h[:, 0] / h[:, 2], h[:, 1] / h[:, 2]
    area = omega / (4.0 * np.sum(ld * h, axis=1) * h[:, 2] ** 3)
    if model_name == "paper":
        conv = lz * vd[:, 2]                          # D = s cos_i cos_r / rho_s
    else:
        conv = vd[:, 2] * h[:, 2] ** 4                # P22 = s cos_r hz^4 * 4 / (pi rho_s G)
    spec = np.where(valid, np.maximum(np.nan_to_num(res), 0.0), 0.0)
    dens = spec * conv[None, :]
    peak = dens.max(axis=1)
    spec_peak = spec.max(axis=1)
    has_lobe = (spec_peak > 5 * noise) & (spec_peak > 0.02 * albedo) & (peak > 0)
    top = dens >= np.exp(-TRUNC) * peak[:, None]
    u = np.where(top & has_lobe[:, None], dens * area[None, :], 0.0)
    usum = np.maximum(u.sum(axis=1), 1e-300)
    mx = (u * sx_h).sum(axis=1) / usum
    my = (u * sy_h).sum(axis=1) / usum
    dx = sx_h[None, :] - mx[:, None]
    dy = sy_h[None, :] - my[:, None]
    cxx = (u * dx * dx).sum(axis=1) / usum
    cyy = (u * dy * dy).sum(axis=1) / usum
    cxy = (u * dx * dy).sum(axis=1) / usum
    tr = cxx + cyy
    disc = np.sqrt(np.maximum((cxx - cyy) ** 2 / 4 + cxy ** 2, 0.0))
    lam1 = tr / 2 + disc
    lam2 = np.maximum(tr / 2 - disc, 0.0)
    psi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    s1 = np.clip(np.sqrt(2 * lam1 / _K), SIGMA_INIT_MIN, SIGMA_INIT_MAX)
    s2 = np.clip(np.sqrt(2 * lam2 / _K), SIGMA_INIT_MIN, SIGMA_INIT_MAX)

    theta = np.empty((P, 5))
    a_ps, b_ps = n_ps[:, 0] / n_ps[:, 2], n_ps[:, 1] / n_ps[:, 2]
    theta[:, 0] = np.where(has_lobe, mx, a_ps)
    theta[:, 1] = np.where(has_lobe, my, b_ps)
    theta[:, 2] = np.where(has_lobe, np.mod(psi, np.pi), 0.0)
    theta[:, 3] = np.log(np.where(has_lobe, s1, SIGMA_DEFAULT))
    theta[:, 4] = np.log(np.where(has_lobe, s2, SIGMA_DEFAULT))
    theta[:, :2] = np.clip(np.nan_to_num(theta[:, :2]), -3.0, 3.0)
    return theta, has_lobe


def _lstsq_normal(Y, mask, ld):
    """g (P, 3) minimising sum_mask (Y - g.l)^2, batched 3x3 normal equations."""
    m = mask.astype(np.float64)
    Yz = np.where(mask, Y, 0.0)
    A = np.einsum("pl,li,lj->pij", m, ld, ld)
    b = np.einsum("pl,li->pi", Yz, ld)
    A += np.eye(3)[None] * (1e-9 * np.trace(A, axis1=1, axis2=2)[:, None, None] + 1e-300)
    return np.linalg.solve(A, b[..., None])[..., 0]
