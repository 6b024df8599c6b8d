"""Procedural fabric swatches for the virtual gonioreflectometer (docs/capture.md).

The fabrics are those the paper names (METHOD.md sections 1 and 4): kinran (flat
gold-leaf strips floated over a silk twill ground), kikko (tortoise-shell hexagons: gold
outlines, satin fills whose floats turn from shell to shell), shusu (warp-faced 5-harness
satin) and a matte cotton plain weave.

A swatch is a set of *sub-facets*: each texel of the captured image integrates an n x n
grid of sub-texel facets, each with its own micro-facet normal, tangent angle, lobe
spreads and albedos (threads are curved, so the normals under one texel differ and the
data show the mixed, multi-peak specular of real fabric). Geometry comes from a height
field of the woven threads, sampled on the sub-facet grid:

- each thread family (warp along the weave's v, weft along its u) has a cosine
  cross-section (a smooth stand-in for a round thread, tilting up to ``TILT_ACROSS_DEG``
  at its edges) and an undulation along its length that goes over / under the crossing
  threads as the weave matrix says (smoothstep between crossings, tilting up to
  ``TILT_ALONG_DEG``); the visible surface is the upper of the two (so interlacings make
  creases);
- gold-leaf strips are flat (paper-backed foil) with a small random tilt per float, lying
  on top of the ground, tied down by a binding warp every few cells;
- the normal of a sub-facet is normalize(-dh/dx, -dh/dy, 1) from central differences of
  the height field; tilts are clamped to ``MAX_TILT_DEG`` (approximation: the step walls
  at region borders are steep, and no facet is shadowed by its neighbours: masking between
  threads is ignored, only the per-facet Smith term of the model applies).

Lobe axes follow the thread on top: psi is the thread direction (warp: 90 deg, weft: 0 deg
in the weave's frame, rotated with it), sigma_x is the spread *along* the thread and
sigma_y the spread *across* it (fibres lie along the thread, so light spreads across it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from takigi.errors import InputError

KINDS = ("kinran", "kikko", "shusu", "cotton")

TILT_ACROSS_DEG = 32.0   # largest tilt of a thread's cross-section, at its edge
TILT_ALONG_DEG = 20.0    # largest tilt where a thread dives under a crossing one
MAX_TILT_DEG = 60.0      # clamp for step walls at region borders

# Thread materials. rho_d / rho_s: the beckmann model's albedos (linear Rec.709 RGB;
# rho_s is the lobe's slope-space mass, takigi.models.beckmann); sigma_along / across:
# Beckmann spreads (slope units) along and across the thread; fuzz_deg: i.i.d. jitter of
# each sub-facet's normal (stray fibres, foil crinkle).
MATERIALS: dict[str, dict] = {
    "gold":       dict(rho_d=(0.10, 0.075, 0.03), rho_s=(0.95, 0.72, 0.30), sigma_along=0.07,
                       sigma_across=0.11, fuzz_deg=0.4),
    "silk_red":   dict(rho_d=(0.42, 0.05, 0.06), rho_s=(0.07, 0.07, 0.07), sigma_along=0.12,
                       sigma_across=0.26, fuzz_deg=0.6),
    "silk_green": dict(rho_d=(0.05, 0.24, 0.12), rho_s=(0.07, 0.07, 0.07), sigma_along=0.12,
                       sigma_across=0.26, fuzz_deg=0.6),
    "silk_blue":  dict(rho_d=(0.04, 0.08, 0.30), rho_s=(0.07, 0.07, 0.07), sigma_along=0.12,
                       sigma_across=0.26, fuzz_deg=0.6),
    "silk_ivory": dict(rho_d=(0.62, 0.58, 0.46), rho_s=(0.09, 0.09, 0.09), sigma_along=0.10,
                       sigma_across=0.22, fuzz_deg=0.5),
    "cotton":     dict(rho_d=(0.56, 0.50, 0.41), rho_s=(0.05, 0.05, 0.05), sigma_along=0.22,
                       sigma_across=0.32, fuzz_deg=1.0),
}
MATERIAL_NAMES = tuple(MATERIALS)

# Weave matrices: True where the warp (along v) floats over the weft (along u); indexed
# [weft cell m, warp cell k] and tiled.
TWILL_3_1 = np.array([[(k - m) % 4 != 3 for k in range(4)] for m in range(4)])
SATIN_5 = np.array([[(k - 2 * m) % 5 != 0 for k in range(5)] for m in range(5)])   # warp-faced
PLAIN = np.array([[(k + m) % 2 == 0 for k in range(2)] for m in range(2)])


@dataclass
class Swatch:
    """Sub-facet parameter maps of a procedural fabric (module docstring).

    Arrays are (S, H, W[, 3]) with S = subsamples**2 sub-facets per texel, in the sample
    frame (docs/conventions.md): normal (unit, z > 0), psi (radians), sigma_x (along the
    thread), sigma_y (across), rho_d, rho_s (RGB), material (index into MATERIAL_NAMES).
    region (H, W) int: the design region of each texel (index into `regions`).
    """
    kind: str
    normal: np.ndarray
    psi: np.ndarray
    sigma_x: np.ndarray
    sigma_y: np.ndarray
    rho_d: np.ndarray
    rho_s: np.ndarray
    material: np.ndarray
    region: np.ndarray
    regions: tuple[str, ...]
    texel_m: float
    seed: int
    subsamples: int
    metadata: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.region.shape)  # type: ignore[return-value]

    @property
    def size_m(self) -> tuple[float, float]:
        h, w = self.shape
        return (w * self.texel_m, h * self.texel_m)


def _smoothstep(a):
    a = np.clip(a, 0.0, 1.0)
    return a * a * (3.0 - 2.0 * a)


def _weave_height(u, v, period, weave):
    """Height (texel units) and thread angle (0 = weft along u, pi/2 = warp along v) of a
    woven surface in the weave's own frame; u, v in texel units (module docstring)."""
    p = float(period)
    half = 0.46 * p                                   # thread half-width; the rest is gap
    r = np.tan(np.deg2rad(TILT_ACROSS_DEG)) * 2.0 * half / np.pi
    amp = np.tan(np.deg2rad(TILT_ALONG_DEG)) * p / 1.5
    k = np.floor(u / p).astype(np.int64)
    m = np.floor(v / p).astype(np.int64)
    du = u - (k + 0.5) * p
    dv = v - (m + 0.5) * p
    nm, nk = weave.shape

    def state(mm, kk):  # +1 where the warp is over
        return np.where(weave[mm % nm, kk % nk], 1.0, -1.0)

    def prof(d):
        return r * np.cos(0.5 * np.pi * np.clip(d / half, -1.0, 1.0)) - np.where(np.abs(d) > half, 0.3 * r, 0.0)

    # warp k undulates along v: smoothstep between the states of cells m and m +- 1
    mv = np.where(dv >= 0, m + 1, m - 1)
    wv = _smoothstep(np.abs(dv) / p)
    lift_warp = (1.0 - wv) * state(m, k) + wv * state(mv, k)
    ku = np.where(du >= 0, k + 1, k - 1)
    wu = _smoothstep(np.abs(du) / p)
    lift_weft = -((1.0 - wu) * state(m, k) + wu * state(m, ku))
    h_warp = prof(du) + 0.5 * amp * lift_warp
    h_weft = prof(dv) + 0.5 * amp * lift_weft
    warp_top = h_warp >= h_weft
    return np.where(warp_top, h_warp, h_weft), np.where(warp_top, 0.5 * np.pi, 0.0)


