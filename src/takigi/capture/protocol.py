"""Measurement protocols: the light directions and exposures of a capture.

The paper's OGM protocol (METHOD.md section 1): camera fixed overhead; light elevation
theta 0..87 deg in 3 deg steps (30 values), azimuth phi 0..355 deg in 5 deg steps (72
values): 2,160 light positions, each shot at 6 exposures (1/4000, 1/640, 1/125, 1/20,
1/4, 1 s): 12,960 images. At theta = 0 the 72 azimuths are one direction reached with the
lamp arm at 72 different azimuths; they stay 72 positions (as on the machine).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takigi.errors import InputError
from takigi.frames import dir_from_angles_deg

OGM_EXPOSURES_S = (1 / 4000, 1 / 640, 1 / 125, 1 / 20, 1 / 4, 1.0)


@dataclass
class Protocol:
    theta_deg: np.ndarray      # (L,)
    phi_deg: np.ndarray        # (L,)
    exposures_s: tuple[float, ...]

    @property
    def light_dirs(self) -> np.ndarray:
        return dir_from_angles_deg(self.theta_deg, self.phi_deg)

    def __len__(self) -> int:
        return len(self.theta_deg)

    def to_json(self) -> dict:
        return {"format": "takigi.protocol", "version": 1,
                "exposures_s": list(self.exposures_s),
                "lights": [{"theta_deg": float(t), "phi_deg": float(p)}
                           for t, p in zip(self.theta_deg, self.phi_deg)]}


def ogm_protocol(theta_step_deg: float = 3.0, phi_step_deg: float = 5.0, theta_max_deg: float = 87.0,
                 exposures_s=OGM_EXPOSURES_S) -> Protocol:
    """The OGM grid (theta-major: all phi of theta 0, then theta 3, ...).

    Reduced protocols for quick runs: e.g. theta_step_deg=9, phi_step_deg=15."""
    for name, v in (("theta_step_deg", theta_step_deg), ("phi_step_deg", phi_step_deg)):
        if not (v > 0):
            raise InputError(f"must be > 0, got {v}", entry=name)
    if not (0 <= theta_max_deg < 90):
        raise InputError(f"must be in [0, 90), got {theta_max_deg}; lights below the horizon see nothing",
                         entry="theta_max_deg")
    ex = tuple(float(e) for e in exposures_s)
    if not ex or any(not (e > 0) for e in ex):
        raise InputError(f"exposure times must be > 0 seconds, got {list(exposures_s)}", entry="exposures_s")
    if len(set(ex)) != len(ex):
        raise InputError(f"exposure times must be distinct, got {list(ex)}", entry="exposures_s")
    thetas = np.arange(0.0, theta_max_deg + 1e-9, theta_step_deg)
    phis = np.arange(0.0, 360.0 - 1e-9, phi_step_deg)
    t, p = np.meshgrid(thetas, phis, indexing="ij")
    return Protocol(t.ravel(), p.ravel(), tuple(sorted(ex)))
