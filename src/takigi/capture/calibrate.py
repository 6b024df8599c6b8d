"""A reusable camera response (`takigi capture calibrate-response`; docs/formats/capture.md,
"Response file").

The inverse response x(z) (code -> linear fraction of saturation) is recovered once, by
the merge's own recovery (takigi.capture.response.recover_response_from_stacks:
Debevec & Malik 1997, refined by maximum likelihood up to 1,025 codes), from either

- a bracketed series of one static scene (the images and their exposure times), or
- a capture (its manifest): the same recovery `merge` runs with `camera.response
  "recover"` (takigi.capture.merge.recover_response),

and written as a response file {"format": "takigi.response", "version": 1, "bit_depth",
"white_level", "table": [[r, g, b], ...]} (one row per code, 8 to 16 bits; with the
curve's relative error variance per code, "relative_variance", where the recovery gives
one, so that a merge reusing the file holds the curve's error as the in-merge one does), which a
manifest names as `camera.response: {"file": ...}` or `merge --response FILE` reads, so
every later merge of the same camera uses one curve instead of recovering its own.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from takigi.atomic import write_text_atomic
from takigi.capture.images import read_image
from takigi.capture.response import recover_response_from_stacks
from takigi.errors import InputError

FORMAT = "takigi.response"
VERSION = 1


def calibrate_images(files, exposures_s, bit_depth: int = 8, white_level: int | None = None,
                     pixels: int = 3000, smoothness: float = 50.0, full_well_e: float = 20000.0,
                     read_noise_e: float = 5.0, seed: int = 0, return_var: bool = False):
    """Inverse response (white_level + 1, 3) from a bracketed series of one static scene:
    Debevec-Malik on `pixels` pixels spread over the middle exposure's values
    (sample_pixels), refined by maximum likelihood on up to response.ML_PIXELS pixels
    (recover_response_from_stacks, as the merge's `recover`); full_well_e and
    read_noise_e are the noise model of both. return_var: (table, the curve's relative
    error variance per code or None)."""
    files = [Path(f) for f in files]
    ex = [float(e) for e in exposures_s]
    if len(files) != len(ex):
        raise InputError(f"{len(files)} images but {len(ex)} exposure times; give one exposure per image "
                         "(in the images' order)", entry="--exposures-s")
    if len(files) < 2:
        raise InputError("a response is recovered from several exposures of one scene; give at least 2 images",
                         entry="IMAGES")
    if any(not (np.isfinite(e) and e > 0) for e in ex):
        raise InputError(f"exposure times must be > 0 seconds, got {ex}", entry="--exposures-s")
    if len(set(ex)) != len(ex):
        raise InputError(f"two images have the same exposure time ({ex}); a bracket needs distinct exposures",
                         entry="--exposures-s")
    if bit_depth not in (8, 10, 12, 14, 16):
        raise InputError(f"must be 8, 10, 12, 14 or 16 (integer codes), got {bit_depth}", entry="--bit-depth")
    top = 2 ** bit_depth - 1
    white_level = top if white_level is None else int(white_level)
    if not 1 <= white_level <= top:
        raise InputError(f"must be in [1, {top}] for {bit_depth}-bit images, got {white_level}",
                         entry="--white-level")
    want = np.uint8 if bit_depth == 8 else np.uint16
    order = np.argsort(ex)
    codes, shape = [], None
    for i in order:
        a = read_image(files[i])
        if a.dtype != want:
            raise InputError(f"holds {a.dtype} pixels but --bit-depth is {bit_depth}", path=files[i])
        if shape is not None and a.shape != shape:
            raise InputError(f"image is {a.shape[1]} x {a.shape[0]}, the first {shape[1]} x {shape[0]}; a bracket "
                             "is one scene at one size", path=files[i])
        if a.max(initial=0) > white_level:
            raise InputError(f"pixel value {int(a.max())} exceeds --white-level {white_level}", path=files[i])
        shape = a.shape
        codes.append(a)
    stack = np.stack(codes)
    return recover_response_from_stacks([stack], np.asarray(ex)[order], white_level + 1, np.random.default_rng(seed),
                                        per_stack=min(pixels, stack.shape[1] * stack.shape[2]),
                                        smoothness=smoothness, full_well_e=full_well_e, read_noise_e=read_noise_e,
                                        return_var=return_var)


def calibrate_capture(manifest) -> tuple[np.ndarray, np.ndarray | None, dict]:
    """The response `merge` would recover for this capture, its relative error variance per
    code (or None), and the capture's camera block."""
    from takigi.capture.manifest import load_manifest
    from takigi.capture.merge import recover_response
    m = load_manifest(manifest)
    if int(m.camera["bit_depth"]) == 32:
        raise InputError("float images are linear; they have no response to calibrate", path=m.path,
                         entry="camera.bit_depth")
    table, var = recover_response(m, return_var=True)
    return table, var, m.camera


def write_response(path: str | os.PathLike, table: np.ndarray, bit_depth: int, source: dict,
                   relative_variance: np.ndarray | None = None) -> Path:
    """Write a response file atomically (module docstring). An existing file is replaced
    only where it is a takigi response file, never another file."""
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder; give the response file's name (e.g. response.json)", path=path)
    if path.exists() and not is_response_file(path):
        raise InputError("exists and is not a takigi response file; takigi replaces only its own outputs: move "
                         "it away or choose another name", path=path)
    table = np.asarray(table, dtype=np.float64)
    doc = {"format": FORMAT, "version": VERSION, "bit_depth": int(bit_depth), "white_level": len(table) - 1,
           "meaning": "linear exposure of each code value, fraction of saturation (row = code)",
           "source": source, "table": [[float(f"{v:.9g}") for v in row] for row in table]}
    if relative_variance is not None:
        doc["relative_variance"] = [[float(f"{v:.6g}") for v in row] for row in np.asarray(relative_variance)]
    write_text_atomic(path, json.dumps(doc, separators=(",", ":")))
    return path


def is_response_file(path: str | os.PathLike) -> bool:
    try:
        if Path(path).stat().st_size > 64 * 2 ** 20:
            return False
        doc = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(doc, dict) and doc.get("format") == FORMAT
