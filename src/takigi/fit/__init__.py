"""Per-texel reflectance fit (BTF level 0): batched Levenberg-Marquardt (docs/fit.md)."""

from takigi.fit.core import fit, holdout_mask  # noqa: F401
