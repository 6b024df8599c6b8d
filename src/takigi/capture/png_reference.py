"""Reference 16-bit PNG decoder in numpy (PNG specification, W3C 2003, sections 9-10:
a zlib stream of filtered scanlines; filters None, Sub, Up, Average, Paeth).

Not used to read captures (takigi.capture.images reads 16-bit PNGs through OpenCV's
libpng); kept as the independent reference the tests hold that reader to, bit for bit,
and as bench/bench_png16.py's baseline. Non-interlaced files only.
"""

from __future__ import annotations

import zlib

import numpy as np

from takigi.errors import InputError


def decode_png16(data: bytes, path=None) -> np.ndarray:
    """(H, W, 3) or (H, W) uint16 of a 16-bit PNG file's bytes (grey, RGB; alpha dropped)."""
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
