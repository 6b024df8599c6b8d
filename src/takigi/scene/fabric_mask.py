"""The fabric mask and pattern colour in the garment's texture space (paper section 3.3, fig. 7).

The mask says, per point of the fabric layout (takigi.scene.performer.LAYOUT_M, u = weft,
v = warp), which woven structure it is: a **slot** (SLOTS) naming a material of the BTF
material set. The pattern-colour image gives the diffuse colour of the pattern areas
(the paper uses the pattern areas' colour as the diffuse object colour).

Default design (procedural, in metres of fabric so it is continuous on every panel):
linked hexagons -- gold (kinran) outlines around tortoise-shell (kikko) cells, with
six-petalled roundels (pattern areas, coloured) in every third cell, and every other
0.36 m band (along the warp) on a gold kinran ground instead of kikko -- on the outer
garment, and plain satin (shusu) on the under-kimono.

Your own mask: an RGB PNG whose every pixel is one of the SLOTS' `mask_color`, with the
layout's aspect ratio (4:3, e.g. 1280 x 960 = 2.5 mm per texel), row 0 = v = 0 (top).
`load_mask` checks size and colours and names the first bad pixel. See docs/scene.md.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from takigi.errors import InputError
from takigi.scene.performer import LAYOUT_M, PANELS

# index, name, mask colour (sRGB 8-bit, exact), material in the BTF material set, diffuse
SLOTS = [
    {"index": 0, "name": "kinran", "mask_color": [255, 200, 0], "material": "kinran", "diffuse": "btf"},
    {"index": 1, "name": "kikko", "mask_color": [0, 160, 80], "material": "kikko", "diffuse": "btf"},
    {"index": 2, "name": "pattern", "mask_color": [220, 40, 40], "material": "shusu", "diffuse": "pattern"},
    {"index": 3, "name": "shusu", "mask_color": [60, 60, 220], "material": "shusu", "diffuse": "btf"},
]
DEFAULT_SIZE = (1280, 960)          # (width, height): 2.5 mm per texel over LAYOUT_M
MIN_SIZE = (320, 240)
HEX_RADIUS_M = 0.045                # kikko cell circumradius (assumption: ~9 cm across)
LINE_M = 0.004                      # gold outline half-width
BAND_M = 0.36                       # height of the alternating kikko / kinran-ground bands (assumption)

# sRGB colours of the pattern-colour image per slot (pattern areas: per roundel, PALETTE)
SLOT_DISPLAY = {0: (212, 172, 60), 1: (40, 96, 72), 2: (200, 40, 50), 3: (232, 226, 210)}
PALETTE = np.array([(196, 38, 48), (38, 70, 160), (238, 232, 214), (112, 58, 140), (70, 150, 96)], dtype=np.uint8)


def slot_colors() -> np.ndarray:
    return np.array([s["mask_color"] for s in SLOTS], dtype=np.uint8)


def _hex_round(q, r):
    """Nearest hexagon of axial (fractional) coordinates (Red Blob Games' cube rounding)."""
    x, z = q, r
    y = -x - z
    rx, ry, rz = np.round(x), np.round(y), np.round(z)
    dx, dy, dz = np.abs(rx - x), np.abs(ry - y), np.abs(rz - z)
    fix_x = (dx > dy) & (dx > dz)
    fix_y = ~fix_x & (dy > dz)
    rx = np.where(fix_x, -ry - rz, rx)
    rz = np.where(~fix_x & ~fix_y, -rx - ry, rz)
    return rx.astype(np.int64), rz.astype(np.int64)


def default_mask(size: tuple[int, int] = DEFAULT_SIZE) -> tuple[np.ndarray, np.ndarray]:
    """(index (H, W) uint8, pattern colour (H, W, 3) uint8 sRGB) of the default design."""
    W, H = size
    u = (np.arange(W) + 0.5) / W * LAYOUT_M[0]
    v = (np.arange(H) + 0.5) / H * LAYOUT_M[1]
    X, Y = np.meshgrid(u, v)
    R = HEX_RADIUS_M
    # pointy-top hexagons, axial coordinates
    q = (np.sqrt(3) / 3 * X - Y / 3) / R
    r = (2.0 / 3.0 * Y) / R
    cq, cr = _hex_round(q, r)
    cx = R * np.sqrt(3) * (cq + cr / 2)
    cy = R * 1.5 * cr
    dx, dy = X - cx, Y - cy
    # hexagon "radius" (distance to the edge lines) for pointy-top cells: apothem directions 0, 60, 120 deg
    ang = np.deg2rad([0.0, 60.0, 120.0])
    d_hex = np.max(np.abs(dx[..., None] * np.cos(ang) + dy[..., None] * np.sin(ang)), axis=-1)
    apothem = R * np.sqrt(3) / 2
    index = np.full((H, W), 1, dtype=np.uint8)            # kikko cell
    index[d_hex > apothem - LINE_M] = 0                    # kinran outline (linked hexagons)
    # dan-gawari: alternate warp-wise bands where the cells are gold ground (kinran) instead
    # of tortoise-shell, as karaori alternate their grounds (band height BAND_M)
    gold_band = (np.floor(Y / BAND_M) % 2) == 1
    index[gold_band & (index == 1)] = 0
    rho = np.hypot(dx, dy)
    theta = np.arctan2(dy, dx)
    has_roundel = ((cq - cr) % 3) == 0
    petal = rho < 0.62 * apothem * (0.78 + 0.22 * np.cos(6 * theta))
    ring = np.abs(rho - 0.24 * apothem) < 0.05 * apothem
    roundel = has_roundel & petal
    index[roundel] = 2
    index[roundel & ring] = 0                              # a gold ring inside the roundel
    colour = np.zeros((H, W, 3), dtype=np.uint8)
    for k, c in SLOT_DISPLAY.items():
        colour[index == k] = c
    pal = PALETTE[((cq * 7 + cr * 3) % len(PALETTE) + len(PALETTE)) % len(PALETTE)]
    colour[index == 2] = pal[index == 2]
    # the under-kimono panels: plain satin
    for name, (u0, v0, w, h, which) in PANELS.items():
        if which != "under":
            continue
        i0, i1 = int(np.floor(u0 / LAYOUT_M[0] * W)), int(np.ceil((u0 + w) / LAYOUT_M[0] * W))
        j0, j1 = int(np.floor(v0 / LAYOUT_M[1] * H)), int(np.ceil((v0 + h) / LAYOUT_M[1] * H))
        # one texel of margin so texels under the panel's edge vertices are satin too
        j0, i0 = max(j0 - 1, 0), max(i0 - 1, 0)
        index[j0:j1 + 1, i0:i1 + 1] = 3
        colour[j0:j1 + 1, i0:i1 + 1] = SLOT_DISPLAY[3]
    return index, colour


def index_to_colors(index: np.ndarray) -> np.ndarray:
    return slot_colors()[index]


def _read_rgb(path: Path, what: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    if not path.exists():
        raise InputError(f"no such {what} image; give the path of an existing PNG", path=path)
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError) as exc:
        raise InputError(f"cannot be read as an image ({exc}); give an 8-bit RGB PNG", path=path) from None


def check_size(shape, path, what: str) -> None:
    h, w = shape[:2]
    target = LAYOUT_M[0] / LAYOUT_M[1]
    if w < MIN_SIZE[0] or h < MIN_SIZE[1] or abs(w / h - target) > 1.0 / h:
        raise InputError(f"{what} is {w} x {h}; it must cover the fabric layout ({LAYOUT_M[0]} x {LAYOUT_M[1]} m, "
                         f"aspect 4:3), e.g. {DEFAULT_SIZE[0]} x {DEFAULT_SIZE[1]} (2.5 mm per texel), at least "
                         f"{MIN_SIZE[0]} x {MIN_SIZE[1]}: resize it (nearest neighbour) to a 4:3 size",
                         path=path)


def mask_index_from_colors(rgb: np.ndarray, path=None) -> np.ndarray:
    """Slot index per pixel of a colour-coded mask; unknown colours are an error."""
    pal = slot_colors().astype(np.int32)
    flat = rgb.reshape(-1, 3).astype(np.int32)
    key = (flat[:, 0] << 16) | (flat[:, 1] << 8) | flat[:, 2]
    pkey = (pal[:, 0] << 16) | (pal[:, 1] << 8) | pal[:, 2]
    match = key[:, None] == pkey[None, :]
    ok = match.any(axis=1)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        j, i = divmod(int(bad[0]), rgb.shape[1])
        allowed = ", ".join(f"{s['name']} = {tuple(s['mask_color'])}" for s in SLOTS)
        raise InputError(f"{bad.size} pixels have colours that name no material slot; the first at column {i}, "
                         f"row {j} is {tuple(int(c) for c in rgb[j, i])}. Allowed colours (exact, no "
                         f"anti-aliasing): {allowed}", path=path, entry="fabric mask")
    return np.argmax(match, axis=1).astype(np.uint8).reshape(rgb.shape[:2])


def load_mask(path: str | os.PathLike) -> np.ndarray:
    """Read a user's colour-coded mask PNG; returns the slot index (H, W) uint8."""
    path = Path(path)
    rgb = _read_rgb(path, "fabric mask")
    check_size(rgb.shape, path, "the fabric mask")
    return mask_index_from_colors(rgb, path)


def load_pattern(path: str | os.PathLike, shape: tuple[int, int]) -> np.ndarray:
    """Read a user's pattern-colour PNG (sRGB); it must have the mask's size."""
    path = Path(path)
    rgb = _read_rgb(path, "pattern colour")
    if rgb.shape[:2] != tuple(shape):
        raise InputError(f"the pattern colour image is {rgb.shape[1]} x {rgb.shape[0]} but the fabric mask is "
                         f"{shape[1]} x {shape[0]}; they share one texture space and must have the same size",
                         path=path)
    return rgb


def pattern_from_index(index: np.ndarray) -> np.ndarray:
    """A pattern colour for a user mask without one: each slot's display colour."""
    colour = np.zeros(index.shape + (3,), dtype=np.uint8)
    for k, c in SLOT_DISPLAY.items():
        colour[index == k] = c
    return colour
