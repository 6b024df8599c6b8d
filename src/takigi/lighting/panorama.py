"""Equirectangular HDR panoramas: read (.hdr RGBE, .exr incl. DWAB), check, rotate, weight.

Mapping (docs/formats/lights.md, "Panorama convention", the same as three.js `equirectUv`):
pixel (row j, column i) of a W x H image (W = 2H, row 0 at the top) looks along

    el = (0.5 - (j + 0.5) / H) * pi,   a = ((i + 0.5) / W - 0.5) * 2 pi
    omega = (cos a cos el, sin el, sin a cos el)          (scene frame, Y up)

and stands for the solid angle (exact for the pixel's latitude band)

    d_omega = (2 pi / W) * (sin el_top - sin el_bottom).

Radiance is kept as stored (linear, relative units) times `exposure`.

.hdr: Radiance RGBE (Ward, "Real pixels", Graphics Gems II, 1991), flat or new-style
run-length encoded scanlines; only the standard "-Y H +X W" orientation is accepted.
.exr: OpenEXR through the `OpenEXR` Python binding (reads every compression the library
supports, DWAB included).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from takigi.errors import InputError


@dataclass
class Panorama:
    """A linear RGB equirectangular panorama with its pixel geometry.

    rgb: (H, W, 3) float32 radiance (relative units x exposure), W = 2 H.
    """

    rgb: np.ndarray
    path: str | None = None
    rotate_deg: float = 0.0
    exposure: float = 1.0

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    def directions(self) -> np.ndarray:
        """(H, W, 3) unit directions of the pixel centres (scene frame, rotation applied)."""
        return pixel_directions(self.height, self.width, self.rotate_deg)

    def solid_angles(self) -> np.ndarray:
        """(H, W) solid angle of each pixel in sr; sums to 4 pi."""
        return np.broadcast_to(row_solid_angles(self.height, self.width)[:, None],
                               (self.height, self.width))

    def power(self) -> np.ndarray:
        """(H, W, 3) radiance x solid angle: each pixel's irradiance at normal incidence."""
        return self.rgb * row_solid_angles(self.height, self.width)[:, None, None]

    def source_info(self) -> dict:
        return {"kind": "panorama", "path": None if self.path is None else os.path.basename(self.path),
                "width": self.width, "height": self.height,
                "rotate_deg": float(self.rotate_deg), "exposure": float(self.exposure)}


def row_elevations(h: int) -> np.ndarray:
    """Elevation (rad) of each row's centre, top row first."""
    return (0.5 - (np.arange(h) + 0.5) / h) * np.pi


def row_solid_angles(h: int, w: int) -> np.ndarray:
    """(H,) exact solid angle of one pixel in each row (sr)."""
    top = (0.5 - np.arange(h) / h) * np.pi
    bottom = (0.5 - (np.arange(h) + 1) / h) * np.pi
    return (2 * np.pi / w) * (np.sin(top) - np.sin(bottom))


def rotation_y(rotate_deg: float) -> np.ndarray:
    """3x3 right-handed rotation about +Y (x' = x cos r + z sin r, z' = -x sin r + z cos r)."""
    r = np.deg2rad(rotate_deg)
    c, s = np.cos(r), np.sin(r)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def pixel_directions(h: int, w: int, rotate_deg: float = 0.0) -> np.ndarray:
    el = row_elevations(h)[:, None]
    az = ((np.arange(w) + 0.5) / w - 0.5)[None, :] * 2 * np.pi
    d = np.stack(np.broadcast_arrays(np.cos(az) * np.cos(el), np.sin(el) + 0 * az,
                                     np.sin(az) * np.cos(el)), axis=-1)
    if rotate_deg:
        d = d @ rotation_y(rotate_deg).T
    return d


