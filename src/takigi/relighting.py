"""Relighting a fitted material (issue 3): the BTF rendered for any light and view directions.

`relight(material, light_dirs, view_dir)` returns reflectance factors R (docs/conventions.md),
shape (lights, H, W, 3), by evaluating the material's model (takigi.models, numpy reference)
per texel. Texels whose fit failed (FLAG_TOO_FEW: NaN parameters) come out NaN.
"""

from __future__ import annotations

import os

import numpy as np

from takigi.errors import InputError
from takigi.frames import normalize
from takigi.material import Material
from takigi.models import get_model


def _as_material(material) -> Material:
    if isinstance(material, Material):
        return material
    if isinstance(material, (str, os.PathLike)):
        from takigi.material_io import read_material
        return read_material(material)
    raise InputError(f"expected a takigi.material.Material or a material directory, got {type(material).__name__}",
                     entry="material")


def _dirs(d, name):
    d = np.atleast_2d(np.asarray(d, dtype=np.float64))
    if d.shape[-1] != 3 or d.ndim != 2 or not np.all(np.isfinite(d)):
        raise InputError(f"must be finite 3-vectors of shape (n, 3) or (3,), got shape {d.shape}", entry=name)
    n = np.linalg.norm(d, axis=1)
    if np.any(n == 0):
        raise InputError("has a zero-length direction", entry=name)
    return normalize(d)


def relight(material, light_dirs, view_dir=(0.0, 0.0, 1.0)) -> np.ndarray:
    """R (lights, H, W, 3) float32 for directions in the sample frame (towards light / camera).

    light_dirs (lights, 3) or (3,); view_dir (3,). Directions need not be unit (they are
    normalised); below-horizon directions give R = 0 (the models' cosines)."""
    mat = _as_material(material)
    m = get_model(mat.model)
    opts = dict(mat.metadata.get("options", {})) if mat.metadata else {}
    opts = {k: v for k, v in opts.items() if k in m.DEFAULT_OPTIONS}
    ls = _dirs(light_dirs, "light_dirs")
    v = _dirs(view_dir, "view_dir")[0]
    H, W = mat.shape
    out = np.empty((len(ls), H, W, 3), dtype=np.float32)
    normal = np.asarray(mat.normal, dtype=np.float64)
    for i, l in enumerate(ls):
        with np.errstate(invalid="ignore"):
            out[i] = m.reflectance(l, v, normal, mat.psi, mat.sigma_x, mat.sigma_y, mat.rho_d, mat.rho_s, **opts)
    return out


def tone_map(rgb: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """8-bit sRGB of linear HDR values: Reinhard x / (1 + x) on exposure * rgb, then the sRGB
    transfer curve (IEC 61966-2-1). NaN shows as magenta (a texel without a fit)."""
    x = np.nan_to_num(np.asarray(rgb, dtype=np.float64) * exposure, nan=-1.0)
    nan = np.any(x < -0.5, axis=-1)
    x = np.clip(x, 0.0, None)
    x = x / (1.0 + x)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    img = np.clip(np.round(s * 255), 0, 255).astype(np.uint8)
    img[nan] = (255, 0, 255)
    return img
