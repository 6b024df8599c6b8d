"""Reflected radiance of a BTF level under lights with spread: an independent reference.

Written from docs/formats/lights.md ("How a renderer uses a light set", binding; section 3,
near-field fires) and the model equations (docs/models.md), in plain numpy. It does not call
takigi.models (the viewer's GLSL is a port of those modules, so a test against them would share
their mistakes); the browser parity test (tests/browser/test_parity_spread.py) holds the
viewer's shader to it, and tests/lighting/test_spread_reference.py holds its closed-form
spread rule to brute-force quadrature of the area-light integral.

Units (docs/conventions.md): R is a reflectance factor, L_o = (1/pi) sum_l E_l R(omega_l, v).

- Diffuse: E_d(n) = sum_l E_l max(0, n . omega_l) + E_sh(n), clamped at 0 as a whole
  (lights.md), E_sh by Ramamoorthi & Hanrahan (2001) eq. 13 with three.js's constants;
  L_d = (1/pi) rho_d t E_d where v . n > 0, else 0 (both models' diffuse term).
- Specular, each filled slot k: the lobe widened by the light's spread s (lights.md):
  sigma'^2 = sigma^2 + s^2 / 2 per axis;
  paper (Tanaka et al. eq. 1): rho_s (sx sy / (sx' sy')) exp(-(hx^2/sx'^2 + hy^2/sy'^2)/hz^2)
        / (max(cos_i, 0.05) max(cos_o, 0.05));
  beckmann (Walter et al. 2007 eq. 25, 27): F pi D G / (4 cos_o), D normalised with sigma',
        G = G1(l) G1(v) (W07 rational G1, option `shadowing`), F = rho_s or Schlick (`fresnel`).
  Zero where cos_i <= 0, cos_o <= 0 or h . N <= 0.
- Fires (lights.md section 3): a sphere of radius a, intensity I (times the flicker) at
  distance d: E = I / d^2 along the unit vector to its centre, spread = asin(a / d) / 2.
- Lights below the macro surface (omega_z <= 0 in the sample frame) are occluded by the cloth.
- The viewer's specular cull (docs/viewer.md "Shader cost"), optional: a light whose luminance
  irradiance is below `cull` x the sum over all lights keeps its diffuse term; its lobes are
  weighted by clamp(lum / (cull sum) - 1, 0, 1).

Tangent frame of a lobe (docs/models.md): T0 = (cos psi, sin psi, 0), T = normalize(T0 - (T0.N) N),
B = N x T. Vectors in the sample frame: z = macro normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takigi.errors import InputError

LUMA = np.array([0.2126, 0.7152, 0.0722])
PAPER_COS_MIN = 0.05


@dataclass(frozen=True)
class Light:
    """A distant light: unit direction towards it (sample frame), RGB irradiance at normal
    incidence, angular spread (radians, lights.md)."""

    direction: np.ndarray
    irradiance: np.ndarray
    spread: float = 0.0


def _unit(v, name):
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if v.shape[-1] != 3 or np.any(n == 0) or not np.all(np.isfinite(v)):
        raise InputError("must be finite non-zero 3-vectors", entry=name)
    return v / n


def sphere_light(position, intensity, radius, point=(0.0, 0.0, 0.0)) -> Light:
    """The fire at `position` (m) of radiant intensity `intensity` (RGB, W/sr, flicker
    included) and sphere radius `radius` (m), seen from `point` (lights.md section 3)."""
    d = np.asarray(position, dtype=np.float64) - np.asarray(point, dtype=np.float64)
    dist = float(np.linalg.norm(d))
    if dist <= radius:
        raise InputError(f"the point is inside the fire's sphere (distance {dist:.3g} m, radius {radius:.3g} m)",
                         entry="point")
    return Light(d / dist, np.asarray(intensity, dtype=np.float64) / dist ** 2, 0.5 * float(np.arcsin(radius / dist)))


def sh_irradiance(sh9, n) -> np.ndarray:
    """Irradiance (..., 3) at unit normals n (..., 3) of radiance SH coefficients sh9 (9, 3)
    in three.js order (lights.md), Ramamoorthi & Hanrahan (2001) eq. 13."""
    c = np.asarray(sh9, dtype=np.float64)
    x, y, z = (np.asarray(n, dtype=np.float64)[..., i, None] for i in range(3))
    c1, c2, c3, c4, c5 = 0.429043, 0.511664, 0.743125, 0.886227, 0.247708
    return (c4 * c[0] + 2 * c2 * (c[3] * x + c[1] * y + c[2] * z)
            + c3 * c[6] * z * z - c5 * c[6] + c1 * c[8] * (x * x - y * y)
            + 2 * c1 * (c[4] * x * y + c[7] * x * z + c[5] * y * z))


def _frame(N, psi):
    t0 = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=-1)
    T = t0 - np.sum(t0 * N, axis=-1, keepdims=True) * N
    T = T / np.linalg.norm(T, axis=-1, keepdims=True)
    return T, np.cross(N, T)


def _g1_w07(w_t, w_b, w_n, sx, sy):
    """Walter et al. (2007) eq. 27: the rational Beckmann G1, a = 1 / (sigma_w tan theta)."""
    q = sx * sx * w_t * w_t + sy * sy * w_b * w_b
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(q > 0, w_n / np.sqrt(np.where(q > 0, q, 1.0)), np.inf)
        g = np.where(a >= 1.6, 1.0, (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a))
    return np.where(w_n > 0, g, 0.0)


def lobe_specular(model: str, l, v, N, psi, sigma, rho_s, spread: float = 0.0, options=None) -> np.ndarray:
    """Specular reflectance factor (..., 3) of lobes (normal N (..., 3), tangent angle psi (...),
    sigma (..., 2), rho_s (..., 3)) for light l ((3,) or (..., 3), broadcast against N) and
    view v (3,), widened by `spread`."""
    opts = dict(options or {})
    l = np.asarray(l, dtype=np.float64)          # (..., 3), broadcast against N
    v = np.asarray(v, dtype=np.float64)
    dot = lambda a, b: np.sum(a * b, axis=-1)    # noqa: E731
    T, B = _frame(N, psi)
    ci = dot(N, l)
    co = dot(N, v)
    h = (l + v) / np.linalg.norm(l + v, axis=-1, keepdims=True)
    hx, hy, hz = dot(T, h), dot(B, h), dot(N, h)
    s2 = np.asarray(sigma, dtype=np.float64) ** 2 + 0.5 * spread * spread
    sx2, sy2 = s2[..., 0], s2[..., 1]
    ok = (ci > 0) & (co > 0) & (hz > 0)
    hz_ = np.where(ok, hz, 1.0)
    e = (hx * hx / sx2 + hy * hy / sy2) / (hz_ * hz_)
    if model == "paper":
        sx, sy = np.asarray(sigma, dtype=np.float64)[..., 0], np.asarray(sigma, dtype=np.float64)[..., 1]
        energy = sx * sy / np.sqrt(sx2 * sy2)
        val = energy * np.exp(-e) / (np.maximum(ci, PAPER_COS_MIN) * np.maximum(co, PAPER_COS_MIN))
        out = np.asarray(rho_s, dtype=np.float64) * val[..., None]
    elif model == "beckmann":
        D = np.exp(-e) / (np.pi * np.sqrt(sx2 * sy2) * hz_ ** 4)
        G = 1.0
        if opts.get("shadowing", False):
            sx, sy = np.sqrt(sx2), np.sqrt(sy2)
            G = _g1_w07(dot(T, l), dot(B, l), ci, sx, sy) * _g1_w07(dot(T, v), dot(B, v), co, sx, sy)
        rs = np.asarray(rho_s, dtype=np.float64)
        if opts.get("fresnel", False):
            F = rs + (1 - rs) * ((1 - np.clip(dot(l, h), 0, 1)) ** 5)[..., None]
        else:
            F = rs
        out = F * (np.pi * D * G / (4 * np.where(ok, co, 1.0)))[..., None]
    else:
        raise InputError(f"unknown model {model!r}; use paper or beckmann", entry="model")
    return np.where(ok[..., None], out, 0.0)


def cull_weights(lights: list[Light], cull: float) -> np.ndarray:
    """The viewer's specular cull weight of each light (module docstring); cull = 0: all 1."""
    lum = np.array([float(LUMA @ li.irradiance) for li in lights])
    if cull <= 0 or not len(lights):
        return np.ones(len(lights))
    return np.clip(lum / (cull * max(lum.sum(), 1e-30)) - 1.0, 0.0, 1.0)


