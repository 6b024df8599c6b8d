"""Noise-free rendering of a swatch: what an ideal gonioreflectometer would measure.

Each texel's reflectance factor (docs/conventions.md) is the mean over its S sub-facets
of the shared beckmann model (takigi.models.beckmann, the one source of truth for the
maths):

    R_texel(l, v) = (1/S) sum_k beckmann.reflectance(l, v, n_k, psi_k, sx_k, sy_k, rho_d,k, rho_s,k)

(approximation: sub-facets are equal-area and see the same light and view, the sample
being small beside the lamp distance; fall-off across the sample is the camera model's,
takigi.sim.camera, and is divided out again by the white references).

Two implementations of the same sum: ``method="kernel"`` (default) runs the model's own
compiled kernel (``basis_grad``: R_c = rho_d,c A + rho_s,c B + C) in a parallel numba
loop; ``method="reference"`` calls the model's numpy ``reflectance``.
tests/capture/test_sim.py holds the two together.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np
from numba import njit, prange

from takigi.frames import normalize
from takigi.models.beckmann import basis_grad as _beckmann_basis_grad
from takigi.models.geometry import frame_grad as _frame_grad


def _dirs(d, n=None):
    d = np.asarray(d, dtype=np.float64)
    if d.ndim == 1:
        d = d[None]
    if n is not None and d.shape[0] == 1 and n > 1:
        d = np.broadcast_to(d, (n, 3))
    return np.ascontiguousarray(normalize(d))


# The compiled sum serves the simulator's model, beckmann (module docstring); other models
# take the numpy reference path. Module level so numba caches it on disk.
@njit(parallel=True, cache=True)
def _kern_beckmann(lights, views, frs, sx, sy, rho_d, rho_s, opt_g, opt_f, out):
    n_l = lights.shape[0]
    n_t = out.shape[1]
    n_s = frs.shape[0] // n_t
    for t in prange(n_t):
        g = np.empty((6, 4))
        o = np.empty(18)
        h = np.empty(3)
        wk = np.empty(25)
        wk3 = np.empty((2, 3, 4))
        for ib in range(n_l):
            l = lights[ib]
            v = views[ib]
            hx, hy, hz = l[0] + v[0], l[1] + v[1], l[2] + v[2]
            nn = np.sqrt(hx * hx + hy * hy + hz * hz)
            h[0], h[1], h[2] = hx / nn, hy / nn, hz / nn
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            for s in range(n_s):
                p = t * n_s + s
                _beckmann_basis_grad(l, v, h, frs[p], sx[p], sy[p], opt_g, opt_f, g, wk, wk3, o)
                a0 += rho_d[p, 0] * o[0] + rho_s[p, 0] * o[1] + o[2]
                a1 += rho_d[p, 1] * o[0] + rho_s[p, 1] * o[1] + o[2]
                a2 += rho_d[p, 2] * o[0] + rho_s[p, 2] * o[1] + o[2]
            out[ib, t, 0] = a0 / n_s
            out[ib, t, 1] = a1 / n_s
            out[ib, t, 2] = a2 / n_s


@njit(cache=True)
def _frames(a, b, psi, frs):
    for p in range(a.shape[0]):
        _frame_grad(a[p], b[p], psi[p], frs[p])


def _packed(swatch):
    """Sub-facet parameters flattened texel-major (texel, sub-facet), frames precomputed."""
    cache = getattr(swatch, "_packed_cache", None)
    if cache is not None:
        return cache
    s, h, w = swatch.psi.shape

    def flat(x):
        return np.ascontiguousarray(np.moveaxis(x, 0, 2).reshape((h * w * s,) + x.shape[3:]), dtype=np.float64)

    n = flat(swatch.normal)
    frs = np.empty((len(n), 12, 3))
    _frames(n[:, 0] / n[:, 2], n[:, 1] / n[:, 2], flat(swatch.psi), frs)
    cache = (frs, flat(swatch.sigma_x), flat(swatch.sigma_y), flat(swatch.rho_d), flat(swatch.rho_s))
    swatch._packed_cache = cache
    return cache


def iter_noise_free(swatch, light_dirs, view_dirs=(0.0, 0.0, 1.0), batch: int | None = None,
                    model: str = "beckmann", method: str = "kernel",
                    **options) -> Iterator[tuple[int, np.ndarray]]:
    """Yield (first_light_index, R (B, H, W, 3) float32) over batches of lights.

    method="kernel" runs the compiled beckmann sum; a model other than beckmann always uses
    the numpy reference (same result, slower)."""
    from takigi.models import get_model

    mod = get_model(model)
    lights = _dirs(light_dirs)
    views = _dirs(view_dirs, len(lights))
    if views.shape != lights.shape:
        raise ValueError(f"view_dirs must be (3,) or ({len(lights)}, 3), got {views.shape}")
    s, h, w = swatch.psi.shape
    if method == "reference" or (method == "kernel" and model != "beckmann"):
        batch = batch or max(1, int(2_000_000 // (s * h * w)))
        args = (swatch.normal[None], swatch.psi[None], swatch.sigma_x[None], swatch.sigma_y[None],
                swatch.rho_d[None], swatch.rho_s[None])
        for i in range(0, len(lights), batch):
            r = mod.reflectance(lights[i:i + batch, None, None, None, :], views[i:i + batch, None, None, None, :],
                                *args, **options)
            yield i, r.mean(axis=1).astype(np.float32)
        return
    if method != "kernel":
        raise ValueError(f"method must be 'kernel' or 'reference', got {method!r}")
    o = {**mod.DEFAULT_OPTIONS, **options}
    opt_g = 1.0 if o.get("shadowing", False) else 0.0
    opt_f = 1.0 if o.get("fresnel", False) else 0.0
    frs, sx, sy, rho_d, rho_s = _packed(swatch)
    batch = batch or max(1, min(len(lights), int(8_000_000 // (h * w * 3))))
    out = np.empty((batch, h * w, 3))
    for i in range(0, len(lights), batch):
        n = min(batch, len(lights) - i)
        _kern_beckmann(lights[i:i + n], views[i:i + n], frs, sx, sy, rho_d, rho_s, opt_g, opt_f, out[:n])
        yield i, out[:n].reshape(n, h, w, 3).astype(np.float32)


def noise_free(swatch, light_dirs, view_dirs=(0.0, 0.0, 1.0), model: str = "beckmann",
               method: str = "kernel", **options) -> np.ndarray:
    """Noise-free reflectance factors (L, H, W, 3) float32 of a swatch (module docstring).

    light_dirs (L, 3) and view_dirs (3,) or (L, 3): unit vectors from the sample towards the
    light / camera, sample frame. Holds the whole result in memory: for large captures use
    iter_noise_free.
    """
    lights = _dirs(light_dirs)
    s, h, w = swatch.psi.shape
    out = np.empty((len(lights), h, w, 3), np.float32)
    for i, r in iter_noise_free(swatch, lights, view_dirs, model=model, method=method, **options):
        out[i:i + len(r)] = r
    return out
