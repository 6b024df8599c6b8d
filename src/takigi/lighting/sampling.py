"""Importance sampling of a panorama into N directional lights.

Two methods, both returning a LightSet (docs/formats/lights.md):

- ``median_cut``: Debevec, "A median cut algorithm for light probe sampling", SIGGRAPH 2005
  poster / Graphics Gems-style note (2005). Recursively split the equirectangular image into
  rectangles of equal energy (luminance x solid angle) across each region's longest side
  (its width measured with the cos(latitude) compression, as Debevec prescribes). Debevec
  cuts every region each round (2^k lights); for any N we cut the region of largest energy
  first (a priority queue) -- for N a power of two the two agree when energies are equal.
  Each region becomes one point light at its energy centroid carrying the region's summed
  power. This is the paper-era baseline (the paper follows Nishiwaki et al. 2011, a
  median-cut-style importance sampling).
- ``lloyd_sh`` (takigi): median cut as a start, then Lloyd relaxation (weighted spherical
  k-means: assign each pixel to the nearest light, move each light to its cell's energy
  centroid), which minimises the energy-weighted angular variance sum_p w_p |omega_p - c|^2
  of the cells instead of equalising their energy. Each light then carries its cell's power,
  solid angle and spread (sqrt of the per-axis energy-weighted variance), so a renderer can
  widen a specular lobe by its cell's extent (lights.md), and the diffuse term gets an
  order-2 SH correction of "panorama minus lights" (Ramamoorthi and Hanrahan 2001), which
  removes the low-frequency error of the point-light sum.

Energy everywhere is Rec.709 luminance Y = 0.2126 R + 0.7152 G + 0.0722 B times solid angle.
"""

from __future__ import annotations

import heapq

import numba
import numpy as np

from takigi.errors import InputError
from takigi.lighting import sh
from takigi.lighting.lightset import LightSet
from takigi.lighting.panorama import Panorama, downsample, pixel_directions, row_solid_angles

LUMA = np.array([0.2126, 0.7152, 0.0722])
METHODS = ("median_cut", "lloyd_sh")


def sample_panorama(pano: Panorama, n: int = 20, method: str = "lloyd_sh", **kw) -> LightSet:
    """Sample `pano` into `n` lights with `method` (one of METHODS)."""
    if not isinstance(n, (int, np.integer)) or n < 1 or n > 4096:
        raise InputError(f"number of lights must be an integer in 1..4096, got {n!r}", entry="-n")
    if method == "median_cut":
        ls = median_cut(pano.rgb, n, rotate_deg=pano.rotate_deg)
    elif method == "lloyd_sh":
        ls = lloyd_sh(pano.rgb, n, rotate_deg=pano.rotate_deg, **kw)
    else:
        raise InputError(f"unknown sampling method {method!r}; use one of {', '.join(METHODS)}", entry="--method")
    ls.source = pano.source_info()
    return ls


# ----------------------------------------------------------------------------- median cut

def _sat(a: np.ndarray) -> np.ndarray:
    """Summed-area table with a zero row/column in front: S[r, c] = a[:r, :c].sum()."""
    s = np.zeros((a.shape[0] + 1, a.shape[1] + 1) + a.shape[2:], dtype=np.float64)
    s[1:, 1:] = a.cumsum(axis=0).cumsum(axis=1)
    return s


def _rect(s, r0, r1, c0, c1):
    return s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0]