def _rotate(x, y, angle):
    c, s = np.cos(angle), np.sin(angle)
    return c * x + s * y, -s * x + c * y


def _layout(kind, x, y, size, rng):
    """Per fine sample: height, thread angle psi, material index, region index."""
    mat = {name: i for i, name in enumerate(MATERIAL_NAMES)}
    if kind == "shusu":
        h, psi = _weave_height(x, y, 6.0, SATIN_5)
        return h, psi, np.full(x.shape, mat["silk_ivory"]), np.zeros(x.shape, np.int64), ("satin",)
    if kind == "cotton":
        h, psi = _weave_height(x, y, 8.0, PLAIN)
        return h, psi, np.full(x.shape, mat["cotton"]), np.zeros(x.shape, np.int64), ("cotton",)
    if kind == "kinran":
        h, psi = _weave_height(x, y, 5.0, TWILL_3_1)
        material = np.full(x.shape, mat["silk_red"])
        # motif: gold on a lattice of lozenges and discs (the pattern areas of kinran)
        s = size / 4.0
        cx, cy = (np.floor(x / s) + 0.5) * s, (np.floor(y / s) + 0.5) * s
        lozenge = (np.abs(x - cx) + np.abs(y - cy)) < 0.42 * s
        disc = np.hypot((x % s) - 0.0, (y % s) - 0.0) < 0.18 * s
        disc |= np.hypot((x % s) - s, (y % s) - s) < 0.18 * s
        disc |= np.hypot((x % s) - s, (y % s) - 0.0) < 0.18 * s
        disc |= np.hypot((x % s) - 0.0, (y % s) - s) < 0.18 * s
        motif = lozenge | disc
        hs, psis, mats = _gold_strips(x, y, 8.0, h, rng, mat)
        h = np.where(motif, hs, h)
        psi = np.where(motif, psis, psi)
        material = np.where(motif, mats, material)
        region = motif.astype(np.int64)
        return h, psi, material, region, ("ground", "gold")
    if kind == "kikko":
        r_hex = size / 5.0
        ci, cj, dist_edge, edge_angle = _hex_cells(x, y, r_hex)
        cell_id = (ci * 7 + cj * 13) % 3
        angle = np.deg2rad(60.0) * cell_id
        u, v = _rotate(x, y, angle)
        h, psi = _weave_height(u, v, 5.0, SATIN_5)
        psi = psi + angle
        colours = np.array([mat["silk_green"], mat["silk_blue"], mat["silk_ivory"]])
        material = colours[cell_id]
        outline = dist_edge < 0.12 * r_hex
        hs, _, _ = _gold_strips(x, y, 6.0, h, rng, mat, binding=False)
        h = np.where(outline, hs, h)
        psi = np.where(outline, edge_angle, psi)
        material = np.where(outline, mat["gold"], material)
        region = np.where(outline, 1, 2)
        return h, psi, material, region, ("ground", "shell-outline", "shell-fill")
    raise InputError(f"unknown fabric kind {kind!r}; must be one of {', '.join(KINDS)}", entry="kind")


