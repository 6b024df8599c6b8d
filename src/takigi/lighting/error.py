"""How good is a light set? Reflected radiance against the exact sum over panorama pixels.

The reference ("exact") integral is the paper's eq. (2)-(4) with every panorama pixel as a
light of power L_p d_omega_p (radiance x the pixel's solid angle, panorama.py), i.e. the
quadrature of the lighting integral at the panorama's own resolution. A light set is
scored on two terms, in luminance (Rec.709 Y):

- diffuse: E(n) = sum_p P_p max(0, n . omega_p) over a Fibonacci set of normals on the
  whole sphere (a standing performer faces every way), against
  sum_l E_l max(0, n . omega_l) + E_sh(n) (lights.md, SH correction included if present).
- specular: L_o = (1/pi) sum E R_s(omega, v) for anisotropic lobes over (normal, tangent,
  view) triples: normals on the sphere, a random tangent angle, views uniform in the cone
  theta_o <= 75 degrees about the normal.

The lobe is self-contained here (documented choice, so the metric does not move when the
fit's model changes): a normalised anisotropic Beckmann distribution (Walter et al. 2007,
eq. 25 with the anisotropic slope Gaussian of Ward 1992)

    D(h) = exp(-(h_x^2 / sx^2 + h_y^2 / sy^2) / h_z^2) / (pi sx sy h_z^4)
    f_r = D / (4 cos theta_i cos theta_o)         (no Fresnel, no shadowing-masking)
    R_s = pi f_r cos theta_i = pi D / (4 cos theta_o)   (reflectance factor, conventions.md)

A light of spread s widens the lobe to sx'^2 = sx^2 + s^2 / 2 (lights.md); normalised D keeps
its energy by construction. Error = relative RMS over all samples:
sqrt(sum (approx - exact)^2 / sum exact^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from takigi.lighting import sh
from takigi.lighting.lightset import LightSet
from takigi.lighting.panorama import Panorama, downsample, pixel_directions, row_solid_angles
from takigi.lighting.sampling import LUMA

# (sigma_x, sigma_y) of the specular lobes scored, slope units
DEFAULT_LOBES = ((0.05, 0.05), (0.1, 0.1), (0.2, 0.2), (0.4, 0.4), (0.05, 0.2), (0.1, 0.4))


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (Fibonacci lattice; Gonzalez 2010)."""
    i = np.arange(n) + 0.5
    y = 1 - 2 * i / n
    r = np.sqrt(1 - y * y)
    phi = np.pi * (1 + 5 ** 0.5) * i
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=1)


@dataclass
class Samples:
    """Shading configurations: diffuse normals, and specular (n, t, b, v) frames."""

    normals: np.ndarray
    spec_n: np.ndarray
    spec_t: np.ndarray
    spec_b: np.ndarray
    spec_v: np.ndarray


