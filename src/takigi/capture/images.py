"""Image readers for captures: 8/16-bit PNG and TIFF, JPEG, OpenEXR, camera RAW.

`read_image(path)` returns (H, W, 3) pixel values *as stored*: uint8/uint16 code values
(PNG, TIFF, JPEG, RAW) or float32 linear values (OpenEXR, float TIFF). Camera RAW goes
through rawpy *linearly*: raw_image_visible (the sensor's Bayer mosaic, black and white
levels left to the merge), never rawpy's default postprocess (which gamma-encodes,
white-balances and scales). The mosaic becomes RGB by 2x2 super-pixels (R, mean of the
two G, B): half resolution, no interpolation (approximation: the four sites of a
super-pixel are taken as one point).
Every failure names the file and what to do.
"""

from __future__ import annotations

import os
import zlib
from pathlib import Path

import numpy as np

from takigi.errors import InputError

RAW_EXTENSIONS = {".cr2", ".cr3", ".nef", ".arw", ".dng", ".raf", ".orf", ".rw2", ".pef", ".srw"}
EXTENSIONS = {".png", ".tif", ".tiff", ".jpg", ".jpeg", ".exr"} | RAW_EXTENSIONS


def _to_rgb(a: np.ndarray, path) -> np.ndarray:
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=-1)
    if a.ndim != 3 or a.shape[-1] not in (3, 4):
        raise InputError(f"expected an RGB or grey image, got array shape {a.shape}", path=path)
    return a[..., :3]


def read_image(path: str | os.PathLike) -> np.ndarray:
    path = Path(path)
    ext = path.suffix.lower()
    if not path.is_file():
        raise InputError("image file is missing", path=path)
    try:
        if ext == ".png":
            a = _read_png(path)
        elif ext in (".jpg", ".jpeg"):
            from PIL import Image
            with Image.open(path) as im:
                a = np.asarray(im.convert("RGB"))
        elif ext in (".tif", ".tiff"):
            import tifffile
            a = tifffile.imread(path)
        elif ext == ".exr":
            a = _read_exr(path)
        elif ext in RAW_EXTENSIONS:
            a = read_raw(path)
        else:
            raise InputError(f"unsupported image type {ext!r}; use one of {', '.join(sorted(EXTENSIONS))}",
                             path=path)
    except InputError:
        raise
    except Exception as exc:  # every reader's own error: the file is damaged or not what its name says
        raise InputError(f"cannot read image ({type(exc).__name__}: {exc}); the file is damaged or "
                         "not an image of its extension's type", path=path) from None
    a = _to_rgb(np.asarray(a), path)
    if a.dtype.kind == "f":
        a = a.astype(np.float32)
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0]
            raise InputError(f"contains NaN or infinite values (first at row {bad[0]}, column {bad[1]}); "
                             "re-export the image without them", path=path)
    elif a.dtype not in (np.uint8, np.uint16):
        raise InputError(f"pixel type {a.dtype} is not supported; use 8/16-bit integers or float", path=path)
    return a


def _read_exr(path: Path) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            return np.asarray(ch["RGB"].pixels)
        if "RGBA" in ch:
            return np.asarray(ch["RGBA"].pixels)[..., :3]
        names = [n for n in ("R", "G", "B") if n in ch]
        if len(names) == 3:
            return np.stack([np.asarray(ch[n].pixels) for n in names], axis=-1)
        if "Y" in ch:
            return np.asarray(ch["Y"].pixels)
        raise InputError(f"no R, G, B (or Y) channels; found {sorted(ch)}", path=path)


def write_exr(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write float32 RGB as an OpenEXR file (tests, exports)."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}) as f:
        f.write(str(path))


def read_raw(path: Path) -> np.ndarray:
    """Linear camera RAW as uint16 RGB super-pixels (module docstring); black level kept."""
    import rawpy

    with rawpy.imread(str(path)) as raw:
        return raw_to_rgb(raw.raw_image_visible, raw.raw_colors_visible, raw.color_desc)


def raw_to_rgb(mosaic: np.ndarray, colors: np.ndarray, color_desc: bytes = b"RGBG") -> np.ndarray:
    """2x2 super-pixel RGB from a Bayer mosaic: colors gives each site's index into color_desc."""
    h, w = (mosaic.shape[0] // 2) * 2, (mosaic.shape[1] // 2) * 2
    m = mosaic[:h, :w].astype(np.float64)
    c = colors[:h, :w]
    desc = color_desc.decode() if isinstance(color_desc, bytes) else str(color_desc)
    out = np.zeros((h // 2, w // 2, 3))
    count = np.zeros((h // 2, w // 2, 3))
    for dy in (0, 1):
        for dx in (0, 1):
            idx = c[dy::2, dx::2]
            val = m[dy::2, dx::2]
            for ci, name in enumerate(desc):
                ch = "RGB".find(name)
                if ch < 0:
                    continue
                sel = idx == ci
                out[..., ch] += np.where(sel, val, 0.0)
                count[..., ch] += sel
    if np.any(count == 0):
        raise InputError(f"RAW mosaic is not a 2x2 Bayer pattern of {desc!r}; it cannot be read linearly "
                         "by super-pixels", entry="raw")
    return np.round(out / count).astype(np.uint16)


# --- PNG ------------------------------------------------------------------------------
# Pillow reads 8-bit PNGs; it has no 16-bit RGB mode, so 16-bit PNGs go through OpenCV
# (libpng: cv2.IMREAD_UNCHANGED keeps the 16 bits; its channels come BGR(A)).
# takigi.capture.png_reference decodes the same files in numpy, for the tests and bench.

def _read_png(path: Path) -> np.ndarray:
    with open(path, "rb") as fh:
        head = fh.read(29)
    if head[:8] != b"\x89PNG\r\n\x1a\n":
        raise InputError("not a PNG file (bad signature)", path=path)
    if len(head) < 25:
        raise InputError("PNG is truncated (no complete IHDR chunk)", path=path)
    bit_depth = head[24]
    if bit_depth != 16:
        from PIL import Image
        # formats: the signature above is a PNG's, so Pillow need not try its other readers
        with Image.open(path, formats=["PNG"]) as im:
            im.load()
            if im.mode in ("I", "I;16", "RGB"):     # (convert("RGB") of an RGB image is a copy)
                return np.asarray(im)
            return np.asarray(im.convert("RGB"))
    return _read_png16(path)


def _read_png16(path: Path) -> np.ndarray:
    import cv2

    # imdecode of the bytes, not imread(path): no surprises with non-ASCII paths
    a = cv2.imdecode(np.fromfile(path, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise InputError("cannot decode this 16-bit PNG (damaged or truncated); re-export it", path=path)
    if a.dtype != np.uint16:
        raise InputError(f"a 16-bit PNG decoded to {a.dtype} pixels; re-export it as 16-bit", path=path)
    if a.ndim == 3:
        if a.shape[-1] == 2:              # grey + alpha
            return a[..., 0]
        return np.ascontiguousarray(a[..., 2::-1])    # BGR(A) -> RGB
    return a


def write_png16(path: str | os.PathLike, rgb: np.ndarray, level: int = 1) -> None:
    """16-bit RGB PNG (filter None), for linear simulated RAW-like images."""
    import struct

    a = np.ascontiguousarray(rgb, dtype=">u2")
    h, w = a.shape[:2]
    rows = np.concatenate([np.zeros((h, 1), np.uint8), a.reshape(h, -1).view(np.uint8)], axis=1)

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0)
    Path(path).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
                           + chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + chunk(b"IEND", b""))
