"""A costume's material set: which web BTF each weave uses and the physical size at which
it tiles (issue 4, item 5; docs/formats/btf.md, part 3).

The paper (METHOD.md section 4) maps kinran, kikko and the other pattern areas through a
mask image, and renders the under-kimono with a satin (shusu) BTF; cotton is the matte
ground. Each entry gives threads per centimetre (weft u, warp v) and how many threads one
tile of the swatch spans, so tile_size_m = tile_threads / threads_per_cm / 100.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from takigi.atomic import MATERIAL_SET_FILE, check_output_file, write_text_atomic
from takigi.errors import InputError
from takigi.jsonio import read_json_object

FORMAT = "takigi-material-set"
VERSION = 1
KNOWN_WEAVES = ("kinran", "kikko", "shusu", "cotton")


@dataclass
class MaterialEntry:
    name: str
    btf: str                                   # path of btf.json, relative to materials.json
    threads_per_cm: tuple[float, float]        # (u = weft, v = warp)
    tile_threads: tuple[float, float]          # threads spanned by one tile (u, v)

    @property
    def tile_size_m(self) -> tuple[float, float]:
        return (self.tile_threads[0] / self.threads_per_cm[0] / 100.0,
                self.tile_threads[1] / self.threads_per_cm[1] / 100.0)

    def to_json(self) -> dict:
        return {"name": self.name, "btf": self.btf, "threads_per_cm": list(self.threads_per_cm),
                "tile_threads": list(self.tile_threads), "tile_size_m": list(self.tile_size_m)}


def _pair(value, what, path, entry):
    try:
        if isinstance(value, (int, float)):
            p = (float(value), float(value))
        else:
            p = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        p = ()
    if len(p) != 2 or not all(x > 0 for x in p):
        raise InputError(f"{what} must be a positive number or [u, v] of positive numbers, got {value!r}",
                         path=path, entry=entry)
    return p


def make_entry(name, btf, threads_per_cm, tile_threads, path=None) -> MaterialEntry:
    if not name or not isinstance(name, str):
        raise InputError("material needs a non-empty 'name'", path=path, entry="materials")
    return MaterialEntry(name, str(btf), _pair(threads_per_cm, "threads_per_cm", path, name),
                         _pair(tile_threads, "tile_threads", path, name))


def write_material_set(entries: list[MaterialEntry], path: str | os.PathLike, check_files: bool = True) -> Path:
    """Write materials.json; with check_files, every named btf.json must exist. An existing
    file at `path` is replaced only if it is a material set (takigi.atomic.check_output_file)."""
    path = Path(path)
    check_output_file(path, MATERIAL_SET_FILE, inputs=[path.parent / e.btf for e in entries])
    names = [e.name for e in entries]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise InputError(f"material names must be unique, repeated: {sorted(dup)}", path=path)
    if check_files:
        for e in entries:
            if not (path.parent / e.btf).exists():
                raise InputError(f"btf {e.btf!r} does not exist (paths are relative to the material set's folder)",
                                 path=path, entry=e.name)
    doc = {"format": FORMAT, "version": VERSION, "materials": [e.to_json() for e in entries]}
    write_text_atomic(path, json.dumps(doc, indent=1))
    return path


def read_material_set(path: str | os.PathLike, check_files: bool = True) -> list[MaterialEntry]:
    path = Path(path)
    doc = read_json_object(path, "write a material set with `takigi btf material-set`")
    if doc.get("format") != FORMAT:
        raise InputError(f"'format' must be {FORMAT!r}", path=path)
    if doc.get("version") != VERSION:
        raise InputError(f"version {doc.get('version')!r} is not supported (expected {VERSION})", path=path)
    out = []
    for i, m in enumerate(doc.get("materials", [])):
        if not isinstance(m, dict):
            raise InputError("must be an object", path=path, entry=f"materials[{i}]")
        for key in ("name", "btf", "threads_per_cm", "tile_threads"):
            if key not in m:
                raise InputError(f"key {key!r} is missing", path=path, entry=f"materials[{i}]")
        e = make_entry(m["name"], m["btf"], m["threads_per_cm"], m["tile_threads"], path=path)
        if check_files and not (path.parent / e.btf).exists():
            raise InputError(f"btf {e.btf!r} does not exist", path=path, entry=e.name)
        out.append(e)
    return out


def build_material_set(materials: dict, out_dir: str | os.PathLike, lobes: int = 2,
                       max_mass: float | None = None) -> Path:
    """Build and export every weave of a costume and write `out_dir/materials.json`.

    materials: {name: (Material, threads_per_cm, tile_threads)} (numbers or (u, v) pairs).
    Writes `out_dir/<name>/` (web export, docs/formats/btf.md part 2) for each, then the set.
    max_mass: passed to build_pyramid (clamp non-physical fitted lobes, which float16 cannot
    hold). Returns the path of materials.json."""
    from takigi.btf.pyramid import build_pyramid
    from takigi.btf.web import DESCRIPTOR, export_web
    out_dir = Path(out_dir)
    entries = []
    for name, (material, tpc, tiles) in materials.items():
        entry = make_entry(name, f"{name}/{DESCRIPTOR}", tpc, tiles, path=out_dir / "materials.json")
        export_web(build_pyramid(material, lobes=lobes, max_mass=max_mass), out_dir / name)
        entries.append(entry)
    return write_material_set(entries, out_dir / "materials.json")
