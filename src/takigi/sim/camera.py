"""Camera model of the virtual gonioreflectometer (docs/capture.md, "Camera model").

Signal of pixel (x, y) for a light l at exposure t, in electrons:

    e = R(l, v) * F_l(x, y) * K * t,    F_l = V(x, y) * D^2 / |D l - X|^2

R the texel's reflectance factor (docs/conventions.md), K = white_rate_e_per_s the
electrons per second a perfect white diffuser lit at normal incidence gives at the centre
of the field, F_l the lamp fall-off (a point lamp at lamp_distance_m D along l, inverse
square law over the sample; approximation: the change of light *direction* across the
sample is ignored) times a cos^4-like vignetting V = 1 - vignetting * (r / r_max)^2.
White references see the same F_l, so the merge divides it out.

Noise: shot noise (Poisson, approximated by a Gaussian of variance e: accurate above ~20
electrons, where read noise already dominates below) plus Gaussian read noise; the sum is
clipped at the full well (saturation) and quantised: 8-bit codes through the sRGB transfer
curve (an "sRGB-like" camera JPEG response; the merge must recover it), or 12/14-bit
linear RAW-like codes above a black level, stored in 16-bit PNGs.
Defaults: full well 20,000 e-, read noise 5 e-, K = 1.5e6 e-/s (a white diffuser at
normal incidence fills ~60 % of the well at 1/125 s).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from takigi.capture.response import linear_to_srgb


_LUT_SIZE = 2 ** 20
_LUT: list = []


def _srgb_lut() -> np.ndarray:
    if not _LUT:
        _LUT.append(np.round(linear_to_srgb(np.arange(_LUT_SIZE) / (_LUT_SIZE - 1)) * 255.0).astype(np.uint8))
    return _LUT[0]


@dataclass
class Camera:
    bit_depth: int = 8                 # 8: sRGB-like 8-bit; 12 or 14: linear RAW-like
    full_well_e: float = 20000.0
    read_noise_e: float = 5.0
    white_rate_e_per_s: float = 1.5e6
    black_level: int = 0               # linear modes: e.g. 512 for 14-bit
    lamp_distance_m: float = 0.25
    vignetting: float = 0.08

    @property
    def white_level(self) -> int:
        return 2 ** self.bit_depth - 1

    @property
    def gain_e_per_dn(self) -> float:
        return self.full_well_e / (self.white_level - self.black_level)

    def manifest_camera(self, response: str) -> dict:
        d = {"model": "takigi virtual gonioreflectometer", "bit_depth": self.bit_depth,
             "black_level": self.black_level, "white_level": self.white_level,
             "response": response if self.bit_depth == 8 else "linear",
             "full_well_e": self.full_well_e, "read_noise_e": self.read_noise_e,
             "saturation": 0.98, "near_black_dn": 2.0 if self.bit_depth == 8 else 4.0 * self.read_noise_e
             / self.gain_e_per_dn}
        d["simulation"] = asdict(self)
        return d

    def falloff(self, light_dir, height: int, width: int, size_m) -> np.ndarray:
        """F_l (H, W): inverse-square lamp fall-off times vignetting (module docstring)."""
        wx, wy = size_m
        x = (np.arange(width) + 0.5) / width * wx - 0.5 * wx
        y = (np.arange(height) + 0.5) / height * wy - 0.5 * wy
        yy, xx = np.meshgrid(y, x, indexing="ij")
        p = self.lamp_distance_m * np.asarray(light_dir, np.float64)
        d2 = (p[0] - xx) ** 2 + (p[1] - yy) ** 2 + p[2] ** 2
        r2 = (xx ** 2 + yy ** 2) / (0.25 * (wx * wx + wy * wy))
        return (self.lamp_distance_m ** 2 / d2) * (1.0 - self.vignetting * r2)

    def expose(self, radiance_e_per_s: np.ndarray, exposure_s: float, rng) -> np.ndarray:
        """Codes (H, W, 3) for a mean electron rate (H, W, 3) and exposure (module docstring)."""
        e = radiance_e_per_s.astype(np.float32) * np.float32(exposure_s)
        noise = rng.standard_normal(e.shape, dtype=np.float32)
        e = e + noise * np.sqrt(np.maximum(e, 0) + np.float32(self.read_noise_e ** 2))
        e = np.clip(e, 0, self.full_well_e)
        if self.bit_depth == 8:
            # sRGB encoding through a 2^20-entry table of the linear fraction (approximation:
            # the linear value is rounded to 1e-6 of the well first, far below the noise)
            idx = (e * np.float32((_LUT_SIZE - 1) / self.full_well_e) + np.float32(0.5)).astype(np.int32)
            return _srgb_lut()[idx]
        dn = self.black_level + e / self.gain_e_per_dn
        return np.clip(np.round(dn), 0, self.white_level).astype(np.uint16)


@dataclass
class LogCurveCamera(Camera):
    """A camera the merge was not written for: the same noise (shot + read, clipped at the
    full well) with a 12,000 e- well, 8 e- read noise and 8-bit codes through the log-like
    curve z = 255 ln(1 + a x) / ln(1 + a), x = electrons / full well, which a capture's
    merge must recover (`camera.response: "recover"`); the tests' and benches' unseen camera."""
    full_well_e: float = 12000.0
    read_noise_e: float = 8.0
    log_a: float = 30.0

    def inverse_response(self, z) -> np.ndarray:
        """x(z) = (exp(z / 255 ln(1 + a)) - 1) / a: the linear fraction of the well of code z."""
        return np.expm1(np.asarray(z, np.float64) / 255.0 * np.log1p(self.log_a)) / self.log_a

    def expose(self, radiance_e_per_s: np.ndarray, exposure_s: float, rng) -> np.ndarray:
        e = radiance_e_per_s.astype(np.float64) * exposure_s
        e = e + rng.standard_normal(e.shape) * np.sqrt(np.maximum(e, 0.0) + self.read_noise_e ** 2)
        x = np.clip(e, 0.0, self.full_well_e) / self.full_well_e
        return np.round(255.0 * np.log1p(self.log_a * x) / np.log1p(self.log_a)).astype(np.uint8)
