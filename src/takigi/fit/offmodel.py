"""Test captures that are not the fit's model: 1, 2 or 3 lobes per texel plus terms the model lacks.

Why: takigi.fit.synthetic renders the fit's own single-lobe model, and takigi.sim the mean
of sub-facet lobes of that model; neither has a term the fit cannot represent. Here each
texel is the sum of K_true in {1, 2, 3} beckmann lobes (takigi.models.beckmann's numpy
`reflectance`; lobe 1 with the diffuse term) with normals far enough apart that each lobe
is its own peak, times a soft shadowing factor, plus a Fresnel-weighted sheen:

    R(l) = S(l) [ sum_k f_k(l) ] + rho_sh F(l)      S = 1 - exp(-cos(theta_l) / SHADOW_DEPTH)
                                                    F = (1 - cos(theta_l))^5  (Schlick 1994)

S is the visible fraction of a surface whose yarns shadow each other towards grazing light,
F the grazing rise of a fibre sheen; neither is in the fit's model, so even a texel with
the right lobe count has a systematic residual (of a few 1e-3 reflectance factor). Noise:
var = (rel_noise R)^2 + abs_noise^2, as takigi.fit.synthetic.render.

The true lobe counts cycle 1, 2, 3 over the texels (row-major), so a map holds a third
of each.
"""

from __future__ import annotations

import numpy as np

from takigi.frames import normalize
from takigi.models import get_model

SHADOW_DEPTH = 0.12
LOBE_SLOPES = ((0.0, 0.0), (0.42, 0.08), (-0.30, 0.36))   # lobe normals' slopes (a, b) around the texel's tilt


def true_lobe_counts(shape):
    """(H, W) int: 1, 2, 3 cycling over the texels in row-major order."""
    H, W = shape
    return (np.arange(H * W) % 3 + 1).reshape(H, W)


def parameters(shape, rng):
    """Per-texel ground truth: a dict of (H, W, 3, ...) arrays over lobe slots 0..2 (slots at
    or beyond the texel's true count have rho_s 0) and rho_d (H, W, 3), rho_sh (H, W)."""
    H, W = shape
    K = true_lobe_counts(shape)
    tilt = rng.normal(0.0, 0.08, (H, W, 1, 2))
    slopes = tilt + np.asarray(LOBE_SLOPES)[None, None] + rng.normal(0.0, 0.03, (H, W, 3, 2))
    normal = normalize(np.concatenate([slopes, np.ones((H, W, 3, 1))], axis=-1))
    sx = rng.uniform(0.08, 0.2, (H, W, 3))
    sy = sx / rng.uniform(1.0, 2.0, (H, W, 3))
    rho_s = rng.uniform(0.25, 0.6, (H, W, 3, 1)) * rng.uniform(0.7, 1.0, (H, W, 3, 3))
    rho_s = np.where((np.arange(3)[None, None, :] < K[..., None])[..., None], rho_s, 0.0)
    return {"lobes": K, "normal": normal, "psi": rng.uniform(0, np.pi, (H, W, 3)), "sigma_x": sx,
            "sigma_y": sy, "rho_s": rho_s, "rho_d": rng.uniform(0.1, 0.5, (H, W, 3)),
            "rho_sh": rng.uniform(0.02, 0.06, (H, W))}


def reflectance(params, light_dirs, view_dir=(0.0, 0.0, 1.0), off_model=True):
    """R (L, H, W, 3) noise-free (module docstring); off_model False: the lobes alone (no
    shadowing factor, no sheen), the fit's own model."""
    m = get_model("beckmann")
    l = np.asarray(light_dirs, np.float64)[:, None, None, :]
    v = np.asarray(view_dir, np.float64)
    out = 0.0
    for k in range(3):
        rd = params["rho_d"] if k == 0 else np.zeros_like(params["rho_d"])
        out = out + m.reflectance(l, v, params["normal"][None, :, :, k], params["psi"][None, :, :, k],
                                  params["sigma_x"][None, :, :, k], params["sigma_y"][None, :, :, k], rd[None],
                                  params["rho_s"][None, :, :, k], shadowing=True)
    if not off_model:
        return out
    cos = np.clip(l[..., 2], 0.0, 1.0)[..., None]
    shadow = 1.0 - np.exp(-cos / SHADOW_DEPTH)
    sheen = params["rho_sh"][None, ..., None] * (1.0 - cos) ** 5
    return shadow * out + sheen


def render(params, light_dirs, view_dir=(0.0, 0.0, 1.0), rel_noise=0.01, abs_noise=5e-4, rng=None,
           off_model=True):
    """(obs float32 (L, H, W, 3), true variance float32, noise-free R float64)."""
    R = reflectance(params, light_dirs, view_dir, off_model)
    var = (rel_noise * R) ** 2 + abs_noise ** 2
    rng = rng or np.random.default_rng(0)
    obs = R + rng.standard_normal(R.shape) * np.sqrt(var)
    return obs.astype(np.float32), var.astype(np.float32), R