def direction_to_pixel(d: np.ndarray, h: int, w: int, rotate_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) float image coordinates (pixel units, 0.5 = first pixel centre) of directions."""
    d = np.asarray(d, dtype=np.float64)
    if rotate_deg:
        d = d @ rotation_y(rotate_deg)  # inverse rotation (orthogonal matrix)
    el = np.arcsin(np.clip(d[..., 1], -1, 1))
    az = np.arctan2(d[..., 2], d[..., 0])
    col = (az / (2 * np.pi) + 0.5) * w
    row = (0.5 - el / np.pi) * h
    return row, col


# ----------------------------------------------------------------------------- reading

def read_panorama(path: str | os.PathLike, *, rotate_deg: float = 0.0, exposure: float = 1.0,
                  allow_negative: bool = False) -> Panorama:
    """Read an equirectangular .hdr or .exr panorama and check it.

    Raises InputError (naming the file) for a missing/unreadable/truncated file, an image
    that is not 2:1, or NaN/inf/negative pixels. Negative values no lower than -1 % of the
    mean radiance or 1e-5 of the peak (lossy DWAB ringing) are set to 0 silently; `allow_negative=True` clamps
    any negative value to 0 instead of failing.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file; give the path of an equirectangular .hdr or .exr panorama", path=path)
    if not np.isfinite(exposure) or exposure <= 0:
        raise InputError(f"exposure must be a positive finite factor, got {exposure}", path=path,
                         entry="exposure")
    if not np.isfinite(rotate_deg):
        raise InputError(f"rotate_deg must be finite, got {rotate_deg}", path=path, entry="rotate_deg")
    suffix = path.suffix.lower()
    if suffix in (".hdr", ".pic", ".rgbe"):
        rgb = read_rgbe(path)
    elif suffix == ".exr":
        rgb = read_exr(path)
    else:
        raise InputError(f"unknown panorama type {suffix!r}; use a Radiance .hdr or an OpenEXR .exr file",
                         path=path)
    rgb = check_panorama_pixels(rgb, path, allow_negative=allow_negative)
    if exposure != 1.0:
        rgb = rgb * np.float32(exposure)
    return Panorama(rgb=rgb, path=str(path), rotate_deg=float(rotate_deg), exposure=float(exposure))


def check_panorama_pixels(rgb: np.ndarray, path, allow_negative: bool = False) -> np.ndarray:
    h, w = rgb.shape[:2]
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"expected an RGB image, got shape {rgb.shape}", path=path)
    if w != 2 * h:
        raise InputError(f"image is {w}x{h}, not 2:1; an equirectangular panorama must be twice as "
                         "wide as it is high (resample or re-export it)", path=path)
    bad = ~np.isfinite(rgb)
    if bad.any():
        j, i, _ = np.argwhere(bad)[0]
        raise InputError(f"{int(bad.any(axis=2).sum())} pixels are NaN or infinite (first at row {j}, "
                         f"column {i}); repair the file (e.g. re-export with clamping)", path=path)
    neg = rgb < 0
    if neg.any():
        # lossy codecs (EXR DWAB/B44) ring slightly below 0 near bright edges, in proportion
        # to the edge contrast: values no lower than -max(1e-5 x peak, 1 % of the mean) are
        # taken as that noise and set to 0
        pos = np.maximum(rgb, 0)
        tolerance = max(1e-5 * float(pos.max()), 0.01 * float(pos.mean()))
        if not allow_negative and float(rgb.min()) < -tolerance:
            j, i, _ = np.argwhere(neg)[0]
            raise InputError(f"{int(neg.any(axis=2).sum())} pixels are negative (min {float(rgb.min()):.4g}, "
                             f"first at row {j}, column {i}); radiance cannot be negative: repair the file "
                             "or pass --clamp-negative to set them to 0", path=path)
        rgb = np.maximum(rgb, 0)
    return np.ascontiguousarray(rgb, dtype=np.float32)


