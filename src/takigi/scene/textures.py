"""Procedural textures of the stage (8-bit sRGB images, seeded, deterministic).

Each function returns a uint8 (H, W, 3) array. Colours are picked to read as the
materials of a Noh stage under daylight (approximations, stated per texture); the
pattern-area colours of the costume live in takigi.scene.fabric_mask.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFilter


def _value_noise(h: int, w: int, cells: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """Smooth periodic value noise in [0, 1] (bicubic upsampling of a random grid)."""
    grid = rng.random((cells[0], cells[1])).astype(np.float32)
    big = np.tile(grid, (3, 3))
    img = Image.fromarray(big).resize((w * 3, h * 3), Image.BICUBIC)
    a = np.asarray(img)[h:2 * h, w:2 * w]
    return np.clip(a, 0, 1)


def _to_u8(rgb: np.ndarray) -> np.ndarray:
    return np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)


def hinoki_boards(width: int = 512, height: int = 256, seed: int = 0) -> np.ndarray:
    """Polished hinoki (Japanese cypress) board texture; u (columns) runs ALONG the grain.

    Approximation: straight-grained quarter-sawn board; annual rings as thin darker
    lines across v, modulated by smooth noise. Base colour: pale straw (sRGB ~ 222/196/152).
    """
    rng = np.random.default_rng(seed)
    v = np.arange(height)[:, None] / height
    warp = _value_noise(height, width, (8, 4), rng) * 0.06
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * (v * 9.0 + warp * 5.0))
    rings = rings ** 6
    streak = _value_noise(height, width, (32, 3), rng)
    base = np.array([222, 196, 152]) / 255.0
    shade = 1.0 - 0.16 * rings - 0.06 * (streak - 0.5)
    return _to_u8(base[None, None, :] * shade[..., None])


def aged_wood(width: int = 256, height: int = 512, seed: int = 1) -> np.ndarray:
    """Weathered hinoki for pillars, beams, railings: v (rows) along the grain, greyer."""
    rng = np.random.default_rng(seed)
    u = np.arange(width)[None, :] / width
    warp = _value_noise(height, width, (3, 8), rng) * 0.08
    rings = (0.5 + 0.5 * np.sin(2 * np.pi * (u * 14.0 + warp * 6.0))) ** 4
    base = np.array([168, 140, 104]) / 255.0
    shade = 1.0 - 0.18 * rings - 0.1 * (_value_noise(height, width, (40, 6), rng) - 0.5)
    return _to_u8(base * shade[..., None])


def shirasu(size: int = 512, seed: int = 2) -> np.ndarray:
    """White gravel: near-white grains with grey speckle (1 texture = 1 m)."""
    rng = np.random.default_rng(seed)
    grains = rng.random((size, size))
    speck = _value_noise(size, size, (96, 96), rng)
    lum = 0.80 + 0.12 * speck - 0.25 * (grains > 0.93) + 0.05 * (grains < 0.3)
    rgb = np.stack([lum, lum * 0.985, lum * 0.96], -1)
    return _to_u8(np.clip(rgb, 0, 1))


def hiwada_roof(width: int = 256, height: int = 256, seed: int = 3) -> np.ndarray:
    """Cypress-bark shingles (hiwada-buki): dark brown courses running across u."""
    rng = np.random.default_rng(seed)
    v = np.arange(height)[:, None] / height
    courses = (v * 16.0) % 1.0
    n = _value_noise(height, width, (24, 64), rng)
    lum = 0.75 + 0.25 * courses - 0.2 * (n - 0.5)
    base = np.array([96, 64, 44]) / 255.0
    return _to_u8(base * lum[..., None])


def kagami_ita_pine(width: int = 1024, height: int = 512, seed: int = 4) -> np.ndarray:
    """The painted old pine (oimatsu) of the kagami-ita, procedural.

    Approximation of the restoration the paper textures from: a gnarled trunk rising
    from the lower left, branches spreading right, foliage as layered dark-green cloud
    pads with lighter edges, on a pale aged-wood ground with vertical board joints.
    """
    rng = np.random.default_rng(seed)
    ground = aged_wood(width, height, seed=seed + 10).astype(np.float32)
    ground = ground * 0.35 + np.array([214, 196, 158]) * 0.65
    for k in range(1, 8):   # vertical board joints
        x = int(k * width / 8)
        ground[:, x - 1:x + 1] *= 0.85
    img = Image.fromarray(np.clip(ground, 0, 255).astype(np.uint8))
    draw = ImageDraw.Draw(img)
    s = height / 512.0

    # trunk: a wobbling polyline from the ground up and to the right
    pts = []
    x, y = 0.30 * width, height * 1.0
    for i in range(14):
        pts.append((x, y))
        x += (18 + rng.normal(0, 10)) * s * 1.4
        y -= (30 + rng.normal(0, 6)) * s
    for i in range(len(pts) - 1):
        wid = int((46 - 2.6 * i) * s)
        draw.line([pts[i], pts[i + 1]], fill=(92, 64, 44), width=max(wid, 4))
        draw.line([pts[i], pts[i + 1]], fill=(60, 40, 28), width=max(wid // 4, 1))
    # branches: from points of the trunk, mostly horizontal
    pads = []
    for j, i in enumerate((4, 6, 8, 10, 12, 13)):
        bx, by = pts[i]
        direction = -1 if j % 3 == 1 else 1
        length = (260 - 24 * j + rng.normal(0, 25)) * s * 1.3
        ex, ey = bx + direction * length, by - rng.uniform(5, 40) * s
        mx, my = (bx + ex) / 2, (by + ey) / 2 + rng.normal(0, 18) * s
        draw.line([(bx, by), (mx, my), (ex, ey)], fill=(80, 56, 38), width=int(14 * s) + 2, joint="curve")
        for t in np.linspace(0.35, 1.0, 3):
            pads.append((bx + (ex - bx) * t, by + (ey - by) * t - 10 * s))
    # foliage pads: flat-bottomed clouds (the stylised kano-school pine needle masses)
    for cx, cy in pads:
        rw, rh = rng.uniform(70, 120) * s, rng.uniform(28, 44) * s
        for _ in range(4):
            ox, oy = rng.normal(0, rw * 0.35), rng.normal(0, rh * 0.25)
            draw.ellipse([cx + ox - rw, cy + oy - rh, cx + ox + rw, cy + oy + rh], fill=(38, 74, 40))
        draw.ellipse([cx - rw * 0.7, cy - rh * 0.9, cx + rw * 0.7, cy - rh * 0.1], fill=(58, 102, 56))
    img = img.filter(ImageFilter.GaussianBlur(0.8))
    return np.asarray(img)


def agemaku(width: int = 256, height: int = 256) -> np.ndarray:
    """The five-colour curtain at the end of the bridge: vertical bands (columns = u)."""
    colours = np.array([[40, 110, 60], [220, 180, 40], [180, 40, 40], [235, 230, 220], [90, 50, 120]])
    band = (np.arange(width) * 5 // width)
    return np.broadcast_to(colours[band][None, :, :], (height, width, 3)).astype(np.uint8).copy()


def iron(size: int = 128, seed: int = 5) -> np.ndarray:
    """Forged iron, dark with rusty mottling."""
    rng = np.random.default_rng(seed)
    n = _value_noise(size, size, (12, 12), rng)
    base = np.array([40, 36, 34]) / 255.0
    rust = np.array([86, 50, 30]) / 255.0
    return _to_u8(base * (1 - n[..., None] * 0.5) + rust * (n[..., None] * 0.5))


def firewood(size: int = 128, seed: int = 6) -> np.ndarray:
    """Split pine logs, brown with charred patches; v (rows) along the log."""
    rng = np.random.default_rng(seed)
    n = _value_noise(size, size, (4, 24), rng)
    base = np.array([120, 84, 52]) / 255.0
    return _to_u8(base * (0.5 + 0.6 * n[..., None]))


def pine_needles(size: int = 128, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = _value_noise(size, size, (32, 32), rng)
    return _to_u8(np.array([40, 80, 42]) / 255.0 * (0.7 + 0.5 * n[..., None]))
