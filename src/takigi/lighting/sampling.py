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
from takigi.lighting.panorama import Panorama, downsample, rotation_y, row_solid_angles

LUMA = np.array([0.2126, 0.7152, 0.0722])
METHODS = ("median_cut", "lloyd_sh")


def sample_panorama(pano: Panorama, n: int = 20, method: str = "lloyd_sh", **kw) -> LightSet:
    """Sample `pano` into `n` lights with `method` (one of METHODS)."""
    if not isinstance(n, (int, np.integer)) or n < 1 or n > 4096:
        raise InputError(f"number of lights must be an integer in 1..4096, got {n!r}", entry="-n")
    if n > pano.width * pano.height // 16:
        raise InputError(f"{n} lights is too many for a {pano.width}x{pano.height} panorama (at most "
                         f"{pano.width * pano.height // 16}); use fewer lights or a larger panorama", entry="-n")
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


def _tables(h: int, w: int):
    """Per-row (cos el, sin el, pixel solid angle) and per-column (cos az, sin az) of the
    unrotated equirectangular grid (panorama.py mapping); directions are built on the fly."""
    el = (0.5 - (np.arange(h) + 0.5) / h) * np.pi
    az = ((np.arange(w) + 0.5) / w - 0.5) * 2 * np.pi
    return (np.cos(el), np.sin(el), row_solid_angles(h, w), np.cos(az), np.sin(az))


@numba.njit(cache=True)
def _region_sums(rgb, r0, r1, c0, c1, cel, sel, sa, caz, saz, luma):  # pragma: no cover - compiled
    """(power RGB, luminance power, luminance-weighted direction sum, solid angle) of a rectangle."""
    out = np.zeros(9)
    for j in range(r0, r1):
        ce, se, o = cel[j], sel[j], sa[j]
        for i in range(c0, c1):
            r, g, b = rgb[j, i, 0] * o, rgb[j, i, 1] * o, rgb[j, i, 2] * o
            y = luma[0] * r + luma[1] * g + luma[2] * b
            out[0] += r
            out[1] += g
            out[2] += b
            out[3] += y
            out[4] += y * caz[i] * ce
            out[5] += y * se
            out[6] += y * saz[i] * ce
        out[7] += o * (c1 - c0)
    return out


def median_cut(rgb: np.ndarray, n: int, rotate_deg: float = 0.0, annotate: bool = False) -> LightSet:
    """Debevec (2005) median cut: n point lights (spread 0), no SH correction.

    annotate=True (an ablation, not the baseline) keeps each region's spread and adds the SH9
    correction, to separate what the partition contributes from what spread + SH contribute."""
    h, w = rgb.shape[:2]
    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    regions = median_cut_regions(rgb, n)
    cel, sel, sa, caz, saz = _tables(h, w)
    rot = rotation_y(rotate_deg)
    out_d, out_e, out_sa, out_sp = [], [], [], []
    for r0, r1, c0, c1 in regions:
        v = _region_sums(rgb, r0, r1, c0, c1, cel, sel, sa, caz, saz, LUMA)
        e_y, m = v[3], rot @ v[4:7]
        nm = np.linalg.norm(m)
        if e_y > 0 and nm > 0:
            d = m / nm
            spread = np.sqrt(max(0.0, 1.0 - nm / e_y))
        else:  # a black region: its geometric centre
            jr, ic = (r0 + r1 - 1) // 2, (c0 + c1 - 1) // 2
            d = rot @ np.array([caz[ic] * cel[jr], sel[jr], saz[ic] * cel[jr]])
            spread = 0.0
        out_d.append(d)
        out_e.append(v[:3])
        out_sa.append(v[7])
        out_sp.append(spread)
    out_d, out_e = np.array(out_d), np.array(out_e)
    sh9 = None
    if annotate:
        sh9 = panorama_sh9(rgb, rotate_deg) - sh.project_power(out_d, out_e)
    # the paper-era baseline is point lights (spread 0)
    return LightSet(directions=out_d, irradiance=out_e, solid_angle=np.array(out_sa),
                    spread=np.array(out_sp) if annotate else np.zeros(len(out_d)), sh9=sh9,
                    method="median_cut", source={}, kinds=["region"] * len(out_d))


def panorama_sh9(rgb: np.ndarray, rotate_deg: float = 0.0) -> np.ndarray:
    """(9, 3) radiance SH coefficients of a panorama (R&H 2001 eq. 10 by pixel quadrature over
    every pixel), in the scene frame (the rotation is applied to the basis directions)."""
    h, w = rgb.shape[:2]
    out = _sh9(np.ascontiguousarray(rgb, dtype=np.float32), *_tables(h, w), rotation_y(rotate_deg))
    return out.sum(axis=0)


