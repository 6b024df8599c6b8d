"""A fitted level-0 material: per-texel parameter maps (the BTF of paper section 3.2).

This is the in-memory contract between the fit (takigi.fit), relighting, the pyramid
(takigi.btf) and the bundle. On-disk layout: docs/formats/material.md.

All maps are (H, W) or (H, W, 3) float32 in the sample frame (docs/conventions.md):
- rho_d   (H, W, 3)  diffuse albedo, linear Rec.709 RGB (reflectance factor at normal incidence)
- rho_s   (H, W, 3)  specular scale, model-specific meaning (see the model's module)
- normal  (H, W, 3)  micro-facet (mean) normal, unit, sample frame, z > 0
- psi     (H, W)     tangent angle (radians) of the lobe's x axis, from sample +x towards +y
- sigma_x (H, W)     lobe spread along the lobe x axis (slope units)
- sigma_y (H, W)     lobe spread along the lobe y axis
- model   str        reflectance model name: "paper" or "beckmann"
Optional diagnostics: residual (H, W), converged (H, W) uint8, flags (H, W) uint16.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PARAMETER_MAPS = ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y")


@dataclass
class Material:
    rho_d: np.ndarray
    rho_s: np.ndarray
    normal: np.ndarray
    psi: np.ndarray
    sigma_x: np.ndarray
    sigma_y: np.ndarray
    model: str = "beckmann"
    residual: np.ndarray | None = None
    converged: np.ndarray | None = None
    flags: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.psi.shape)  # type: ignore[return-value]