def level_radiance(level, model: str, view, lights: list[Light], sh9=None, options=None, cull: float = 0.0,
                   rho_d=None) -> np.ndarray:
    """L_o (H, W, 3) of every texel of a BTF level (takigi.btf.pyramid.BTFLevel, float16
    values as the viewer reads them) seen from unit `view` (3,), sample frame = scene frame."""
    v = _unit(view, "view")
    nd = np.asarray(level.diffuse_normal, dtype=np.float64)
    nd = nd / np.linalg.norm(nd, axis=-1, keepdims=True)
    rd = np.asarray(level.rho_d if rho_d is None else rho_d, dtype=np.float64) \
        * np.asarray(level.diffuse_length, dtype=np.float64)[..., None]
    slope = np.asarray(level.slope_mean, dtype=np.float64)
    N = np.concatenate([slope, np.ones(slope.shape[:-1] + (1,))], axis=-1)
    N /= np.linalg.norm(N, axis=-1, keepdims=True)
    w = cull_weights(lights, cull)
    Ed = np.zeros(nd.shape)
    spec = np.zeros(nd.shape)
    for li, wl in zip(lights, w):
        l = _unit(li.direction, "light direction")
        if l[2] <= 0:
            continue
        E = np.asarray(li.irradiance, dtype=np.float64)
        Ed += E * np.maximum(nd @ l, 0.0)[..., None]
        if wl <= 0:
            continue
        for k in range(level.weight.shape[2]):
            on = np.asarray(level.weight[..., k]) > 0
            if not np.any(on):
                continue
            r = lobe_specular(model, l, v, N[:, :, k], np.asarray(level.psi[..., k], dtype=np.float64),
                              level.sigma[:, :, k], level.rho_s[:, :, k], li.spread, options)
            spec += wl * E * np.where(on[..., None], r, 0.0)
    if sh9 is not None:
        Ed += sh_irradiance(sh9, nd)
    diffuse = np.where(((nd @ v) > 0)[..., None], rd * np.maximum(Ed, 0.0), 0.0)
    return (diffuse + spec) / np.pi


def disk_directions(direction, radius: float, n_theta: int = 64, n_phi: int = 128):
    """Quadrature of a uniform disk of angular radius `radius` about `direction`: unit
    directions (m, 3) and weights (m,) summing to 1 (midpoint rule, equal solid angle per
    ring in cos theta, equal steps in phi)."""
    d = _unit(direction, "direction")
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    ct = 1 - (np.arange(n_theta) + 0.5) / n_theta * (1 - np.cos(radius))
    st = np.sqrt(1 - ct * ct)
    ph = (np.arange(n_phi) + 0.5) / n_phi * 2 * np.pi
    ct, ph = np.meshgrid(ct, ph, indexing="ij")
    st = np.sqrt(1 - ct * ct)
    dirs = (ct[..., None] * d + st[..., None] * (np.cos(ph)[..., None] * e1 + np.sin(ph)[..., None] * e2)).reshape(-1, 3)
    return dirs, np.full(dirs.shape[0], 1.0 / dirs.shape[0])
