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

Extra specular lobes (optional, `extra_lobes`): a texel whose sub-texel micro-facets form
several lobes (a gold strip's flat top and its tilted edge under one texel) may carry up
to J more lobes beside the primary one above. R = rho_d (l.N) + sum over all lobes of the
model's specular term with that lobe's (normal, psi, sigma_x, sigma_y, rho_s). The diffuse
term always uses the primary lobe's normal. Empty slots have rho_s = 0 (and nominal
geometry: normal (0, 0, 1), psi 0, sigma 0.3), so they add nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PARAMETER_MAPS = ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y")
LOBE_MAPS = ("rho_s", "normal", "psi", "sigma_x", "sigma_y")
EMPTY_LOBE = {"normal": (0.0, 0.0, 1.0), "psi": 0.0, "sigma": 0.3}


@dataclass
class ExtraLobes:
    """J extra specular lobe slots per texel (slot j is lobe j + 2), float32, sample frame:
    rho_s (J, H, W, 3), normal (J, H, W, 3) unit z > 0, psi (J, H, W) radians,
    sigma_x, sigma_y (J, H, W) > 0. rho_s == 0 (all channels) marks an empty slot."""
    rho_s: np.ndarray
    normal: np.ndarray
    psi: np.ndarray
    sigma_x: np.ndarray
    sigma_y: np.ndarray

    @property
    def slots(self) -> int:
        return int(self.psi.shape[0])

    def filled(self) -> np.ndarray:
        """(J, H, W) bool: slots holding a lobe."""
        return np.any(np.asarray(self.rho_s) != 0, axis=-1)

    def check(self, shape: tuple[int, int], strict: bool = False) -> None:
        """InputError naming `material.extra_lobes.<field>` unless every field has the shape
        of J slots of an (H, W) = `shape` material. strict: also every value finite, normals
        with z > 0 and sigma > 0 (what the pyramid needs; a fit's NaN texels fail it)."""
        from takigi.errors import InputError
        H, W = shape
        J = np.asarray(self.psi).shape[0] if np.ndim(self.psi) == 3 else -1
        want = {"rho_s": (J, H, W, 3), "normal": (J, H, W, 3), "psi": (J, H, W), "sigma_x": (J, H, W),
                "sigma_y": (J, H, W)}
        for name, shp in want.items():
            a = np.asarray(getattr(self, name))
            if J < 0 or a.shape != shp:
                raise InputError(f"has shape {a.shape}, expected {shp} (J slots of the {H} x {W} material; "
                                 "J from psi)", entry=f"material.extra_lobes.{name}")
            if strict and not np.all(np.isfinite(a)):
                raise InputError("contains NaN or infinite values; refit or mask those texels",
                                 entry=f"material.extra_lobes.{name}")
        if strict:
            if np.any(np.asarray(self.normal)[..., 2] <= 0):
                raise InputError("has normals with z <= 0; normals must point out of the sample (an empty slot "
                                 "holds (0, 0, 1))", entry="material.extra_lobes.normal")
            for name in ("sigma_x", "sigma_y"):
                if np.any(np.asarray(getattr(self, name)) <= 0):
                    raise InputError("sigma must be > 0 (an empty slot holds 0.3)", entry=f"material.extra_lobes.{name}")

    @classmethod
    def empty(cls, slots: int, shape: tuple[int, int]) -> "ExtraLobes":
        H, W = shape
        normal = np.zeros((slots, H, W, 3), np.float32)
        normal[..., :] = EMPTY_LOBE["normal"]
        return cls(rho_s=np.zeros((slots, H, W, 3), np.float32), normal=normal,
                   psi=np.full((slots, H, W), EMPTY_LOBE["psi"], np.float32),
                   sigma_x=np.full((slots, H, W), EMPTY_LOBE["sigma"], np.float32),
                   sigma_y=np.full((slots, H, W), EMPTY_LOBE["sigma"], np.float32))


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
    extra_lobes: ExtraLobes | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.psi.shape)  # type: ignore[return-value]

    def lobe_count(self) -> np.ndarray:
        """(H, W) uint8: specular lobes per texel (1 + filled extra slots)."""
        n = np.ones(self.shape, np.uint8)
        if self.extra_lobes is not None:
            n += self.extra_lobes.filled().sum(axis=0).astype(np.uint8)
        return n

    def lobes(self):
        """[(rho_s, normal, psi, sigma_x, sigma_y), ...]: the primary lobe, then each extra slot."""
        out = [tuple(getattr(self, k) for k in LOBE_MAPS)]
        if self.extra_lobes is not None:
            e = self.extra_lobes
            out += [tuple(getattr(e, k)[j] for k in LOBE_MAPS) for j in range(e.slots)]
        return out

    def select(self, index) -> "Material":
        """A Material of the texels `index` selects on the (H, W) axes (a pair of slices, or
        np.ix_(rows, cols)): every parameter map, diagnostic map and extra-lobe slot cut
        alike, so a crop keeps all lobes. Metadata is shallow-copied without "_maps"."""
        index = tuple(index) if isinstance(index, (tuple, list)) else (index,)
        cut = lambda a: None if a is None else np.asarray(a)[index]  # noqa: E731
        extra = None
        if self.extra_lobes is not None:
            e = self.extra_lobes
            extra = ExtraLobes(**{k: np.asarray(getattr(e, k))[(slice(None),) + index] for k in LOBE_MAPS})
        meta = {k: v for k, v in self.metadata.items() if k != "_maps"}
        return Material(**{k: cut(getattr(self, k)) for k in PARAMETER_MAPS}, model=self.model,
                        residual=cut(self.residual), converged=cut(self.converged), flags=cut(self.flags),
                        metadata=meta, extra_lobes=extra)
