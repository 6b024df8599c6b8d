"""Synthetic captures rendered with takigi's own models, for tests and benchmarks of the fit.

Not the project's virtual gonioreflectometer (takigi.sim, which renders sub-texel
micro-facets); this renders the model itself at known parameters, so a fit can be checked
against exact ground truth in isolation.
"""

from __future__ import annotations

import numpy as np

from takigi.capture.observations import from_arrays
from takigi.frames import dir_from_angles_deg, normalize
from takigi.models import get_model


def ogm_light_dirs(theta_step: float = 3.0, phi_step: float = 5.0, theta_max: float = 87.0) -> np.ndarray:
    """The OGM protocol's light directions (METHOD.md section 1): theta 0..87 step 3 x phi 0..355 step 5
    (2,160 directions), theta-major order."""
    th = np.arange(0.0, theta_max + 1e-9, theta_step)
    ph = np.arange(0.0, 360.0 - 1e-9, phi_step)
    T, P = np.meshgrid(th, ph, indexing="ij")
    return dir_from_angles_deg(T.ravel(), P.ravel())


def random_parameters(shape, rng, kind: str = "mixed") -> dict:
    """Random per-texel ground truth (H, W) of a plausible woven-fabric range."""
    H, W = shape
    tilt = rng.normal(0, 0.15, (H, W, 2))
    normal = normalize(np.concatenate([tilt, np.ones((H, W, 1))], axis=-1))
    sx = rng.uniform(0.1, 0.4, (H, W))
    sy = sx / rng.uniform(1.0, 3.0, (H, W))
    if kind == "gold":
        rho_d = rng.uniform(0.01, 0.05, (H, W, 1)) * np.array([1.0, 0.8, 0.4])
        rho_s = rng.uniform(0.5, 1.0, (H, W, 1)) * np.array([1.0, 0.78, 0.35])
    else:
        rho_d = rng.uniform(0.05, 0.6, (H, W, 3))
        rho_s = rng.uniform(0.05, 0.5, (H, W, 1)) * np.ones(3)
    return {"normal": normal, "psi": rng.uniform(0, np.pi, (H, W)), "sigma_x": sx, "sigma_y": sy,
            "rho_d": rho_d, "rho_s": rho_s}


def render(params: dict, light_dirs, view_dir=(0.0, 0.0, 1.0), model: str = "beckmann",
           rel_noise: float = 0.02, abs_noise: float = 0.002, rng=None, **options):
    """Observations (as from_arrays) of texels with `params`, plus camera-like noise:
    sigma^2 = (rel_noise R)^2 + abs_noise^2 (shot noise of the HDR merge and a read-noise floor)."""
    m = get_model(model)
    l = np.asarray(light_dirs)[:, None, None, :]
    v = np.asarray(view_dir, dtype=np.float64)
    R = m.reflectance(l, v, params["normal"][None], params["psi"][None], params["sigma_x"][None],
                      params["sigma_y"][None], params["rho_d"][None], params["rho_s"][None], **options)
    var = (rel_noise * R) ** 2 + abs_noise ** 2
    rng = rng or np.random.default_rng(0)
    obs = R + rng.normal(size=R.shape) * np.sqrt(var)
    return from_arrays(obs.astype(np.float32), light_dirs, view_dir, variance=var.astype(np.float32))