def _gold_strips(x, y, period, ground, rng, mat, binding=True):
    """Flat gold-leaf strips along x (weft), one per `period` rows, each float with its own
    small tilt (approximation of foil crinkle: a plane per float, sigma 3 deg)."""
    p = period
    m = np.floor(y / p).astype(np.int64)
    seg_len = 3 * p
    k = np.floor((x + (m % 3) * p) / seg_len).astype(np.int64)
    key = (m * 1009 + k) % 65536
    tilts = rng.normal(0.0, np.tan(np.deg2rad(3.0)), size=(65536, 2))
    gx, gy = tilts[key, 0], tilts[key, 1]
    dv = y - (m + 0.5) * p
    dx = x - (k * seg_len - (m % 3) * p + 0.5 * seg_len)
    top = float(np.max(ground)) + 0.4
    edge = _smoothstep((0.5 * p - np.abs(dv)) / (0.12 * p))      # rounded strip edges
    h = top + gx * dx + gy * dv - 0.6 * (1.0 - edge)
    psi = np.zeros_like(x)
    material = np.full(x.shape, mat["gold"])
    if binding:
        # a binding warp over the strip at each float's end
        bx = x - (k * seg_len - (m % 3) * p)
        bind = np.abs(bx - 0.5 * p) < 0.45 * p
        hb = top + 0.25 + 0.35 * np.cos(0.5 * np.pi * np.clip((bx - 0.5 * p) / (0.45 * p), -1, 1))
        h = np.where(bind, hb, h)
        psi = np.where(bind, 0.5 * np.pi, psi)
        material = np.where(bind, mat["silk_red"], material)
    return h, psi, material


def _hex_cells(x, y, r):
    """Pointy-top hexagon lattice of circumradius r: cell axial coords, distance of each
    point to its cell's boundary, and the direction angle of the nearest edge."""
    q = (np.sqrt(3) / 3 * x - y / 3) / r
    s = (2.0 / 3 * y) / r
    # cube rounding
    cx, cz = q, s
    cy = -cx - cz
    rx, ry, rz = np.round(cx), np.round(cy), np.round(cz)
    dx, dy, dz = np.abs(rx - cx), np.abs(ry - cy), np.abs(rz - cz)
    fix_x = (dx > dy) & (dx > dz)
    fix_y = ~fix_x & (dy > dz)
    rx = np.where(fix_x, -ry - rz, rx)
    ry = np.where(fix_y, -rx - rz, ry)
    rz = np.where(~fix_x & ~fix_y, -rx - ry, rz)
    qi, si = rx, rz
    hx = r * np.sqrt(3) * (qi + si / 2.0)
    hy = r * 1.5 * si
    px, py = x - hx, y - hy
    # the six edge normals of a pointy-top hexagon are at 0, 60, ..., 300 deg
    angles = np.deg2rad(np.arange(6) * 60.0)
    proj = px[..., None] * np.cos(angles) + py[..., None] * np.sin(angles)
    apothem = r * np.sqrt(3) / 2.0
    j = np.argmax(proj, axis=-1)
    dist = apothem - np.max(proj, axis=-1)
    edge_angle = (angles[j] + 0.5 * np.pi) % np.pi
    return qi.astype(np.int64), si.astype(np.int64), dist, edge_angle


