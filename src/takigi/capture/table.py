"""Importer for a table of one's own photos (`takigi capture import-table TABLE`;
docs/formats/capture.md, "Image table").

A CSV file (a header row, then one row per image) or a JSON file (a list of row objects,
or {"rows": [...]}) with the columns

    file                          image path, relative to the table's folder (or absolute)
    exposure_s                    exposure time, seconds (> 0)
    theta_deg, phi_deg            the light direction as angles (degrees; docs/conventions.md)
      or light_x, light_y, light_z  ... or as a vector, sample -> light (normalised; z > 0)
    white                         optional: true if the image is the white board's shot under
                                  that light (true/false, yes/no, 1/0; empty = false)
    view_theta_deg, view_phi_deg  optional: this image's camera direction as angles
      or view_x, view_y, view_z     ... or as a vector (default: the camera overhead, [0, 0, 1])
    dark                          optional: a dark frame (same exposure, lamp off)

In JSON rows `light` and `view` may also be given whole: [x, y, z] or
{"theta_deg": ..., "phi_deg": ...}. Every row is checked (columns, numbers, files) and
the whole capture validated as a manifest (takigi.capture.manifest) before anything is
written; an error names the table, the row, its file and the column. `import_table`
writes manifest.json into the table's folder (or `out`), never over a manifest takigi did
not write.
"""

from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path

from takigi.capture.manifest import (DEFAULT_WHITE_REFERENCE, MANIFEST_NAME, check_manifest_output,
                                     manifest_from_doc, write_manifest)
from takigi.errors import InputError

COLUMNS = ("file", "exposure_s", "theta_deg", "phi_deg", "light_x", "light_y", "light_z", "white",
           "view_theta_deg", "view_phi_deg", "view_x", "view_y", "view_z", "dark")
ALIASES = {"exposure": "exposure_s", "light_theta_deg": "theta_deg", "light_phi_deg": "phi_deg"}
_TRUE, _FALSE = {"true", "yes", "1", "y"}, {"false", "no", "0", "n", ""}


