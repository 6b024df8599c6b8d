"""takigi: measured woven-textile BTFs to a firelit reproduction of Takigi Noh.

The pipeline (docs/architecture.md): capture -> HDR merge -> observation store ->
per-texel fit -> multi-resolution BTF -> scene bundle -> browser viewer.
Conventions (frames, angles, units, reflectance factors): docs/conventions.md.
"""

__version__ = "0.1.0"

from takigi.errors import TakigiError, InputError  # noqa: F401


def relight(material, light_dirs, view_dir=(0.0, 0.0, 1.0)):
    """Render a fitted material for given directions (see takigi.relighting.relight)."""
    from takigi.relighting import relight as _relight

    return _relight(material, light_dirs, view_dir=view_dir)
