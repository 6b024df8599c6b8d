"""Importer for RTI light-position files (`.lp`, Cultural Heritage Imaging's RTIBuilder format).

    N
    filename1 x y z
    filename2 x y z
    ...

N, then N lines of an image file name (relative to the .lp file's folder, or absolute)
and the light direction (x, y, z) from the sample towards the light, in the sample frame
(a hemisphere z > 0; vectors are normalised). Any N works (an OGM-sized 2,160 included).
Blank lines and lines starting with '#' are ignored. Each image is one exposure of its
own direction; `import_lp` writes a manifest.json beside the .lp file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from takigi.capture.manifest import write_manifest
from takigi.errors import InputError


def read_lp(path: str | os.PathLike) -> tuple[list[str], np.ndarray]:
    """(file names, unit light directions (N, 3)) of an .lp file; strict (module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the .lp file ({exc})", path=path) from None
    lines = [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise InputError("empty .lp file; the first line must be the number of images", path=path)
    first_no, first = lines[0]
    try:
        n = int(first.split()[0])
    except ValueError:
        raise InputError(f"line {first_no}: the first line must be the number of images, got {first!r}",
                         path=path) from None
    body = lines[1:]
    if len(body) != n:
        raise InputError(f"the header says {n} images but {len(body)} image lines follow; fix the count "
                         "or the lines", path=path, entry=f"line {first_no}")
    names, dirs, seen = [], [], {}
    for no, ln in body:
        parts = ln.split()
        if len(parts) < 4:
            raise InputError(f"expected 'filename x y z', got {ln!r}", path=path, entry=f"line {no}")
        name = " ".join(parts[:-3])
        try:
            v = np.array([float(p) for p in parts[-3:]])
        except ValueError:
            raise InputError(f"x y z must be numbers, got {parts[-3:]}", path=path, entry=f"line {no}") from None
        norm = np.linalg.norm(v)
        if not np.all(np.isfinite(v)) or norm == 0:
            raise InputError(f"direction {parts[-3:]} is not a finite non-zero vector", path=path, entry=f"line {no}")
        v = v / norm
        if v[2] <= 0:
            raise InputError(f"direction {v.round(4).tolist()} points below the sample (z <= 0); .lp "
                             "directions point from the sample towards the light", path=path, entry=f"line {no}")
        key = tuple(np.round(v, 6))
        if key in seen:
            raise InputError(f"duplicate direction: the same light direction as line {seen[key]}; remove one",
                             path=path, entry=f"line {no}")
        seen[key] = no
        names.append(name)
        dirs.append(v)
    return names, np.array(dirs).reshape(-1, 3)


def import_lp(lp_path: str | os.PathLike, exposure_s: float = 1.0, camera: dict | None = None,
              sample: dict | None = None, out: str | os.PathLike | None = None) -> Path:
    """Write a manifest for an RTI capture; returns its path (module docstring)."""
    lp_path = Path(lp_path)
    names, dirs = read_lp(lp_path)
    folder = Path(out) if out is not None else lp_path.parent
    images = []
    for i, (name, v) in enumerate(zip(names, dirs)):
        f = Path(name)
        f = f if f.is_absolute() else (lp_path.parent / f)
        if not f.is_file():
            raise InputError(f"image {f} is missing", path=lp_path, entry=f"image {i + 1} ({name})")
        rel = os.path.relpath(f, folder)
        images.append({"file": rel, "light_dir": [float(x) for x in v], "exposure_s": float(exposure_s)})
    return write_manifest(folder, images, camera or {}, sample or {}, extra={"importer": "lp", "lp": str(lp_path)})
