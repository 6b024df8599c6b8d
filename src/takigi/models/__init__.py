"""Reflectance models of a texel (docs/models.md): `paper` (eq. (1) of the paper) and
`beckmann` (normalised anisotropic microfacet BRDF, Mitsuba 3 roughconductor's definitions).

Every model module has: NAME, MODEL_ID, DEFAULT_OPTIONS, MASS_CONSTANT, lobe_mass(...),
reflectance(light, view, normal, psi, sigma_x, sigma_y, rho_d, rho_s, **options) -> R (..., 3)
(a numpy reference, broadcastable, R the reflectance factor of docs/conventions.md), and
basis_grad(...) (numba kernel: R = rho_d A + rho_s B + C with analytic derivatives in the
fit's geometric parameters, takigi.models.geometry).
"""

from __future__ import annotations

from types import ModuleType

from takigi.errors import InputError

MODEL_NAMES = ("paper", "beckmann")


def get_model(name: str) -> ModuleType:
    """The model module called `name` ("paper" or "beckmann")."""
    if name == "paper":
        from takigi.models import paper
        return paper
    if name == "beckmann":
        from takigi.models import beckmann
        return beckmann
    raise InputError(f"unknown reflectance model {name!r}; must be one of {', '.join(MODEL_NAMES)}",
                     entry="model")
