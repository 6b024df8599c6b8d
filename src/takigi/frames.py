"""Directions and angles, as fixed in docs/conventions.md.

Sample frame: z = macro surface normal, x = texture u = weft, y = texture v = warp.
theta is measured from +z, phi from +x towards +y. Degrees in files and CLIs, radians
inside. Every direction vector points *away* from the surface (towards the light or the
camera).
"""

from __future__ import annotations

import numpy as np


def dir_from_angles_deg(theta_deg, phi_deg) -> np.ndarray:
    """Unit vectors (..., 3) from polar angle theta and azimuth phi, in degrees.

    >>> dir_from_angles_deg(0.0, 0.0).round(12).tolist()
    [0.0, 0.0, 1.0]
    >>> dir_from_angles_deg(90.0, 90.0).round(12).tolist()
    [0.0, 1.0, 0.0]
    """
    t = np.deg2rad(np.asarray(theta_deg, dtype=np.float64))
    p = np.deg2rad(np.asarray(phi_deg, dtype=np.float64))
    st = np.sin(t)
    return np.stack([st * np.cos(p), st * np.sin(p), np.cos(t)], axis=-1)


def angles_deg_from_dir(v) -> tuple[np.ndarray, np.ndarray]:
    """(theta, phi) in degrees of direction vectors (..., 3); phi in [0, 360)."""
    v = normalize(v)
    theta = np.rad2deg(np.arccos(np.clip(v[..., 2], -1.0, 1.0)))
    phi = np.rad2deg(np.arctan2(v[..., 1], v[..., 0])) % 360.0
    return theta, phi


def normalize(v, axis: int = -1) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.where(n > 0, n, 1.0)
