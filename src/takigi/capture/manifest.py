"""The capture manifest (docs/formats/capture.md): a versioned JSON file in a capture folder
listing every image with its light direction, view direction and exposure, optional white
reference and dark frames, the camera/sensor metadata and the sample's physical size.

`load_manifest` validates everything a merge needs before any pixel is read, and groups
the images into *stacks*: one per light position, holding its exposures.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from takigi.atomic import write_text_atomic
from takigi.errors import InputError
from takigi.frames import dir_from_angles_deg

FORMAT = "takigi.capture"
VERSION = 1
MANIFEST_NAME = "manifest.json"
RESPONSES = ("linear", "srgb", "recover")

DEFAULT_CAMERA = {"bit_depth": 8, "black_level": 0, "white_level": None, "response": "recover",
                  "full_well_e": 20000.0, "read_noise_e": 5.0, "saturation": 0.98, "near_black_dn": 2.0}
# The one set of white-reference defaults: the manifest's, every importer's and the
# simulator's. Each chosen by a measurement (docs/capture.md, "White-reference defaults";
# bench/bench_white_defaults.py): 3 px of smoothing and a 99 % board.
DEFAULT_WHITE_REFERENCE = {"reflectance": 0.99, "smoothing_px": 3.0}


@dataclass
class Frame:
    file: Path
    exposure_s: float
    entry: str                       # "images[12]", for error messages
    dark: Path | None = None


@dataclass
class Stack:
    """One light position: its exposures (sorted by exposure time) and white reference."""
    key: str
    light_dir: np.ndarray
    view_dir: np.ndarray
    frames: list[Frame]
    white: Frame | None = None
    theta_deg: float | None = None
    phi_deg: float | None = None


@dataclass
class Manifest:
    path: Path
    root: Path
    stacks: list[Stack]
    camera: dict
    sample: dict
    white_reference: dict
    raw: dict = field(default_factory=dict)

    @property
    def light_dirs(self) -> np.ndarray:
        return np.stack([s.light_dir for s in self.stacks])

    @property
    def view_dirs(self) -> np.ndarray:
        return np.stack([s.view_dir for s in self.stacks])


def _direction(obj, what, path, entry):
    """A unit vector from {"<what>_dir": [x,y,z]}, {"<what>": [x,y,z]} or
    {"<what>": {"theta_deg", "phi_deg"}} (docs/formats/capture.md)."""
    vec, ang = obj.get(f"{what}_dir"), obj.get(what)
    if vec is not None and ang is not None:
        raise InputError(f"give either '{what}_dir' or '{what}', not both", path=path, entry=entry)
    if isinstance(ang, (list, tuple)):       # '<what>' as a vector, as '<what>_dir'
        vec, ang = ang, None
    if vec is not None:
        try:
            v = np.asarray(vec, dtype=np.float64)
        except (TypeError, ValueError):
            v = np.zeros(0)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) == 0:
            raise InputError(f"'{what}_dir' (or '{what}' as a vector) must be 3 finite numbers, not all zero, "
                             f"got {vec!r}",
                             path=path, entry=entry)
        v = v / np.linalg.norm(v)
        key = f"v{v[0]:.9f},{v[1]:.9f},{v[2]:.9f}"
        angles = (None, None)
    elif ang is not None:
        if not isinstance(ang, dict) or "theta_deg" not in ang or "phi_deg" not in ang:
            raise InputError(f"'{what}' must be {{\"theta_deg\": ..., \"phi_deg\": ...}} (degrees) or [x, y, z], "
                             f"got {ang!r}",
                             path=path, entry=entry)
        try:
            t, p = float(ang["theta_deg"]), float(ang["phi_deg"])
        except (TypeError, ValueError):
            raise InputError(f"'{what}' angles must be numbers, got {ang!r}", path=path, entry=entry) from None
        if not (np.isfinite(t) and np.isfinite(p)):
            raise InputError(f"'{what}' angles must be finite, got {ang!r}", path=path, entry=entry)
        v = dir_from_angles_deg(t, p)
        key = f"a{t:.6f},{p % 360.0:.6f}"
        angles = (t, p % 360.0)
    else:
        return None, None, (None, None)
    if v[2] <= 1e-9:
        raise InputError(f"the {what} direction {v.round(4).tolist()} is at or below the sample plane "
                         "(z <= 0); directions point away from the surface", path=path, entry=entry)
    return v, key, angles


def _exposure(obj, path, entry, name="exposure_s"):
    if name not in obj:
        raise InputError(f"no '{name}'; add the exposure time in seconds", path=path, entry=entry)
    try:
        e = float(obj[name])
    except (TypeError, ValueError):
        raise InputError(f"'{name}' must be a number of seconds, got {obj[name]!r}", path=path, entry=entry) from None
    if not (np.isfinite(e) and e > 0):
        raise InputError(f"'{name}' must be > 0 seconds, got {obj[name]!r}", path=path, entry=entry)
    return e


# White-reference smoothing beyond this many pixels is refused: the Gaussian's cost grows
# with its width (8 sigma + 1 taps per axis and pixel), and the smoothing is meant to remove
# the board's noise, not the light's fall-off over the frame (docs/capture.md, "Ranges").
MAX_SMOOTHING_PX = 50.0


def _number(value, path, entry, *, low=None, high=None, low_open=False, high_open=False, what="a number",
            integer=False):
    """value as a finite float in [low, high] (an end open where *_open), else an InputError
    naming the entry, the range and what the value means."""
    if isinstance(value, bool) or value is None:
        ok = False
    else:
        try:
            v = float(value)
            ok = bool(np.isfinite(v))
        except (TypeError, ValueError, OverflowError):
            ok = False
    if ok and integer and v != int(v):
        ok = False
    if ok and low is not None:
        ok = v > low if low_open else v >= low
    if ok and high is not None:
        ok = v < high if high_open else v <= high
    if not ok:
        lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
        hi = "" if high is None else f"{'<' if high_open else '<='} {high:g}"
        rng = " and ".join(x for x in (lo, hi) if x)
        raise InputError(f"must be {'a whole number' if integer else 'a finite number'}"
                         f"{' ' + rng if rng else ''} ({what}), got {value!r}", path=path, entry=entry)
    return v


def _check_camera(camera: dict, path) -> None:
    """Every numeric camera field against its physical range (docs/capture.md, "Ranges")."""
    bd = camera["bit_depth"]
    top = 1.0 if bd == 32 else float(2 ** bd - 1)
    e = lambda k: f"camera.{k}"  # noqa: E731
    if bd == 32:
        camera["white_level"] = _number(camera["white_level"], path, e("white_level"), low=0, low_open=True,
                                        what="the float value of a saturated pixel")
    else:
        camera["white_level"] = _number(camera["white_level"], path, e("white_level"), low=1, high=top,
                                        integer=True, what=f"the largest code of {bd}-bit images")
    camera["black_level"] = _number(camera["black_level"], path, e("black_level"), low=0,
                                    what="the code of no light")
    if camera["white_level"] <= camera["black_level"]:
        raise InputError(f"white_level ({camera['white_level']:g}) must exceed black_level "
                         f"({camera['black_level']:g})", path=path, entry=e("white_level"))
    camera["full_well_e"] = _number(camera["full_well_e"], path, e("full_well_e"), low=0, low_open=True,
                                    what="electrons at saturation, e.g. 20000")
    camera["read_noise_e"] = _number(camera["read_noise_e"], path, e("read_noise_e"), low=0,
                                     what="read noise in electrons, e.g. 5")
    camera["saturation"] = _number(camera["saturation"], path, e("saturation"), low=0, high=1, low_open=True,
                                   what="the fraction of white_level from which a sample counts as saturated, "
                                        "e.g. 0.98")
    # (float images have no code steps: near_black_dn is not used for them)
    camera["near_black_dn"] = _number(camera["near_black_dn"], path, e("near_black_dn"), low=0,
                                      high=None if bd == 32 else camera["white_level"] - camera["black_level"],
                                      high_open=True, what="codes above black below which a sample is dropped, "
                                                           "e.g. 2")
    if camera.get("white_rate_e_per_s") is not None:
        camera["white_rate_e_per_s"] = _number(camera["white_rate_e_per_s"], path, e("white_rate_e_per_s"),
                                               low=0, low_open=True,
                                               what="electrons per second from a perfect white diffuser")


def _check_white_reference(wr: dict, path) -> None:
    wr["reflectance"] = _number(wr["reflectance"], path, "white_reference.reflectance", low=0, high=1,
                                low_open=True, what="the white board's reflectance, e.g. 0.99")
    wr["smoothing_px"] = _number(wr["smoothing_px"], path, "white_reference.smoothing_px", low=0,
                                 high=MAX_SMOOTHING_PX, what="the Gaussian's standard deviation in pixels, "
                                                             "e.g. 3; 0 = none")


def _check_sample(sample: dict, path) -> None:
    for k in ("width_m", "height_m"):
        if sample.get(k) is not None:
            sample[k] = _number(sample[k], path, f"sample.{k}", low=0, low_open=True, what="metres")
    for k in ("width_px", "height_px"):
        if sample.get(k) is not None:
            sample[k] = int(_number(sample[k], path, f"sample.{k}", low=1, integer=True, what="pixels"))


def _file_name(value, path, entry, key):
    """A manifest's file reference: a path string relative to the manifest's folder."""
    if not isinstance(value, str) or not value:
        raise InputError(f"'{key}' must be a file name (a string, relative to the manifest's folder), got "
                         f"{value!r}", path=path, entry=entry)
    return value


def load_manifest(path: str | os.PathLike, check_files: bool = True) -> Manifest:
    """Read and validate a capture manifest (a manifest.json or the folder holding one)."""
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST_NAME
    if not path.exists():
        raise InputError(f"no capture manifest here; create one with `takigi capture import-ogm`, "
                         f"`import-lp` or `simulate`", path=path)
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"not a readable JSON manifest ({exc})", path=path) from None
    except RecursionError:
        raise InputError("not a readable JSON manifest (nested too deeply); the file is corrupt: write it again",
                         path=path) from None
    return manifest_from_doc(doc, path, check_files)


def manifest_from_doc(doc, path: Path, check_files: bool = True) -> Manifest:
    """Validate a manifest document (the parsed JSON of the file `path`, whose folder its
    file names are relative to); errors name `path` and the entry."""
    path = Path(path)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"not a takigi capture manifest: 'format' must be {FORMAT!r}", path=path)
    if doc.get("version") != VERSION:
        raise InputError(f"manifest version {doc.get('version')!r} is not supported; this takigi reads "
                         f"version {VERSION}", path=path, entry="version")
    root = path.parent
    for block in ("camera", "white_reference", "sample"):
        if doc.get(block) is not None and not isinstance(doc[block], dict):
            raise InputError(f"must be an object of named values, got {type(doc[block]).__name__}", path=path,
                             entry=block)
    camera = {**DEFAULT_CAMERA, **(doc.get("camera") or {})}
    bd = camera["bit_depth"]
    if bd not in (8, 10, 12, 14, 16, 32):
        raise InputError(f"bit_depth must be 8, 10, 12, 14, 16 or 32 (float), got {bd!r}", path=path,
                         entry="camera.bit_depth")
    if camera["white_level"] is None:
        camera["white_level"] = 1.0 if bd == 32 else float(2 ** bd - 1)
    resp = camera["response"]
    if not (resp in RESPONSES or (isinstance(resp, dict) and "file" in resp)):
        raise InputError(f"response must be one of {', '.join(RESPONSES)} or {{\"file\": ...}}, got {resp!r}",
                         path=path, entry="camera.response")
    _check_camera(camera, path)
    white_reference = {**DEFAULT_WHITE_REFERENCE, **(doc.get("white_reference") or {})}
    _check_white_reference(white_reference, path)
    sample = dict(doc.get("sample") or {})
    _check_sample(sample, path)
    default_view, _, _ = _direction(doc, "view", path, "view")
    if default_view is None:
        default_view = np.array([0.0, 0.0, 1.0])
    images = doc.get("images")
    if not isinstance(images, list) or not images:
        raise InputError("'images' must be a non-empty list of image entries", path=path, entry="images")
    stacks: dict[str, Stack] = {}
    seen: dict[tuple, str] = {}
    flagged: list = []
    for i, im in enumerate(images):
        entry = f"images[{i}]"
        if not isinstance(im, dict) or "file" not in im:
            raise InputError("entry needs a 'file'", path=path, entry=entry)
        entry = f"images[{i}] ({im['file']})"
        light, lkey, (th, ph) = _direction(im, "light", path, entry)
        if light is None:
            raise InputError("no light direction; add 'light': {\"theta_deg\", \"phi_deg\"} or 'light_dir': [x, y, z]",
                             path=path, entry=entry)
        view, vkey, _ = _direction(im, "view", path, entry)
        if view is None:
            view, vkey = default_view, "default"
        exp = _exposure(im, path, entry)
        f = root / _file_name(im["file"], path, entry, "file")
        if check_files and not f.is_file():
            raise InputError(f"image file {f} is missing; fix the path or remove the entry", path=path, entry=entry)
        dark = root / _file_name(im["dark"], path, entry, "dark") if im.get("dark") else None
        if dark is not None and check_files and not dark.is_file():
            raise InputError(f"dark frame {dark} is missing", path=path, entry=entry)
        key = lkey + "|" + vkey
        w = im.get("white")
        if w is not None and not isinstance(w, (bool, dict)):
            raise InputError("'white' must be true (this image is the white board's shot), false, or "
                             "{\"file\": ..., \"exposure_s\": ...}", path=path, entry=entry)
        if w is True:            # a white-board shot listed among the images (docs/formats/capture.md)
            flagged.append((key, Frame(f, exp, entry, dark)))
            continue
        dup = seen.get((key, exp))
        if dup is not None:
            raise InputError(f"duplicate: same light direction, view and exposure as {dup}; remove one",
                             path=path, entry=entry)
        seen[(key, exp)] = entry
        st = stacks.get(key)
        if st is None:
            st = stacks[key] = Stack(key, light, view, [], None, th, ph)
        st.frames.append(Frame(f, exp, entry, dark))
        if isinstance(w, dict):
            if "file" not in w:
                raise InputError("'white' must be {\"file\": ..., \"exposure_s\": ...}", path=path, entry=entry)
            wexp = _exposure(w, path, entry + ".white")
            wf = root / _file_name(w["file"], path, entry, "white.file")
            if check_files and not wf.is_file():
                raise InputError(f"white reference {wf} is missing", path=path, entry=entry)
            wd = root / _file_name(w["dark"], path, entry, "white.dark") if w.get("dark") else None
            new = Frame(wf, wexp, entry + ".white", wd)
            if st.white is not None and (st.white.file != new.file or st.white.exposure_s != wexp):
                raise InputError(f"a different white reference than {st.white.entry} for the same light "
                                 "direction; give one white reference per direction", path=path, entry=entry)
            st.white = new
    for key, fr in flagged:
        st = stacks.get(key)
        if st is None:
            raise InputError("a white-board shot ('white': true) for a light direction and view no image has; "
                             "add the sample's images of that direction or remove the entry", path=path,
                             entry=fr.entry)
        if st.white is not None and (st.white.file != fr.file or st.white.exposure_s != fr.exposure_s):
            raise InputError(f"a second white reference for this light direction (the first: {st.white.entry}); "
                             "give one white-board shot per direction", path=path, entry=fr.entry)
        st.white = fr
    out = list(stacks.values())
    for st in out:
        st.frames.sort(key=lambda fr: fr.exposure_s)
    has_white = [s.white is not None for s in out]
    if any(has_white) and not all(has_white):
        s = out[has_white.index(False)]
        raise InputError("some light directions have a white reference and this one has none; give "
                         "every direction one, or none (then set camera.white_rate_e_per_s)",
                         path=path, entry=s.frames[0].entry)
    if not any(has_white) and not camera.get("white_rate_e_per_s"):
        raise InputError("no white references and no camera.white_rate_e_per_s (electrons per second "
                         "from a perfect white diffuser at normal incidence): reflectance factors "
                         "cannot be calibrated; add one of them", path=path, entry="camera")
    return Manifest(path=path, root=root, stacks=out, camera=camera, sample=sample,
                    white_reference=white_reference, raw=doc)


def written_by_takigi(path: str | os.PathLike) -> bool:
    """Whether the manifest file `path` was written by takigi (write_manifest marks every
    manifest it writes with an 'importer' field; a hand-written one has none)."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(doc, dict) and doc.get("format") == FORMAT and isinstance(doc.get("importer"), str)


def check_manifest_output(path: str | os.PathLike) -> None:
    """Refuse to replace a manifest.json (or anything else at its path) takigi did not write."""
    path = Path(path)
    if path.is_dir() or (path.exists() and not written_by_takigi(path)):
        raise InputError("exists and was not written by a takigi importer (no 'importer' field); takigi never "
                         "replaces it: move it away, or write the new manifest into another folder", path=path)


def write_manifest(folder: str | os.PathLike, images: list[dict], camera: dict, sample: dict,
                   white_reference: dict | None = None, view_dir=None, extra: dict | None = None) -> Path:
    """Write <folder>/manifest.json atomically; returns its path. An existing manifest is
    replaced only where takigi wrote it (check_manifest_output); the new one records its
    importer (extra["importer"], else "api")."""
    path = Path(folder) / MANIFEST_NAME
    check_manifest_output(path)
    doc = {"format": FORMAT, "version": VERSION, "importer": "api", "sample": sample, "camera": camera}
    if white_reference:
        doc["white_reference"] = white_reference
    if view_dir is not None:
        doc["view_dir"] = [float(x) for x in view_dir]
    if extra:
        doc.update(extra)
    doc["images"] = images
    write_text_atomic(path, json.dumps(doc, indent=1))
    return path
