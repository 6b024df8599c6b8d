"""A small bundle with the live garment, for tests/browser/test_cloth_live.py and
bench/bench_cloth_live.py: the fixture bundle (tests/browser/fixture_bundle.py) with the
performer carrying a short test walk (tests/browser/walk_clip.py) and the cloth written
by takigi.cloth.bundle_io (checkpoints every `every_s`; cached under $TAKIGI_CACHE)."""

from __future__ import annotations

import json
import zlib
from pathlib import Path

from takigi.cloth.bundle_io import write_cloth
from takigi.scene import fabric_mask as fm
from takigi.scene.animation import performance_entry
from takigi.scene.performer import build_performer
from tests.browser.fixture_bundle import build_fixture_bundle
from tests.browser.walk_clip import walk_clip


def refresh_files(bundle: Path, doc: dict) -> None:
    """bundle.json `files` (sizes and CRC-32s) for every file, then bundle.json written."""
    for p in sorted(bundle.rglob("*")):
        rel = str(p.relative_to(bundle))
        if p.is_file() and rel != "bundle.json":
            data = p.read_bytes()
            doc["files"][rel] = {"bytes": len(data), "crc32": f"{zlib.crc32(data) & 0xFFFFFFFF:08x}"}
    (bundle / "bundle.json").write_text(json.dumps(doc, indent=1))


def build_cloth_bundle(out: Path, duration_s: float = 1.0, every_s: float = 0.5, hold_s: float = 0.0):
    """Returns (bundle path, clip, performer position)."""
    bundle = build_fixture_bundle(out)
    clip = walk_clip(duration_s=duration_s)
    doc = json.loads((bundle / "bundle.json").read_text())
    pos = doc["performer"]["position_m"]
    _, colour = fm.default_mask((doc["fabric"]["mask"]["width"], doc["fabric"]["mask"]["height"]))
    gb, _ = build_performer(colour, position=pos, clip=clip)
    gb.write(bundle / "geometry" / "performer.glb")
    doc["performance"] = performance_entry(clip, "geometry/performer.glb", "user", None)
    doc["cloth"] = write_cloth(bundle, clip, every_s=every_s, hold_s=hold_s)
    refresh_files(bundle, doc)
    return bundle, clip, pos