def read_exr(path: Path) -> np.ndarray:
    import OpenEXR

    try:
        with OpenEXR.File(str(path)) as f:
            channels = f.channels()
            if "RGB" in channels:
                rgb = np.asarray(channels["RGB"].pixels, dtype=np.float32)
            elif "RGBA" in channels:
                rgb = np.asarray(channels["RGBA"].pixels, dtype=np.float32)[..., :3]
            elif all(c in channels for c in "RGB"):
                rgb = np.stack([np.asarray(channels[c].pixels, dtype=np.float32) for c in "RGB"], axis=-1)
            else:
                raise InputError(f"no R, G, B channels (has {sorted(channels)}); export an RGB EXR", path=path)
    except InputError:
        raise
    except Exception as exc:  # the binding raises bare RuntimeError/OSError on broken files
        raise InputError(f"cannot read as OpenEXR ({exc}); the file is truncated or not an EXR", path=path) from exc
    if rgb.ndim != 3:
        raise InputError(f"unexpected EXR pixel array shape {rgb.shape}", path=path)
    return rgb


def read_rgbe(path: Path) -> np.ndarray:
    data = path.read_bytes()
    if not (data.startswith(b"#?RADIANCE") or data.startswith(b"#?RGBE")):
        raise InputError("not a Radiance .hdr file (no '#?RADIANCE' signature)", path=path)
    # header: lines until an empty line, then the resolution line
    pos = 0
    fmt = None
    exposure = 1.0
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise InputError("truncated header (no resolution line)", path=path)
        line = data[pos:end].strip()
        pos = end + 1
        if not line:
            break
        if line.startswith(b"FORMAT="):
            fmt = line[7:].decode("ascii", "replace")
        elif line.startswith(b"EXPOSURE="):
            try:
                exposure *= float(line[9:])
            except ValueError:
                raise InputError(f"bad header line {line!r}", path=path) from None
    if fmt not in (None, "32-bit_rle_rgbe"):
        raise InputError(f"unsupported pixel format {fmt!r}; only 32-bit_rle_rgbe is read (convert XYZE to RGBE)",
                         path=path)
    end = data.find(b"\n", pos)
    if end < 0:
        raise InputError("truncated header (no resolution line)", path=path)
    res = data[pos:end].split()
    pos = end + 1
    if len(res) != 4 or res[0] != b"-Y" or res[2] != b"+X":
        raise InputError(f"unsupported resolution line {b' '.join(res)!r}; expected '-Y H +X W'", path=path)
    try:
        h, w = int(res[1]), int(res[3])
    except ValueError:
        raise InputError(f"bad resolution line {b' '.join(res)!r}", path=path) from None
    if h <= 0 or w <= 0 or h * w > 1 << 28:
        raise InputError(f"implausible image size {w}x{h}", path=path)
    buf = np.frombuffer(data, dtype=np.uint8, offset=pos)
    out = np.empty((h, w, 4), dtype=np.uint8)
    status = _decode_rgbe(buf, out)
    if status < 0:
        row = -status - 1
        raise InputError(f"truncated or corrupt pixel data at scanline {row} of {h}; the file is incomplete",
                         path=path)
    rgbe = out.astype(np.float32)
    e = out[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(np.float32(1.0), e - (128 + 8)), 0.0).astype(np.float32)
    rgb = rgbe[..., :3] * scale[..., None]
    # Radiance convention: stored value = radiance x EXPOSURE, so divide it out.
    if exposure != 1.0 and exposure > 0:
        rgb /= np.float32(exposure)
    return rgb