def median_cut_regions(rgb: np.ndarray, n: int) -> list[tuple[int, int, int, int]]:
    """Rectangles (r0, r1, c0, c1) of the median-cut partition into n regions."""
    h, w = rgb.shape[:2]
    sa = row_solid_angles(h, w)
    energy = (rgb.astype(np.float64) @ LUMA) * sa[:, None]
    s = _sat(energy)
    cos_el = np.cos((0.5 - (np.arange(h) + 0.5) / h) * np.pi)
    heap = [(-_rect(s, 0, h, 0, w), 0, (0, h, 0, w))]
    done: list[tuple[int, int, int, int]] = []
    counter = 1
    while heap and len(heap) + len(done) < n:
        neg_e, _, (r0, r1, c0, c1) = heapq.heappop(heap)
        if r1 - r0 <= 1 and c1 - c0 <= 1:
            done.append((r0, r1, c0, c1))
            continue
        height = (r1 - r0) / h * np.pi
        width = (c1 - c0) / w * 2 * np.pi * cos_el[(r0 + r1) // 2]
        total = -neg_e
        if (width >= height and c1 - c0 > 1) or r1 - r0 <= 1:
            lo, hi = c0 + 1, c1 - 1            # cut column k in [c0+1, c1-1]
            while lo < hi:
                k = (lo + hi) // 2
                if _rect(s, r0, r1, c0, k) < 0.5 * total:
                    lo = k + 1
                else:
                    hi = k
            parts = [(r0, r1, c0, lo), (r0, r1, lo, c1)]
        else:
            lo, hi = r0 + 1, r1 - 1
            while lo < hi:
                k = (lo + hi) // 2
                if _rect(s, r0, k, c0, c1) < 0.5 * total:
                    lo = k + 1
                else:
                    hi = k
            parts = [(r0, lo, c0, c1), (lo, r1, c0, c1)]
        for p in parts:
            heapq.heappush(heap, (-_rect(s, *p), counter, p))
            counter += 1
    return done + [p for _, _, p in heap]


def median_cut(rgb: np.ndarray, n: int, rotate_deg: float = 0.0) -> LightSet:
    """Debevec (2005) median cut: n point lights (spread 0), no SH correction."""
    h, w = rgb.shape[:2]
    regions = median_cut_regions(rgb, n)
    sa = row_solid_angles(h, w)
    power = rgb.astype(np.float64) * sa[:, None, None]
    dirs = pixel_directions(h, w, rotate_deg)
    lum = power @ LUMA
    s_pow = _sat(power)
    s_dir = _sat(dirs * lum[..., None])
    s_sa = _sat(np.broadcast_to(sa[:, None], (h, w)))
    s_lum = _sat(lum)
    out_d, out_e, out_sa, out_sp = [], [], [], []
    for r in regions:
        e_rgb = _rect(s_pow, *r)
        e_y = _rect(s_lum, *r)
        m = _rect(s_dir, *r)
        if e_y > 0 and np.linalg.norm(m) > 0:
            d = m / np.linalg.norm(m)
            spread = np.sqrt(max(0.0, 1.0 - np.linalg.norm(m) / e_y))
        else:  # a black region: its geometric centre
            r0, r1, c0, c1 = r
            d = dirs[(r0 + r1 - 1) // 2, (c0 + c1 - 1) // 2]
            spread = 0.0
        out_d.append(d)
        out_e.append(e_rgb)
        out_sa.append(_rect(s_sa, *r))
        out_sp.append(spread)
    # the paper-era baseline is point lights: spread is kept in the arrays for analysis only
    return LightSet(directions=np.array(out_d), irradiance=np.array(out_e), solid_angle=np.array(out_sa),
                    spread=np.zeros(len(out_d)), method="median_cut", source={},
                    kinds=["region"] * len(out_d))


# ----------------------------------------------------------------------------- Lloyd + SH

@numba.njit(parallel=True, cache=True)
def _assign(dirs, centres, labels):  # pragma: no cover - compiled
    n = dirs.shape[0]
    k = centres.shape[0]
    for p in numba.prange(n):
        best = -2.0
        bi = 0
        dx, dy, dz = dirs[p, 0], dirs[p, 1], dirs[p, 2]
        for c in range(k):
            v = dx * centres[c, 0] + dy * centres[c, 1] + dz * centres[c, 2]
            if v > best:
                best = v
                bi = c
        labels[p] = bi


def _cell_stats(dirs, lum, labels, k):
    m = np.zeros((k, 3))
    for a in range(3):
        m[:, a] = np.bincount(labels, weights=dirs[:, a] * lum, minlength=k)
    e = np.bincount(labels, weights=lum, minlength=k)
    return m, e


def lloyd_sh(rgb: np.ndarray, n: int, rotate_deg: float = 0.0, iterations: int = 12,
             max_width: int = 1024, with_sh: bool = True) -> LightSet:
    """takigi's sampler: median-cut start, Lloyd relaxation on energy, spread, SH9 correction.

    The relaxation runs on a copy box-downsampled (power-preserving) to at most `max_width`
    columns (an approximation: cell boundaries are resolved to that pixel size); the final
    cell powers, solid angles and spreads are computed on the full-resolution image.
    """
    h, w = rgb.shape[:2]
    start = median_cut(rgb, n, rotate_deg)
    centres = start.directions.copy()
    f = 1
    while w // f > max_width and h % (2 * f) == 0 and w % (2 * f) == 0:
        f *= 2
    small = downsample(rgb, f)
    hs, ws = small.shape[:2]
    d_small = pixel_directions(hs, ws, rotate_deg).reshape(-1, 3)
    lum_small = ((small.astype(np.float64) @ LUMA) * row_solid_angles(hs, ws)[:, None]).reshape(-1)
    labels = np.empty(d_small.shape[0], dtype=np.int64)
    for _ in range(iterations):
        _assign(d_small, centres, labels)
        m, e = _cell_stats(d_small, lum_small, labels, n)
        norm = np.linalg.norm(m, axis=1)
        ok = (e > 0) & (norm > 0)
        new = centres.copy()
        new[ok] = m[ok] / norm[ok, None]
        moved = np.max(np.arccos(np.clip(np.sum(new * centres, axis=1), -1, 1)))
        centres = new
        if moved < 1e-4:
            break
    # full-resolution cells
    dirs = pixel_directions(h, w, rotate_deg).reshape(-1, 3)
    sa = np.broadcast_to(row_solid_angles(h, w)[:, None], (h, w)).reshape(-1)
    power = rgb.reshape(-1, 3).astype(np.float64) * sa[:, None]
    lum = power @ LUMA
    labels = np.empty(dirs.shape[0], dtype=np.int64)
    _assign(dirs, centres, labels)
    m, e_y = _cell_stats(dirs, lum, labels, n)
    e_rgb = np.stack([np.bincount(labels, weights=power[:, c], minlength=n) for c in range(3)], axis=1)
    cell_sa = np.bincount(labels, weights=sa, minlength=n)
    norm = np.linalg.norm(m, axis=1)
    ok = (e_y > 0) & (norm > 0)
    out_d = centres.copy()
    out_d[ok] = m[ok] / norm[ok, None]
    spread = np.zeros(n)
    spread[ok] = np.sqrt(np.clip(1.0 - norm[ok] / e_y[ok], 0.0, None))
    sh9 = None
    if with_sh:
        sh9 = sh.project_power(dirs, power) - sh.project_power(out_d, e_rgb)
    return LightSet(directions=out_d, irradiance=e_rgb, solid_angle=cell_sa, spread=spread, sh9=sh9,
                    method="lloyd_sh", source={}, kinds=["region"] * n)