@numba.njit(parallel=True, cache=True)
def _sh9(rgb, cel, sel, sa, caz, saz, rot):  # pragma: no cover - compiled
    h, w = rgb.shape[0], rgb.shape[1]
    acc = np.zeros((h, 9, 3))
    for j in numba.prange(h):
        ce, se, o = cel[j], sel[j], sa[j]
        for i in range(w):
            ux, uy, uz = caz[i] * ce, se, saz[i] * ce
            x = rot[0, 0] * ux + rot[0, 1] * uy + rot[0, 2] * uz
            y = rot[1, 0] * ux + rot[1, 1] * uy + rot[1, 2] * uz
            z = rot[2, 0] * ux + rot[2, 1] * uy + rot[2, 2] * uz
            basis = (0.282095, 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y,
                     1.092548 * y * z, 0.315392 * (3 * z * z - 1), 1.092548 * x * z, 0.546274 * (x * x - y * y))
            for c in range(3):
                v = rgb[j, i, c] * o
                for m in range(9):
                    acc[j, m, c] += basis[m] * v
    return acc


# ----------------------------------------------------------------------------- Lloyd + SH

@numba.njit(parallel=True, cache=True)
def _assign(dirs, centres, labels):  # pragma: no cover - compiled
    """Nearest centre (largest dot product) of each direction."""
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


@numba.njit(cache=True)
def _lloyd_pass(rgb, centres, cel, sel, sa, caz, saz, luma):  # pragma: no cover - compiled
    """One assignment + accumulation pass over the grid, directions built on the fly.

    Returns (k, 8): power RGB, luminance power, luminance-weighted direction sum, solid angle
    per Voronoi cell of `centres` (unrotated frame)."""
    h, w = rgb.shape[0], rgb.shape[1]
    k = centres.shape[0]
    acc = np.zeros((1, k, 8))
    # serial on purpose: a pass is ~10 ms per 10^5 pixels, and threads only add barrier waits
    # on a loaded machine
    for j in range(h):
        ce, se, o = cel[j], sel[j], sa[j]
        for i in range(w):
            dx, dy, dz = caz[i] * ce, se, saz[i] * ce
            best = -2.0
            bi = 0
            for c in range(k):
                v = dx * centres[c, 0] + dy * centres[c, 1] + dz * centres[c, 2]
                if v > best:
                    best = v
                    bi = c
            r, g, b = rgb[j, i, 0] * o, rgb[j, i, 1] * o, rgb[j, i, 2] * o
            y = luma[0] * r + luma[1] * g + luma[2] * b
            acc[0, bi, 0] += r
            acc[0, bi, 1] += g
            acc[0, bi, 2] += b
            acc[0, bi, 3] += y
            acc[0, bi, 4] += y * dx
            acc[0, bi, 5] += y * dy
            acc[0, bi, 6] += y * dz
            acc[0, bi, 7] += o
    return acc[0]


def _centroids(stats, centres):
    m = stats[:, 4:7]
    e = stats[:, 3]
    norm = np.linalg.norm(m, axis=1)
    ok = (e > 0) & (norm > 0)
    out = centres.copy()
    out[ok] = m[ok] / norm[ok, None]
    spread = np.zeros(len(centres))
    spread[ok] = np.sqrt(np.clip(1.0 - norm[ok] / e[ok], 0.0, None))
    return out, spread


def lloyd_sh(rgb: np.ndarray, n: int, rotate_deg: float = 0.0, iterations: int = 12,
             max_width: int = 512, with_sh: bool = True) -> LightSet:
    """takigi's sampler: median-cut start, Lloyd relaxation on energy, spread, SH9 correction.

    The start and the relaxation run on a copy box-downsampled (power-preserving) to at most
    `max_width` columns (an approximation: cell boundaries are resolved to that pixel size);
    the final cell powers, solid angles and spreads are summed on the full-resolution image.
    Everything runs in the unrotated frame; directions are rotated at the end.
    """
    h, w = rgb.shape[:2]
    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    f = 1
    while w // f > max_width and h % (2 * f) == 0 and w % (2 * f) == 0:
        f *= 2
    small = np.ascontiguousarray(downsample(rgb, f), dtype=np.float32)
    centres = median_cut(small, n).directions.copy()
    t_small = _tables(*small.shape[:2])
    for _ in range(iterations):
        stats = _lloyd_pass(small, centres, *t_small, LUMA)
        new, _ = _centroids(stats, centres)
        moved = np.max(np.arccos(np.clip(np.sum(new * centres, axis=1), -1, 1)))
        centres = new
        if moved < 1e-4:
            break
    stats = _lloyd_pass(rgb, centres, *_tables(h, w), LUMA)
    out_d, spread = _centroids(stats, centres)
    rot = rotation_y(rotate_deg)
    out_d = out_d @ rot.T
    e_rgb = stats[:, :3].copy()
    sh9 = panorama_sh9(rgb, rotate_deg) - sh.project_power(out_d, e_rgb) if with_sh else None
    return LightSet(directions=out_d, irradiance=e_rgb, solid_angle=stats[:, 7].copy(), spread=spread, sh9=sh9,
                    method="lloyd_sh", source={}, kinds=["region"] * n)
