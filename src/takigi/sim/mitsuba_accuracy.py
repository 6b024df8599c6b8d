"""The fit's accuracy on a path-traced capture (docs/fit.md, "Accuracy on data that is not
the model"): a fitted material relit under the capture's held-out lights
(takigi.sim.mitsuba_capture, heldout.npz) against the path-traced truth.

relative RMSE = sqrt(sum (R_fit - R_true)^2 / sum R_true^2) over held-out lights, texels and
channels (the fit summary's `holdout.relative_rmse` formula), overall and per region of the
truth's region map (ground, strips or floats, borders); texels whose fit failed (NaN) are
counted as missing (`missing`), not as error. Lobes per texel and non-physical lobes
(takigi.fit.physical) are counted too.
"""

from __future__ import annotations

import numpy as np


def _rel(a, b, mask):
    d = (a - b)[:, mask]
    t = b[:, mask]
    den = float(np.sum(t.astype(np.float64) ** 2))
    return float(np.sqrt(np.sum(d.astype(np.float64) ** 2) / den)) if den > 0 else float("nan")


def heldout_errors(material, heldout: dict) -> dict:
    """material: a Material or a material directory (`takigi fit -o`). Returns {"overall", "by_region": {name: rmse}, "texels": {name: count}, "lobes": {k: texels},
    "nonphysical_lobes", "nonphysical_texels", "missing", "truth_mc_rel"} (module docstring)."""
    import os

    from takigi.fit.physical import nonphysical_lobes
    from takigi.relighting import relight

    if isinstance(material, (str, os.PathLike)):
        from takigi.material_io import read_material
        material = read_material(material)
    truth = np.asarray(heldout["reflectance"], np.float64)
    fit = relight(material, heldout["light_dirs"], tuple(heldout.get("view_dir", (0.0, 0.0, 1.0)))).astype(np.float64)
    ok = np.all(np.isfinite(fit), axis=(0, 3))
    region = np.asarray(heldout["region"])
    out = {"overall": _rel(fit, truth, ok), "by_region": {}, "texels": {}, "missing": int((~ok).sum()),
           "truth_mc_rel": float(heldout.get("mc_rel", np.nan))}
    for k, name in enumerate(heldout["regions"]):
        m = ok & (region == k)
        out["texels"][name] = int((region == k).sum())
        out["by_region"][name] = _rel(fit, truth, m) if m.any() else float("nan")
    counts = material.lobe_count()
    out["lobes"] = {int(k): int((counts == k).sum()) for k in np.unique(counts)}
    bad = nonphysical_lobes(material)
    out["nonphysical_lobes"] = int(bad.sum())
    out["nonphysical_texels"] = int(bad.any(axis=0).sum())
    return out


def format_errors(e: dict) -> str:
    """One line per figure, for the bench log and the test's report."""
    reg = ", ".join(f"{k} {v:.4f} ({e['texels'][k]} texels)" for k, v in e["by_region"].items())
    lobes = ", ".join(f"{k}: {v}" for k, v in sorted(e["lobes"].items()))
    return (f"held-out relative RMSE {e['overall']:.4f} (truth's own MC noise {e['truth_mc_rel']:.4f}); "
            f"by region: {reg}; lobes per texel {{{lobes}}}; non-physical lobes {e['nonphysical_lobes']} "
            f"in {e['nonphysical_texels']} texels; missing texels {e['missing']}")
