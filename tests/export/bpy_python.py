"""The interpreter with Blender as a Python module (bpy) for the Blender import tests.

bpy pins numpy 1.26 and cannot share the project's venv (numpy 2), so it has its own:
.venv-bpy at the repository root, made by scripts/test-setup.sh (run by `make test`) from
requirements-bpy.lock. TAKIGI_BPY_PYTHON names another one.
"""

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def bpy_python() -> str | None:
    """The path of a Python that has bpy, or None (the tests then skip, saying why)."""
    named = os.environ.get("TAKIGI_BPY_PYTHON")
    if named:
        return named
    local = REPO / ".venv-bpy" / "bin" / "python"
    return str(local) if (REPO / ".venv-bpy" / ".installed").exists() and local.exists() else None


SKIP_REASON = ("no Python with bpy: `make test` installs one into .venv-bpy (scripts/test-setup.sh, "
               "requirements-bpy.lock); or set TAKIGI_BPY_PYTHON")
