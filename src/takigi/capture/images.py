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
# Pillow reads 8-bit PNGs; it has no 16-bit RGB mode, so 16-bit PNGs are decoded here
# (PNG spec, W3C 2003: zlib stream of filtered scanlines, filters None/Sub/Up/Average/Paeth).

def _read_png(path: Path) -> np.ndarray:
    data = path.read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise InputError("not a PNG file (bad signature)", path=path)
    bit_depth = data[24]
    if bit_depth != 16:
        from PIL import Image
        with Image.open(path) as im:
            im.load()
            if im.mode in ("I", "I;16"):
                return np.asarray(im)
            return np.asarray(im.convert("RGB"))
    return _decode_png16(data, path)


def _decode_png16(data: bytes, path) -> np.ndarray:
    pos, idat, w = 8, [], None
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h = int.from_bytes(body[0:4], "big"), int.from_bytes(body[4:8], "big")
            colour, interlace = body[9], body[12]
            if interlace:
                raise InputError("interlaced 16-bit PNG is not supported; save it non-interlaced", path=path)
            chans = {0: 1, 2: 3, 4: 2, 6: 4}.get(colour)
            if chans is None:
                raise InputError(f"16-bit PNG colour type {colour} is not supported", path=path)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + n
    if w is None:
        raise InputError("PNG has no IHDR chunk", path=path)
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), dtype=np.uint8)
    bpp = 2 * chans
    stride = w * bpp
    rows = raw.reshape(h, stride + 1)
    out = np.empty((h, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(h):
        ftype, line = rows[y, 0], rows[y, 1:].astype(np.int32)
        if ftype == 0:
            cur = line
        elif ftype == 2:
            cur = (line + prev) & 255
        else:
            cur = np.empty(stride, dtype=np.int32)
            for x in range(stride):   # Sub, Average, Paeth depend on the decoded left byte
                a = cur[x - bpp] if x >= bpp else 0
                b = prev[x]
                c = prev[x - bpp] if x >= bpp else 0
                if ftype == 1:
                    p = a
                elif ftype == 3:
                    p = (a + b) >> 1
                else:
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    p = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
                cur[x] = (line[x] + p) & 255
        out[y] = cur
        prev = cur
    img = out.view(">u2").reshape(h, w, chans).astype(np.uint16)
    return img[..., 0] if chans == 1 else img[..., :3]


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
