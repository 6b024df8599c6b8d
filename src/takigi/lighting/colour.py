"""Spectra to linear Rec.709: CIE 1931 2-degree colour matching functions and Planck's law.

CMFs: CIE 1931 standard colorimetric observer, 380-780 nm at 10 nm (CIE 015:2004, table T.4;
the same numbers as CIE S 014-1). XYZ -> linear Rec.709/sRGB: IEC 61966-2-1 matrix (D65).
Convention (docs/conventions.md): a channel value is the spectral quantity integrated against
the Rec.709 matching functions, so Y is in W (...) and 683 Y is the photometric quantity
(lm, cd/m^2, lux).
"""

from __future__ import annotations

import numpy as np

WAVELENGTHS_NM = np.arange(380.0, 781.0, 10.0)
# x_bar, y_bar, z_bar (CIE 015:2004 table T.4, 10 nm)
CMF = np.array([
    (0.001368, 0.000039, 0.006450), (0.004243, 0.000120, 0.020050), (0.014310, 0.000396, 0.067850),
    (0.043510, 0.001210, 0.207400), (0.134380, 0.004000, 0.645600), (0.283900, 0.011600, 1.385600),
    (0.348280, 0.023000, 1.747060), (0.336200, 0.038000, 1.772110), (0.290800, 0.060000, 1.669200),
    (0.195360, 0.090980, 1.287640), (0.095640, 0.139020, 0.812950), (0.032010, 0.208020, 0.465180),
    (0.004900, 0.323000, 0.272000), (0.009300, 0.503000, 0.158200), (0.063270, 0.710000, 0.078250),
    (0.165500, 0.862000, 0.042160), (0.290400, 0.954000, 0.020300), (0.433450, 0.994950, 0.008750),
    (0.594500, 0.995000, 0.003900), (0.762100, 0.952000, 0.002100), (0.916300, 0.870000, 0.001650),
    (1.026300, 0.757000, 0.001100), (1.062200, 0.631000, 0.000800), (1.002600, 0.503000, 0.000340),
    (0.854450, 0.381000, 0.000190), (0.642400, 0.265000, 0.000050), (0.447900, 0.175000, 0.000020),
    (0.283500, 0.107000, 0.000000), (0.164900, 0.061000, 0.000000), (0.087400, 0.032000, 0.000000),
    (0.046770, 0.017000, 0.000000), (0.022700, 0.008210, 0.000000), (0.011359, 0.004102, 0.000000),
    (0.005790, 0.002091, 0.000000), (0.002899, 0.001047, 0.000000), (0.001440, 0.000520, 0.000000),
    (0.000690, 0.000249, 0.000000), (0.000332, 0.000120, 0.000000), (0.000166, 0.000060, 0.000000),
    (0.000083, 0.000030, 0.000000), (0.000042, 0.000015, 0.000000),
])
XYZ_TO_REC709 = np.array([[3.2406, -1.5372, -0.4986],
                          [-0.9689, 1.8758, 0.0415],
                          [0.0557, -0.2040, 1.0570]])
K_M = 683.0  # lm/W, luminous efficacy at 555 nm


def cmf(wavelengths_nm: np.ndarray) -> np.ndarray:
    """(n, 3) CMFs interpolated linearly at the given wavelengths (0 outside 380-780 nm)."""
    w = np.asarray(wavelengths_nm, dtype=np.float64)
    return np.stack([np.interp(w, WAVELENGTHS_NM, CMF[:, i], left=0, right=0) for i in range(3)], axis=-1)


def spectrum_to_rgb(spectrum: np.ndarray, wavelengths_nm: np.ndarray, d_lambda_nm: float) -> np.ndarray:
    """(..., 3) linear Rec.709 of spectra (..., n) per nm sampled at wavelengths (rectangle rule)."""
    xyz = spectrum @ cmf(wavelengths_nm) * d_lambda_nm
    return xyz @ XYZ_TO_REC709.T


def planck(wavelength_nm: np.ndarray, temperature_k: float) -> np.ndarray:
    """Blackbody spectral radiance, W m^-2 sr^-1 nm^-1 (Planck's law)."""
    h, c, k = 6.62607015e-34, 2.99792458e8, 1.380649e-23
    lam = np.asarray(wavelength_nm, dtype=np.float64) * 1e-9
    return 2 * h * c * c / lam ** 5 / np.expm1(h * c / (lam * k * temperature_k)) * 1e-9


def blackbody_rgb(temperature_k: float) -> np.ndarray:
    """Linear Rec.709 of a blackbody, normalised to luminance Y = 1 (colour only)."""
    s = planck(WAVELENGTHS_NM, temperature_k)
    xyz = s @ CMF
    rgb = XYZ_TO_REC709 @ (xyz / xyz[1])
    return rgb


def blackbody_xy(temperature_k: float) -> tuple[float, float]:
    xyz = planck(WAVELENGTHS_NM, temperature_k) @ CMF
    return float(xyz[0] / xyz.sum()), float(xyz[1] / xyz.sum())
