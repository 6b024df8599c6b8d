"""Order-2 real spherical harmonics for irradiance (Ramamoorthi and Hanrahan 2001).

"An efficient representation for irradiance environment maps", SIGGRAPH 2001: radiance
coefficients L_lm (eq. 10, projected on the real SH basis Y_lm) give the irradiance
E(n) = sum_lm A_l L_lm Y_lm(n) with A_0 = pi, A_1 = 2 pi / 3, A_2 = pi / 4 (eq. 7-9).
Basis order and constants are those of three.js `SphericalHarmonics3` (the viewer builds a
`THREE.LightProbe` from these coefficients): (x, y, z) is the scene-frame unit direction.
"""

from __future__ import annotations

import numpy as np

# A_l per coefficient (band 0, 1, 1, 1, 2, ...)
A_L = np.array([np.pi] + [2 * np.pi / 3] * 3 + [np.pi / 4] * 5)


def basis(d: np.ndarray) -> np.ndarray:
    """(..., 9) real SH basis Y_lm at unit directions d (..., 3), three.js order."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([
        0.282095 * np.ones_like(x),
        0.488603 * y, 0.488603 * z, 0.488603 * x,
        1.092548 * x * y, 1.092548 * y * z, 0.315392 * (3 * z * z - 1),
        1.092548 * x * z, 0.546274 * (x * x - y * y)], axis=-1)


def project_power(directions: np.ndarray, power: np.ndarray) -> np.ndarray:
    """(9, C) radiance SH coefficients of a sum of deltas: sum_p power_p Y(omega_p).

    For a panorama, power = radiance x pixel solid angle (the quadrature of eq. 10).
    """
    d = directions.reshape(-1, 3)
    p = power.reshape(d.shape[0], -1)
    return basis(d).T @ p


def irradiance(coeffs: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(..., C) irradiance E(n) of radiance coefficients (9, C), eq. 13 of the paper."""
    return (basis(normals) * A_L) @ coeffs
