"""Accuracy of a fitted material against ground truth (the simulator's single-lobe truth),
and the HDR noise model the accuracy benchmark adds to noise-free renders.

Used by bench/bench_fit_accuracy.py and tests/fit/test_fit_sim.py.
"""

from __future__ import annotations

import numpy as np


def hdr_noise(R, rng):
    """(obs, var) float32: R plus Gaussian noise of an HDR merge of the OGM's 6 exposures,
    var = (0.01 R)^2 + 2e-5 R + (5e-4)^2 (constant ~1 % relative error over the merged
    range, a shot-noise term and a read-noise floor; reflectance-factor units)."""
    var = (0.01 * R) ** 2 + 2e-5 * np.maximum(R, 0) + 5e-4 ** 2
    return (R + rng.normal(size=R.shape) * np.sqrt(var)).astype(np.float32), var.astype(np.float32)


def parameter_errors(mat, truth) -> dict:
    """Median errors over truth.single_lobe texels (docs/fit.md, "Measured results"):
    normal angle (deg); |fit - truth| / |truth| of rho_d, rho_s RGB; |fit / truth - 1| of
    sigma_x, sigma_y after mapping the fit to the equivalent lobe (psi + 90 deg, sy, sx)
    nearer the truth; psi difference mod 180 (deg) where truth's sigma ratio >= 1.5.
    Also _single, _aniso: the texel counts."""
    sl = truth.single_lobe
    n_err = np.degrees(np.arccos(np.clip(np.sum(mat.normal * truth.normal, -1), -1, 1)))
    rel = lambda f, t: np.linalg.norm(f - t, axis=-1) / np.maximum(np.linalg.norm(t, axis=-1), 1e-12)  # noqa: E731
    dpsi = lambda a, b: np.degrees(np.abs((a - b + np.pi / 2) % np.pi - np.pi / 2))  # noqa: E731
    psi_a, psi_b = mat.psi, mat.psi + np.pi / 2
    ratio = np.maximum(truth.sigma_x, truth.sigma_y) / np.minimum(truth.sigma_x, truth.sigma_y)
    ea = np.abs(mat.sigma_x / truth.sigma_x - 1) + np.abs(mat.sigma_y / truth.sigma_y - 1)
    eb = np.abs(mat.sigma_y / truth.sigma_x - 1) + np.abs(mat.sigma_x / truth.sigma_y - 1)
    use_b = np.where(ratio >= 1.25, dpsi(psi_b, truth.psi) < dpsi(psi_a, truth.psi), eb < ea)
    sx = np.where(use_b, mat.sigma_y, mat.sigma_x)
    sy = np.where(use_b, mat.sigma_x, mat.sigma_y)
    psi = np.where(use_b, psi_b, psi_a)
    aniso = sl & (ratio >= 1.5)
    med = lambda a, m: float(np.median(a[m])) if m.any() else float("nan")  # noqa: E731
    return {"normal_deg": med(n_err, sl), "rho_d": med(rel(mat.rho_d, truth.rho_d), sl),
            "rho_s": med(rel(mat.rho_s, truth.rho_s), sl), "sigma_x": med(np.abs(sx / truth.sigma_x - 1), sl),
            "sigma_y": med(np.abs(sy / truth.sigma_y - 1), sl), "psi_deg": med(dpsi(psi, truth.psi), aniso),
            "_single": int(sl.sum()), "_aniso": int(aniso.sum())}