def read_table(path: str | os.PathLike) -> list[dict]:
    """The rows of a CSV or JSON table as dicts of column -> value (strings from CSV; JSON
    values as given), each with '_row' (1-based) for error messages."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the table ({exc})", path=path) from None
    if path.suffix.lower() == ".json":
        try:
            doc = json.loads(text)
        except (ValueError, RecursionError) as exc:
            raise InputError(f"not readable JSON ({str(exc)[:120]}); a table is a list of row objects",
                             path=path) from None
        rows = doc.get("rows") if isinstance(doc, dict) else doc
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            raise InputError("a JSON table must be a list of row objects (or {\"rows\": [...]})", path=path)
    elif path.suffix.lower() == ".csv":
        reader = csv.DictReader(text.splitlines())
        if reader.fieldnames is None:
            raise InputError("empty table; the first line must name the columns (file, exposure_s, ...)",
                             path=path)
        rows = []
        for r in reader:
            if None in r:
                raise InputError(f"more values than the header's {len(reader.fieldnames)} columns",
                                 path=path, entry=f"row {len(rows) + 1} (line {reader.line_num})")
            if not any((v or "").strip() for v in r.values()):
                continue        # a blank line
            rows.append({k.strip(): (v or "").strip() for k, v in r.items() if k is not None})
    else:
        raise InputError(f"unsupported table type {path.suffix!r}; use .csv or .json", path=path)
    if not rows:
        raise InputError("the table has no rows; add one row per image", path=path)
    out = []
    for i, r in enumerate(rows):
        norm = {}
        for k, v in r.items():
            key = ALIASES.get(str(k).strip().lower(), str(k).strip().lower())
            if key not in COLUMNS and not (key in ("light", "view") and not isinstance(v, str)):
                raise InputError(f"unknown column {k!r}; the columns are {', '.join(COLUMNS)}",
                                 path=path, entry=f"row {i + 1}")
            norm[key] = v
        norm["_row"] = i + 1
        out.append(norm)
    return out


def _where(row: dict, column: str | None = None) -> str:
    name = row.get("file")
    s = f"row {row['_row']}" + (f" ({name})" if isinstance(name, str) and name else "")
    return s + (f", column '{column}'" if column else "")


def _present(v) -> bool:
    return v is not None and not (isinstance(v, str) and v.strip() == "")


def _num(row, col, path):
    v = row[col]
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise InputError(f"must be a number, got {v!r}", path=path, entry=_where(row, col)) from None
    if isinstance(v, bool) or x != x or x in (float("inf"), float("-inf")):
        raise InputError(f"must be a finite number, got {v!r}", path=path, entry=_where(row, col))
    return x


def _direction(row, what, path):
    """The manifest fields of a light or view direction from a row (None if not given)."""
    ang = ("theta_deg", "phi_deg") if what == "light" else ("view_theta_deg", "view_phi_deg")
    vec = tuple(f"{what}_{c}" for c in "xyz")
    whole = row.get(what)
    has_ang = [c for c in ang if _present(row.get(c))]
    has_vec = [c for c in vec if _present(row.get(c))]
    given = (["angles"] if has_ang else []) + (["a vector"] if has_vec else []) + ([what] if whole is not None else [])
    if len(given) > 1:
        raise InputError(f"the {what} direction is given twice ({' and '.join(given)}); keep one",
                         path=path, entry=_where(row))
    if whole is not None:
        return {what: whole}
    if has_ang:
        missing = [c for c in ang if c not in has_ang]
        if missing:
            raise InputError(f"'{missing[0]}' is empty; give both angles (degrees)", path=path,
                             entry=_where(row, missing[0]))
        t, p = (_num(row, c, path) for c in ang)
        if not 0.0 <= t < 90.0:
            raise InputError(f"must be in [0, 90) degrees from the sample's normal, got {t:g}", path=path,
                             entry=_where(row, ang[0]))
        return {what: {"theta_deg": t, "phi_deg": p}}
    if has_vec:
        missing = [c for c in vec if c not in has_vec]
        if missing:
            raise InputError(f"'{missing[0]}' is empty; give x, y and z", path=path, entry=_where(row, missing[0]))
        v = [_num(row, c, path) for c in vec]
        if v[2] <= 0:
            raise InputError(f"z must be > 0 (directions point from the sample away from its surface), got "
                             f"{v[2]:g}", path=path, entry=_where(row, vec[2]))
        return {f"{what}_dir": v}
    return None


def _flag(row, path) -> bool:
    v = row.get("white")
    if v is None or isinstance(v, bool):
        return bool(v)
    s = str(v).strip().lower()
    if s in _TRUE:
        return True
    if s in _FALSE:
        return False
    raise InputError(f"must be true or false (yes/no, 1/0), got {v!r}", path=path, entry=_where(row, "white"))


def _file(row, col, path, base: Path, folder: Path) -> str:
    v = row.get(col)
    if not isinstance(v, str) or not v.strip():
        raise InputError("is empty; give the image's path (relative to the table's folder)", path=path,
                         entry=_where(row, col))
    f = Path(v.strip())
    f = f if f.is_absolute() else base / f
    if not f.is_file():
        raise InputError(f"{f} is missing; fix the path or remove the row", path=path, entry=_where(row, col))
    return Path(os.path.relpath(f.resolve(), folder.resolve())).as_posix()


def table_images(path: str | os.PathLike, folder: str | os.PathLike | None = None) -> list[dict]:
    """The manifest's image entries for the table at `path`, file names relative to
    `folder` (default the table's folder)."""
    path = Path(path)
    base = path.parent
    folder = Path(folder) if folder is not None else base
    images = []
    for row in read_table(path):
        if not _present(row.get("file")):
            raise InputError("no 'file'; every row names its image", path=path, entry=_where(row, "file"))
        im = {"file": _file(row, "file", path, base, folder)}
        col = "exposure_s"
        if not _present(row.get(col)):
            raise InputError("is empty; give the exposure time in seconds", path=path, entry=_where(row, col))
        e = _num(row, col, path)
        if not e > 0:
            raise InputError(f"must be > 0 seconds, got {e:g}", path=path, entry=_where(row, col))
        light = _direction(row, "light", path)
        if light is None:
            raise InputError("no light direction; give theta_deg and phi_deg, or light_x, light_y and light_z",
                             path=path, entry=_where(row))
        im.update(light)
        view = _direction(row, "view", path)
        if view is not None:
            im.update(view)
        im["exposure_s"] = e
        if _flag(row, path):
            im["white"] = True
        if _present(row.get("dark")):
            im["dark"] = _file(row, "dark", path, base, folder)
        images.append(im)
    return images


def import_table(path: str | os.PathLike, camera: dict | None = None, sample: dict | None = None,
                 white_reference: dict | None = None, out: str | os.PathLike | None = None) -> Path:
    """Write manifest.json for the table at `path` (module docstring); returns its path.

    The whole capture is validated first (as `load_manifest` would, files included); a
    manifest-level error is reported against the table's row."""
    path = Path(path)
    folder = Path(out) if out is not None else path.parent
    if not folder.is_dir():
        raise InputError("the output folder does not exist; create it or choose another", path=folder)
    check_manifest_output(folder / MANIFEST_NAME)
    images = table_images(path, folder)
    wr = {**DEFAULT_WHITE_REFERENCE, **(white_reference or {})}
    doc = {"format": "takigi.capture", "version": 1, "sample": sample or {}, "camera": camera or {},
           "white_reference": wr, "images": images}
    try:
        manifest_from_doc(doc, folder / MANIFEST_NAME)
    except InputError as exc:
        if "images[" not in (exc.entry or ""):
            raise InputError(exc.reason, path=path, entry=exc.entry) from None
        rows = lambda s: re.sub(r"images\[(\d+)\]", lambda m: f"row {int(m.group(1)) + 1}", s)  # noqa: E731
        raise InputError(rows(exc.reason), path=path, entry=rows(exc.entry)) from None
    return write_manifest(folder, images, camera or {}, sample or {}, white_reference=wr,
                          extra={"importer": "table", "table": str(path)})
