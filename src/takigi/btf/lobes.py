"""Specular lobes as Gaussians in slope space, and back (issue 4, item 1).

A lobe of the reflectance models (takigi.models: normal N, tangent angle psi, spreads
sigma_x, sigma_y, scale rho_s) has the exponent

    E = (h.T / h.N)^2 / sigma_x^2 + (h.B / h.N)^2 / sigma_y^2

i.e. it is an exact Gaussian in the *lobe-frame* slopes s' = (h.T/h.N, h.B/h.N) (Ward
1992; Walter et al. 2007 for the Beckmann slope distribution). The pyramid merges lobes of
different texels, so it needs them in one common space: the *texel-frame* slopes
s = (h_x/h_z, h_y/h_z) (docs/conventions.md). The map s' -> s is projective,

    s(s') = P(N + s'_x T + s'_y B),  P(v) = (v_x / v_z, v_y / v_z),

with s(0) = m = (N_x/N_z, N_y/N_z), the lobe normal's slope. Linearised at the lobe
centre (APPROXIMATION: first order in s' - exact at the peak, not in the lobe's width),
s - m = J s' with the Jacobian

    J = [ (T_xy - m T_z) / N_z ,  (B_xy - m B_z) / N_z ]            (2 x 2),

so the lobe becomes exp(-(s - m)^T S^-1 (s - m)) with S = J diag(sigma_x^2, sigma_y^2) J^T:
a Gaussian of mean m and covariance Sigma = S / 2. For an untilted lobe (N = z),
J = R(psi) and S = R(psi) diag(sigma_x^2, sigma_y^2) R(psi)^T, the form of issue 4.

Mass: the model's specular term is rho_s * A(sigma) * exp(-E) * (a factor of l, v and h
only), with A = 1 for `paper` and 1 / (pi sigma_x sigma_y) for a normalised Beckmann D.
Integrated over texel slopes, exp(-E) gives pi sigma_x sigma_y |det J|, so the slope-space
mass per colour channel is

    mass = model.lobe_mass(rho_s, sigma_x, sigma_y) * |det J|

where `lobe_mass` is the model module's own constant (paper: pi rho_s sigma_x sigma_y;
see each model's docstring), and the inverse is rho_s = mass / (lobe_mass(1, ...) |det J|).

Where it breaks: the linearisation ignores the projective distortion across the lobe, so
it degrades for wide lobes on tilted normals (error in S of order sigma * tan(tilt));
for sigma <= 0.3 and tilt <= 30 degrees the covariance is within a few percent. The
factor of (l, v) that multiplies each lobe (1/cos cos, Fresnel, shadowing) is taken as
common to all lobes merged into one, which holds where their normals differ little
compared with the light and view angles; it fails at grazing angles.
"""

from __future__ import annotations

import numpy as np

from takigi.frames import normalize
from takigi.models import geometry as geo

LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec.709 luminance weights (docs/conventions.md)


def lobe_jacobian(normal, t, b):
    """J (..., 2, 2) of the lobe-frame -> texel-frame slope map at the lobe centre."""
    n = np.asarray(normal, dtype=np.float64)
    nz = n[..., 2]
    m = n[..., :2] / nz[..., None]
    c0 = (t[..., :2] - m * t[..., 2:3]) / nz[..., None]
    c1 = (b[..., :2] - m * b[..., 2:3]) / nz[..., None]
    return np.stack([c0, c1], axis=-1)   # columns: d s / d s'_x, d s / d s'_y


def mass_factor(model, sigma_x, sigma_y):
    """model.lobe_mass(1, sigma_x, sigma_y) per channel (..., 3): mass per unit rho_s."""
    sx = np.asarray(sigma_x, dtype=np.float64)
    return np.asarray(model.lobe_mass(np.ones(sx.shape + (3,)), sx, sigma_y), dtype=np.float64)