def make_samples(n_diffuse: int = 2048, n_specular: int = 4096, seed: int = 1,
                 max_view_deg: float = 75.0) -> Samples:
    rng = np.random.default_rng(seed)
    normals = fibonacci_sphere(n_diffuse)
    n = fibonacci_sphere(n_specular)
    a = np.where(np.abs(n[:, 1:2]) < 0.9, np.array([[0.0, 1.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    t0 = np.cross(a, n)
    t0 /= np.linalg.norm(t0, axis=1, keepdims=True)
    b0 = np.cross(n, t0)
    psi = rng.uniform(0, 2 * np.pi, n_specular)[:, None]
    t = np.cos(psi) * t0 + np.sin(psi) * b0
    b = np.cross(n, t)
    cmin = np.cos(np.deg2rad(max_view_deg))
    ct = rng.uniform(cmin, 1.0, n_specular)[:, None]    # uniform in solid angle inside the cone
    ph = rng.uniform(0, 2 * np.pi, n_specular)[:, None]
    st = np.sqrt(1 - ct * ct)
    v = ct * n + st * (np.cos(ph) * t0 + np.sin(ph) * b0)
    return Samples(normals, n, t, b, v)


@numba.njit(parallel=True, fastmath=True, cache=True)
def _diffuse(normals, dirs, power, out):  # pragma: no cover - compiled
    for m in numba.prange(normals.shape[0]):
        nx, ny, nz = normals[m, 0], normals[m, 1], normals[m, 2]
        acc = 0.0
        for p in range(dirs.shape[0]):
            c = nx * dirs[p, 0] + ny * dirs[p, 1] + nz * dirs[p, 2]
            if c > 0:
                acc += power[p] * c
        out[m] = acc


@numba.njit(parallel=True, fastmath=True, cache=True)
def _specular(n, t, b, v, dirs, power, spread, sx, sy, out):  # pragma: no cover - compiled
    for m in numba.prange(n.shape[0]):
        nx, ny, nz = n[m, 0], n[m, 1], n[m, 2]
        vx, vy, vz = v[m, 0], v[m, 1], v[m, 2]
        cos_o = nx * vx + ny * vy + nz * vz
        acc = 0.0
        for p in range(dirs.shape[0]):
            lx, ly, lz = dirs[p, 0], dirs[p, 1], dirs[p, 2]
            cos_i = nx * lx + ny * ly + nz * lz
            if cos_i <= 0 or cos_o <= 0:
                continue
            hx, hy, hz = lx + vx, ly + vy, lz + vz
            hn = np.sqrt(hx * hx + hy * hy + hz * hz)
            if hn == 0:
                continue
            hx /= hn
            hy /= hn
            hz /= hn
            h_n = hx * nx + hy * ny + hz * nz
            if h_n <= 0:
                continue
            h_t = hx * t[m, 0] + hy * t[m, 1] + hz * t[m, 2]
            h_b = hx * b[m, 0] + hy * b[m, 1] + hz * b[m, 2]
            s2 = 0.5 * spread[p] * spread[p]
            ax2 = sx * sx + s2
            ay2 = sy * sy + s2
            e = (h_t * h_t / ax2 + h_b * h_b / ay2) / (h_n * h_n)
            if e > 40.0:
                continue
            d = np.exp(-e) / (np.pi * np.sqrt(ax2 * ay2) * h_n ** 4)
            acc += power[p] * d / (4.0 * cos_o)   # (1/pi) E R_s = E D / (4 cos_o)
        out[m] = acc


def exact_diffuse(pano: Panorama, samples: Samples, factor: int = 1) -> np.ndarray:
    rgb = downsample(pano.rgb, factor)
    dirs, p = _pixels(rgb, pano.rotate_deg)
    out = np.empty(samples.normals.shape[0])
    _diffuse(samples.normals, dirs, p, out)
    return out


def reference_factor(width: int, sigma_min: float) -> int:
    """Downsampling factor of the dim remainder in the specular reference: pixels no larger
    than sigma / 4 rad (the lobe's light-direction width is ~ sqrt(2) sigma)."""
    f = 1
    while width // (2 * f) >= 64 and (2 * np.pi / (width / (2 * f))) <= 0.25 * sigma_min:
        f *= 2
    return f


def reference_pixels(pano: Panorama, factor: int, n_bright: int = 4096):
    """Point set for the exact sum: the n_bright brightest pixels at full resolution (the sun,
    lamps: kept exactly where they are), plus the rest of the image box-downsampled by
    `factor` (power-preserving). An approximation of the all-pixel sum whose error
    bench/bench_lights_error.py --check-reference measures against factor 1."""
    dirs_full, p_full = _pixels(pano.rgb, pano.rotate_deg)
    if factor == 1:
        keep = p_full > 0
        return np.ascontiguousarray(dirs_full[keep]), np.ascontiguousarray(p_full[keep])
    k = min(n_bright, p_full.size)
    bright = np.argpartition(p_full, -k)[-k:]
    rest = pano.rgb.copy().reshape(-1, 3)
    rest[bright] = 0
    dirs_s, p_s = _pixels(downsample(rest.reshape(pano.rgb.shape), factor), pano.rotate_deg)
    d = np.concatenate([dirs_full[bright], dirs_s])
    p = np.concatenate([p_full[bright], p_s])
    keep = p > 0
    return np.ascontiguousarray(d[keep]), np.ascontiguousarray(p[keep])


def exact_specular(pano: Panorama, samples: Samples, lobes=DEFAULT_LOBES, factor: int | None = None) -> np.ndarray:
    """(n_lobes, n_specular) exact specular radiance, the sum over panorama pixels
    (`reference_pixels`; factor None = per lobe by `reference_factor`, 1 = every pixel)."""
    out = np.empty((len(lobes), samples.spec_n.shape[0]))
    cache = {}
    for i, (sx, sy) in enumerate(lobes):
        f = factor if factor is not None else reference_factor(pano.width, min(sx, sy))
        if f not in cache:
            cache[f] = reference_pixels(pano, f)
        dirs, p = cache[f]
        _specular(samples.spec_n, samples.spec_t, samples.spec_b, samples.spec_v, dirs, p, np.zeros(p.shape[0]),
                  float(sx), float(sy), out[i])
    return out


def _pixels(rgb, rotate_deg):
    h, w = rgb.shape[:2]
    dirs = pixel_directions(h, w, rotate_deg).reshape(-1, 3)
    p = ((rgb.astype(np.float64) @ LUMA) * row_solid_angles(h, w)[:, None]).reshape(-1)
    return np.ascontiguousarray(dirs), np.ascontiguousarray(p)


def lights_diffuse(ls: LightSet, samples: Samples, use_sh: bool = True) -> np.ndarray:
    e = ls.irradiance @ LUMA
    out = np.empty(samples.normals.shape[0])
    _diffuse(samples.normals, np.ascontiguousarray(ls.directions, dtype=np.float64), e, out)
    if use_sh and ls.sh9 is not None:
        out = out + sh.irradiance(ls.sh9 @ LUMA, samples.normals)
    return np.maximum(out, 0.0)


def lights_specular(ls: LightSet, samples: Samples, lobes=DEFAULT_LOBES, use_spread: bool = True) -> np.ndarray:
    e = ls.irradiance @ LUMA
    spread = ls.spread if use_spread else np.zeros(len(ls))
    out = np.empty((len(lobes), samples.spec_n.shape[0]))
    for i, (sx, sy) in enumerate(lobes):
        _specular(samples.spec_n, samples.spec_t, samples.spec_b, samples.spec_v,
                  np.ascontiguousarray(ls.directions, dtype=np.float64), e,
                  np.ascontiguousarray(spread, dtype=np.float64), float(sx), float(sy), out[i])
    return out


def relative_rms(approx: np.ndarray, exact: np.ndarray, axis=-1) -> np.ndarray:
    return np.sqrt(np.sum((approx - exact) ** 2, axis=axis) / np.sum(exact ** 2, axis=axis))
