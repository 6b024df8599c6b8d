from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
HDRI = SHARED / "polyhaven-hdri-1k"
EXR = SHARED / "blender-studiolights-world"
PANORAMAS = ["venice_sunset", "dikhololo_night", "kiara_1_dawn", "forest_slope"]


def hdri(name: str) -> Path:
    p = HDRI / f"{name}_1k.hdr"
    if not p.exists():
        pytest.skip(f"shared data missing: {p}")
    return p
