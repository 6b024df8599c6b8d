"""Reflectance of a BTF level: the Python reference the viewer's shader is tested against.

docs/formats/btf.md, "How a level is evaluated":

    R(l, v) = t * R_model(l, v; n_hat, rho_d, rho_s = 0)
            + sum_{k: weight_k > 0} R_model(l, v; N_k, psi_k, sigma_x_k, sigma_y_k, rho_d = 0, rho_s_k)

At level 0 (t = 1, the material's lobes in the slots) this is exactly takigi.relight of the
fitted material, extra lobes included, wherever a texel has at most K lobes (tested). R is
a reflectance factor (docs/conventions.md).

The diffuse term is evaluated as both models define it, rho_d max(l.n, 0) where v.n > 0
too (as the viewer's btfPrepReflectance does), and an empty slot (weight 0) adds nothing:
the model is not called with rho_s = 0, which with beckmann's `fresnel` option would add
Schlick's (1 - l.h)^5 term of a lobe that is not there.
"""

from __future__ import annotations

import numpy as np

from takigi.btf.pyramid import BTF, BTFLevel
from takigi.errors import InputError
from takigi.frames import normalize
from takigi.models.geometry import dot3


def _dirs(d, name):
    d = np.asarray(d, dtype=np.float64)
    if d.ndim == 1:
        d = d[None]
    if d.ndim != 2 or d.shape[-1] != 3:
        raise InputError(f"must have shape (n, 3) or (3,), got {d.shape}", entry=name)
    return normalize(d)


def evaluate_texels(level: BTFLevel, model, light, view, options=None, rows=slice(None)) -> np.ndarray:
    """R (h, W, n, 3) of the texel rows `rows` of `level` for direction pairs light[i], view[i]
    (each (n, 3)); float64."""
    opts = dict(options or {})
    sl = (rows,)
    l = light[None, None]                       # (1, 1, n, 3)
    v = view[None, None]
    rho_d = level.rho_d[sl].astype(np.float64)[:, :, None, :]
    nh = level.diffuse_normal[sl].astype(np.float64)[:, :, None, :]
    t = level.diffuse_length[sl].astype(np.float64)[:, :, None, None]
    zeros3 = np.zeros(3)
    ci = dot3(l, nh)
    co = dot3(v, nh)
    R = t * rho_d * np.where((ci > 0) & (co > 0), ci, 0.0)[..., None]   # both models' diffuse term
    normals = level.lobe_normals()[sl]
    for k in range(level.lobes):
        w = level.weight[sl][..., k]
        if not np.any(w > 0):
            continue
        on = (w > 0)[:, :, None, None]
        rs = np.where(on[:, :, 0], level.rho_s[sl][..., k, :], 0.0).astype(np.float64)[:, :, None, :]
        with np.errstate(invalid="ignore"):
            spec = model.reflectance(l, v, normals[:, :, k][:, :, None, :], level.psi[sl][..., k][..., None],
                                     level.sigma[sl][..., k, 0][..., None], level.sigma[sl][..., k, 1][..., None],
                                     zeros3, rs, **opts)
        R = R + np.where(on, spec, 0.0)
    return R


def evaluate_level(btf: BTF, level: int, light_dirs, view_dir=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Reflectance factors (H_l, W_l, n, 3) of BTF level `level` for n light directions
    `light_dirs` (n, 3) and one view direction (3,) or one per light (n, 3), sample frame.

    The reference for the browser parity test; equal to takigi.relight at level 0."""
    from takigi.models import get_model
    if not 0 <= level < len(btf.levels):
        raise InputError(f"level {level} does not exist; the BTF has levels 0..{len(btf.levels) - 1}",
                         entry="level")
    l = _dirs(light_dirs, "light_dirs")
    v = _dirs(view_dir, "view_dir")
    if v.shape[0] == 1:
        v = np.broadcast_to(v, l.shape)
    if v.shape != l.shape:
        raise InputError(f"must be (3,) or ({l.shape[0]}, 3) to match light_dirs, got {v.shape}", entry="view_dir")
    model = get_model(btf.model)
    return evaluate_texels(btf.levels[level], model, l, v, btf.model_options)