def to_slope(model, normal, psi, sigma_x, sigma_y, rho_s):
    """Model lobe parameters -> slope-space Gaussian.

    Returns (mean (..., 2), cov (..., 2, 2) = Sigma = S/2, mass (..., 3)).
    """
    n = normalize(normal)
    t, b = geo.tangent_frame(n, psi)
    J = lobe_jacobian(n, t, b)
    sx = np.asarray(sigma_x, dtype=np.float64)
    sy = np.asarray(sigma_y, dtype=np.float64)
    lam = np.zeros(sx.shape + (2, 2))
    lam[..., 0, 0] = sx * sx
    lam[..., 1, 1] = sy * sy
    S = J @ lam @ np.swapaxes(J, -1, -2)
    mean = n[..., :2] / n[..., 2:3]
    detj = np.abs(np.linalg.det(J))
    mass = np.asarray(rho_s, dtype=np.float64) * mass_factor(model, sx, sy) * detj[..., None]
    return mean, 0.5 * S, mass


def from_slope(model, mean, cov, mass):
    """Slope-space Gaussian -> model lobe parameters (the exact inverse of `to_slope`).

    mean (..., 2), cov (..., 2, 2) (= S/2), mass (..., 3).
    Returns (normal (..., 3), psi in [0, pi), sigma_x, sigma_y, rho_s (..., 3)).
    """
    mean = np.asarray(mean, dtype=np.float64)
    S = 2.0 * np.asarray(cov, dtype=np.float64)
    n = geo.normal_from_slopes(mean[..., 0], mean[..., 1])
    # reference tangent frame at N (psi = 0); the lobe's frame is a rotation of it by alpha
    t0, b0 = geo.tangent_frame(n, np.zeros(mean.shape[:-1]))
    J0 = lobe_jacobian(n, t0, b0)
    Ji = np.linalg.inv(J0)
    C = Ji @ S @ np.swapaxes(Ji, -1, -2)          # = R(alpha) diag(sx^2, sy^2) R(alpha)^T
    a, c, d = C[..., 0, 0], C[..., 0, 1], C[..., 1, 1]
    alpha = 0.5 * np.arctan2(2.0 * c, a - d)       # eigenvector angle of the larger eigenvalue
    half = np.sqrt(np.maximum(0.25 * (a - d) ** 2 + c * c, 0.0))
    mid = 0.5 * (a + d)
    l1 = np.maximum(mid + half, 1e-30)
    l2 = np.maximum(mid - half, 1e-30)
    ca, sa = np.cos(alpha)[..., None], np.sin(alpha)[..., None]
    t = ca * t0 + sa * b0
    # psi such that Gram-Schmidt((cos psi, sin psi, 0), N) = t: remove t's z along N
    th = t - (t[..., 2:3] / n[..., 2:3]) * n
    psi = np.mod(np.arctan2(th[..., 1], th[..., 0]), np.pi)
    sx, sy = np.sqrt(l1), np.sqrt(l2)
    detj = np.abs(np.linalg.det(J0))               # |det J| is independent of alpha
    rho_s = np.asarray(mass, dtype=np.float64) / (mass_factor(model, sx, sy) * detj[..., None])
    return n, psi, sx, sy, rho_s


def slope_mass(model, normal, sigma_x, sigma_y, rho_s):
    """The slope-space mass of `to_slope` (..., 3) without building the lobe frame:
    |det J| = 1 / N_z^3 for every psi. Proof: the columns of J are the xy parts of
    T' = T - (T_z/N_z) N and B' = B - (B_z/N_z) N (both with z = 0) over N_z, and
    det[T'_xy, B'_xy] = (T' x B')_z = N_z + (T_z^2 + B_z^2)/N_z = 1/N_z, because
    T x B = N, T x N = -B, N x B = -T and T_z^2 + B_z^2 + N_z^2 = 1 (orthonormal frame)."""
    n = normalize(normal)
    return np.asarray(model.lobe_mass(np.asarray(rho_s, dtype=np.float64), np.asarray(sigma_x, dtype=np.float64),
                                      np.asarray(sigma_y, dtype=np.float64)), dtype=np.float64) / n[..., 2:3] ** 3


def luminance(rgb):
    return np.asarray(rgb, dtype=np.float64) @ LUMA