@numba.njit(cache=True)
def _decode_rgbe(buf, out):  # pragma: no cover - compiled
    """Decode flat or new-style RLE RGBE scanlines into out (H, W, 4); return 0 or -(row+1)."""
    h, w = out.shape[0], out.shape[1]
    n = buf.shape[0]
    p = 0
    for j in range(h):
        if p + 4 > n:
            return -(j + 1)
        rle = (8 <= w < 32768 and buf[p] == 2 and buf[p + 1] == 2 and (buf[p + 2] & 0x80) == 0)
        if not rle:
            # flat (or old RLE, not supported: treated as flat) scanline
            if p + 4 * w > n:
                return -(j + 1)
            for i in range(w):
                for c in range(4):
                    out[j, i, c] = buf[p + 4 * i + c]
            p += 4 * w
            continue
        if (buf[p + 2] << 8 | buf[p + 3]) != w:
            return -(j + 1)
        p += 4
        for c in range(4):
            i = 0
            while i < w:
                if p >= n:
                    return -(j + 1)
                count = buf[p]
                p += 1
                if count > 128:
                    count -= 128
                    if count == 0 or i + count > w or p >= n:
                        return -(j + 1)
                    v = buf[p]
                    p += 1
                    for k in range(count):
                        out[j, i + k, c] = v
                    i += count
                else:
                    if count == 0 or i + count > w or p + count > n:
                        return -(j + 1)
                    for k in range(count):
                        out[j, i + k, c] = buf[p + k]
                    p += count
                    i += count
    return 0


# ----------------------------------------------------------------------------- writing / resampling

def write_exr(path: str | os.PathLike, rgb: np.ndarray, header: dict | None = None) -> None:
    """Write (H, W, 3) float32 linear RGB as a ZIP-compressed OpenEXR, atomically."""
    import OpenEXR

    from takigi.atomic import atomic_file

    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    if header:
        hdr.update(header)
    with atomic_file(path, suffix=".exr") as tmp:
        with OpenEXR.File(hdr, {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}) as f:
            f.write(str(tmp))


def downsample(rgb: np.ndarray, factor: int) -> np.ndarray:
    """Box-downsample radiance by an integer factor, weighting by pixel solid angle.

    Keeps the integral of radiance over the sphere (power) exactly.
    """
    if factor == 1:
        return rgb
    h, w = rgb.shape[:2]
    if h % factor or w % factor:
        raise ValueError(f"downsample factor {factor} does not divide {w}x{h}")
    return _downsample(np.ascontiguousarray(rgb, dtype=np.float32), factor, row_solid_angles(h, w),
                       row_solid_angles(h // factor, w // factor))


@numba.njit(parallel=True, cache=True)
def _downsample(rgb, f, sa, sa2):  # pragma: no cover - compiled
    h2, w2 = rgb.shape[0] // f, rgb.shape[1] // f
    out = np.empty((h2, w2, 3), dtype=np.float32)
    for j2 in numba.prange(h2):
        for i2 in range(w2):
            r = g = b = 0.0
            for j in range(j2 * f, j2 * f + f):
                o = sa[j]
                for i in range(i2 * f, i2 * f + f):
                    r += rgb[j, i, 0] * o
                    g += rgb[j, i, 1] * o
                    b += rgb[j, i, 2] * o
            out[j2, i2, 0] = r / sa2[j2]
            out[j2, i2, 1] = g / sa2[j2]
            out[j2, i2, 2] = b / sa2[j2]
    return out


def write_rgbe(path: str | os.PathLike, rgb: np.ndarray) -> None:
    """Write (H, W, 3) linear RGB as a flat (uncompressed) Radiance .hdr, atomically.

    RGBE encoding (Ward 1991): shared exponent e = frexp(max(r, g, b)), mantissas
    floor(c / 2^e * 256); black below 1e-32.
    """
    from takigi.atomic import atomic_file

    rgb = np.asarray(rgb, dtype=np.float32)
    h, w = rgb.shape[:2]
    m = rgb.max(axis=2)
    mant, e = np.frexp(m)
    scale = np.where(m > 1e-32, mant * 256.0 / np.maximum(m, 1e-38), 0.0)
    out = np.zeros((h, w, 4), dtype=np.uint8)
    out[..., :3] = np.clip(np.floor(rgb * scale[..., None]), 0, 255).astype(np.uint8)
    out[..., 3] = np.where(m > 1e-32, e + 128, 0).astype(np.uint8)
    header = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode("ascii")
    with atomic_file(path, suffix=".hdr") as tmp:
        with open(tmp, "wb") as f:
            f.write(header)
            f.write(out.tobytes())