def simulate_swatch(kind: str = "kinran", size: int | tuple[int, int] = 128, seed: int = 0,
                    subsamples: int = 3, texel_m: float = 50e-6) -> Swatch:
    """A procedural swatch of `kind` (KINDS) with size x size texels (or (H, W)).

    Each texel integrates subsamples x subsamples sub-facets; texel_m is the texel pitch in
    metres (the sample is size * texel_m across). Deterministic for a given seed.
    """
    if kind not in KINDS:
        raise InputError(f"unknown fabric kind {kind!r}; must be one of {', '.join(KINDS)}", entry="kind")
    hgt, wid = (size, size) if np.isscalar(size) else tuple(size)
    hgt, wid = int(hgt), int(wid)
    if hgt < 4 or wid < 4:
        raise InputError(f"swatch size must be at least 4 x 4 texels, got {hgt} x {wid}", entry="size")
    n = int(subsamples)
    if n < 1:
        raise InputError(f"subsamples must be >= 1, got {subsamples}", entry="subsamples")
    rng = np.random.default_rng(seed)
    # fine grid with one sample of padding for central differences; random offset so
    # seeds give different patterns
    off = rng.uniform(0, 40.0, size=2)
    fy = (np.arange(-1, hgt * n + 1) + 0.5) / n + off[0]
    fx = (np.arange(-1, wid * n + 1) + 0.5) / n + off[1]
    y, x = np.meshgrid(fy, fx, indexing="ij")
    h, psi, material, region, regions = _layout(kind, x, y, float(max(hgt, wid)), rng)
    gy, gx = np.gradient(h, 1.0 / n)
    gy, gx = gy[1:-1, 1:-1], gx[1:-1, 1:-1]
    psi, material, region = psi[1:-1, 1:-1], material[1:-1, 1:-1], region[1:-1, 1:-1]
    slope = np.hypot(gx, gy)
    cap = np.tan(np.deg2rad(MAX_TILT_DEG))
    scale = np.where(slope > cap, cap / np.maximum(slope, 1e-12), 1.0)
    gx, gy = gx * scale, gy * scale
    fuzz = np.array([MATERIALS[m]["fuzz_deg"] for m in MATERIAL_NAMES])[material]
    jitter = rng.normal(size=(2,) + gx.shape) * np.tan(np.deg2rad(fuzz))
    normal = np.stack([-gx + jitter[0], -gy + jitter[1], np.ones_like(gx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)

    def to_sub(a):
        """(H*n, W*n, ...) fine grid -> (S, H, W, ...) sub-facets of each texel."""
        a = a.reshape((hgt, n, wid, n) + a.shape[2:])
        a = np.moveaxis(a, (1, 3), (0, 1))
        return np.ascontiguousarray(a.reshape((n * n, hgt, wid) + a.shape[4:]))

    table = {k: np.array([MATERIALS[m][k] for m in MATERIAL_NAMES], dtype=np.float64)
             for k in ("rho_d", "rho_s", "sigma_along", "sigma_across")}
    mat_s = to_sub(material)
    reg_s = to_sub(region)
    # the texel's design region: the majority of its sub-facets
    counts = np.stack([(reg_s == i).sum(axis=0) for i in range(len(regions))])
    return Swatch(kind=kind, normal=to_sub(normal), psi=to_sub(np.mod(psi, np.pi)),
                  sigma_x=table["sigma_along"][mat_s], sigma_y=table["sigma_across"][mat_s],
                  rho_d=table["rho_d"][mat_s], rho_s=table["rho_s"][mat_s],
                  material=mat_s.astype(np.int16), region=np.argmax(counts, axis=0).astype(np.int16),
                  regions=tuple(regions), texel_m=float(texel_m), seed=int(seed), subsamples=n,
                  metadata={"materials": list(MATERIAL_NAMES)})
