"""Physically implausible specular lobes in a fitted material: found, and dropped before
export (docs/fit.md, "Accuracy on data that is not the model").

Why: a lobe whose peak no measured light reaches (a normal tilted past ~45 degrees under
an overhead camera, or a lobe between the lights of a reduced protocol) is fitted on its
flank only, where rho_s and sigma trade off freely: the fit can return rho_s ~1e14 with
sigma at its lower bound, harmless at the measured lights and wildly wrong anywhere else
(another view, a held-out light, a coarser BTF level that averages it in).

Criterion (per lobe): its slope-space mass, the model's `lobe_mass` (beckmann: rho_s;
paper: pi rho_s sigma_x sigma_y; takigi.models), in luminance (Rec.709 weights), is at most
`MAX_MASS` = 2 perfect mirror facets. A facet reflects at most what falls on it: a single
lobe of mass 1 is a perfect mirror (takigi.models.beckmann: int f_r cos <= 1 for rho_s = 1);
2 leaves room for the fit's trade-off between a lobe and the diffuse term, and for a
texel's facets tilted towards the camera (the same bound as takigi.btf.quality's
`plausible_texels`). Non-finite parameters also count as non-physical.

`drop_nonphysical` empties each such lobe (rho_s = 0: an extra slot becomes empty; the
primary lobe keeps its normal and the texel its diffuse term), so what is exported is the
rest of the texel's fit. The fit's hook: call it on the fitted Material before it is
written (takigi.fit.core.fit), or refit those texels with the lobe removed.
"""

from __future__ import annotations

import numpy as np

MAX_MASS = 2.0
_LUM = np.array([0.2126, 0.7152, 0.0722])


def nonphysical_lobes(material, max_mass: float = MAX_MASS) -> np.ndarray:
    """(lobes, H, W) bool: lobe k of texel (y, x) is non-physical (module docstring). Lobe
    0 is the primary one, then the material's extra slots; empty slots are never flagged;
    texels whose fit failed (NaN everywhere, flag too_few_lights) are not flagged either."""
    from takigi.models import get_model
    model = get_model(material.model)
    out = []
    failed = ~np.isfinite(np.asarray(material.rho_d, np.float64)).all(axis=-1)
    for k, (rho_s, _normal, _psi, sx, sy) in enumerate(material.lobes()):
        rho_s = np.asarray(rho_s, np.float64)
        sx, sy = np.asarray(sx, np.float64), np.asarray(sy, np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            mass = np.asarray(model.lobe_mass(rho_s, sx, sy), np.float64) @ _LUM
        empty = np.all(rho_s == 0, axis=-1) if k > 0 else np.zeros(failed.shape, bool)
        bad = ~np.isfinite(mass) | (mass > max_mass) | ~np.isfinite(sx) | ~np.isfinite(sy)
        out.append(bad & ~empty & ~failed)
    return np.stack(out)


def drop_nonphysical(material, max_mass: float = MAX_MASS):
    """(material with every non-physical lobe's rho_s set to 0, (lobes, H, W) mask of the
    lobes dropped). The material is copied, not changed in place."""
    import copy
    bad = nonphysical_lobes(material, max_mass)
    if not bad.any():
        return material, bad
    mat = copy.copy(material)
    mat.rho_s = np.where(bad[0][..., None], 0.0, material.rho_s).astype(material.rho_s.dtype)
    if material.extra_lobes is not None and bad.shape[0] > 1:
        e = copy.copy(material.extra_lobes)
        e.rho_s = np.where(bad[1:][..., None], 0.0, e.rho_s).astype(e.rho_s.dtype)
        mat.extra_lobes = e
    return mat, bad
