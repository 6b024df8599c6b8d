"""Yarn-level woven microgeometry of a fabric swatch, as triangle meshes (docs/capture.md,
"The path-traced gonioreflectometer").

The independent virtual gonioreflectometer (takigi.sim.mitsuba_render) path-traces these
meshes; unlike takigi.sim.swatch, nothing here is a reflectance lobe: the texels' lobes,
shadows and inter-reflections come out of the geometry and the yarns' surface BSDFs.

Units: **texels** (one texel of the captured image = 1 unit), sample frame
(docs/conventions.md): x = weft (texture u), y = warp (texture v), z up. The visible
swatch is [0, size]^2; the geometry continues `margin` texels beyond it on every side so
that edge texels are shadowed and lit by neighbours as interior ones are.

Construction (each piece a `Part`, one mesh):

- **ground weave**: warp yarns along y at x = (j + 1/2) p, weft yarns along x at
  y = (i + 1/2) p, each a tube of elliptical cross-section (half width 0.46 p, half height
  h = 0.22 p) whose centre line goes up to +h where the yarn is on top at a crossing and
  down to -h where it is below, as the weave matrix says, with a cosine ease between
  crossings (so floats stay flat and interlacings dip); vertex normals are the ellipse's
  analytic normals (smooth yarns);
- **strips** (kinran, kikko): flat paper-backed gold leaf, supplementary weft bands
  along x (pitch, width), floating just above the ground where the motif is on and diving
  below the backing where it is off (the float's ends dive over half a texel); the leaf
  is crinkled: its height and its twist across the band are random at nodes `cell`
  texels apart (sd `CRINKLE` of a cell, twist sd `TWIST_DEG`), eased between nodes;
- **binding warps** (kinran): thin silk yarns arching over each strip every `bind`
  texels, the ties that hold floats down;
- **backing**: a plane below the weave (what shows through the gaps).

Each Part names its BSDF (`material`, a key of takigi.sim.mitsuba_render.BSDFS) and its
region class (0 ground, 1 the feature yarns: gold strips or satin floats), from which the
region map (ground, strips, borders) is computed by casting rays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from takigi.errors import InputError

KINDS = ("kinran", "shusu", "kikko")
CRINKLE = 0.04       # sd of the leaf's node heights, in units of the node spacing
TWIST_DEG = 3.0      # sd of the leaf's twist about its long axis at each node
SIDES = 10           # vertices around a yarn tube
STEP = 0.2           # texels between rings of a tube / rows of a strip

TWILL_3_1 = np.array([[(k - m) % 4 != 3 for k in range(4)] for m in range(4)])
SATIN_5 = np.array([[(k - 2 * m) % 5 != 0 for k in range(5)] for m in range(5)])   # warp-faced
PLAIN = np.array([[(k + m) % 2 == 0 for k in range(2)] for m in range(2)])


@dataclass
class Part:
    """One mesh: vertices (V, 3), faces (F, 3) counter-clockwise seen from outside,
    normals (V, 3) unit (shading normals), texcoords (V, 2) (u along the yarn),
    material (a BSDF key), region_class (0 ground, 1 feature)."""
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    texcoords: np.ndarray
    material: str
    region_class: int


@dataclass
class WeaveScene:
    """The swatch's meshes and what the regions are called (module docstring)."""
    kind: str
    size: int
    seed: int
    margin: float
    parts: list[Part] = field(default_factory=list)
    regions: tuple[str, ...] = ("ground", "strips", "borders")
    backing_material: str = "backing"
    backing_z: float = -1.0
    bsdfs: dict = field(default_factory=dict)     # BSDFs of this scene's own, beside mitsuba_render.BSDFS

    @property
    def triangle_count(self) -> int:
        return int(sum(len(p.faces) for p in self.parts))


def _ease(z_nodes: np.ndarray, s_nodes: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Cosine interpolation of node values z_nodes at positions s_nodes (sorted) to s."""
    k = np.clip(np.searchsorted(s_nodes, s) - 1, 0, len(s_nodes) - 2)
    t = np.clip((s - s_nodes[k]) / (s_nodes[k + 1] - s_nodes[k]), 0.0, 1.0)
    e = 0.5 - 0.5 * np.cos(np.pi * t)
    return z_nodes[k] + (z_nodes[k + 1] - z_nodes[k]) * e


def _grid_faces(rows: int, cols: int, wrap: bool) -> np.ndarray:
    """Quads of a (rows x cols) vertex grid, two triangles each; wrap closes the columns."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols if wrap else cols - 1), indexing="ij")
    a = r * cols + c
    b = r * cols + (c + 1) % cols
    d = (r + 1) * cols + c
    e = (r + 1) * cols + (c + 1) % cols
    return np.concatenate([np.stack([a, b, e], -1).reshape(-1, 3),
                           np.stack([a, e, d], -1).reshape(-1, 3)]).astype(np.uint32)


def tube(path: np.ndarray, half_width: float, half_height: float, name: str, material: str,
         region_class: int = 0) -> Part:
    """A yarn: elliptical cross-section (half_width across, half_height up) swept along
    `path` (N, 3), which runs roughly horizontally. Ring frame: T along the path,
    side = normalize(z x T), up = T x side; vertex p + a cos(t) side + b sin(t) up with the
    ellipse's normal normalize(cos(t)/a side + sin(t)/b up)."""
    d = np.gradient(path, axis=0)
    t = d / np.linalg.norm(d, axis=1, keepdims=True)
    side = np.cross(np.array([0.0, 0.0, 1.0]), t)
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    up = np.cross(t, side)
    ang = np.linspace(0.0, 2 * np.pi, SIDES, endpoint=False)
    ca, sa = np.cos(ang)[None, :, None], np.sin(ang)[None, :, None]
    v = path[:, None] + half_width * ca * side[:, None] + half_height * sa * up[:, None]
    n = ca / half_width * side[:, None] + sa / half_height * up[:, None]
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    uv = np.stack(np.broadcast_arrays(s[:, None], ang[None, :] / (2 * np.pi)), -1)
    f = _grid_faces(len(path), SIDES, wrap=True)
    # orient outward: (b - a) x (e - a) along the normal
    vv = v.reshape(-1, 3)
    g = np.cross(vv[f[:, 1]] - vv[f[:, 0]], vv[f[:, 2]] - vv[f[:, 0]])
    if np.sum(g * n.reshape(-1, 3)[f[:, 0]]) < 0:
        f = f[:, [0, 2, 1]]
    return Part(name, vv.astype(np.float32), f, n.reshape(-1, 3).astype(np.float32),
                uv.reshape(-1, 2).astype(np.float32), material, region_class)


def sheet(x: np.ndarray, v: np.ndarray, z: np.ndarray, y0: float, name: str, material: str,
          region_class: int) -> Part:
    """A height-field ribbon: vertices (x_i, y0 + v_j, z_ij), facing +z, normals from the
    height field's central differences."""
    xx, vv = np.meshgrid(x, v, indexing="ij")
    dzdx = np.gradient(z, x, axis=0)
    dzdv = np.gradient(z, v, axis=1)
    n = np.stack([-dzdx, -dzdv, np.ones_like(z)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    verts = np.stack([xx, y0 + vv, z], -1).reshape(-1, 3)
    f = _grid_faces(len(x), len(v), wrap=False)       # (x, v) right-handed: faces up
    uv = np.stack([xx, vv], -1).reshape(-1, 2)
    return Part(name, verts.astype(np.float32), f, n.reshape(-1, 3).astype(np.float32),
                uv.astype(np.float32), material, region_class)


def ground_weave(scene: WeaveScene, weave: np.ndarray, period: float, material: str,
                 feature_warp: bool = False) -> float:
    """Warp and weft tubes of a weave matrix [weft m, warp k] (True: warp on top), tiled
    over the swatch and its margin. Returns the height of the yarns' tops (2 h)."""
    h = 0.22 * period
    lo, hi = -scene.margin, scene.size + scene.margin
    n_cells = int(np.ceil((hi - lo) / period)) + 1
    first = int(np.floor(lo / period))
    idx = np.arange(first, first + n_cells)
    centres = (idx + 0.5) * period
    s = np.arange(lo, hi + STEP / 2, STEP)
    mw, kw = weave.shape
    for k in idx:
        over = np.array([weave[m % mw, k % kw] for m in idx])
        z = _ease(np.where(over, h, -h), centres, s)
        path = np.stack([np.full_like(s, (k + 0.5) * period), s, z], -1)
        scene.parts.append(tube(path, 0.46 * period, h, f"warp{k}", material, int(feature_warp)))
    for m in idx:
        over = np.array([not weave[m % mw, k % kw] for k in idx])
        z = _ease(np.where(over, h, -h), centres, s)
        path = np.stack([s, np.full_like(s, (m + 0.5) * period), z], -1)
        scene.parts.append(tube(path, 0.46 * period, h, f"weft{m}", material, 0))
    scene.backing_z = -2.2 * h
    return 2.0 * h


def strips(scene: WeaveScene, motif, pitch: float, width: float, cell: float, z_top: float,
           rng: np.random.Generator, bind: float | None = None, bind_material: str = "silk_red") -> None:
    """Gold-leaf supplementary wefts (module docstring): band r covers
    y in [r pitch + (pitch - width) / 2, + width]; on top where motif(x, y) is true at the
    cell's centre, under the backing elsewhere."""
    lo, hi = -scene.margin, scene.size + scene.margin
    x = np.arange(lo, hi + STEP / 2, STEP)
    v = np.linspace(-width / 2, width / 2, max(3, int(np.ceil(width / STEP)) + 1))
    nodes = np.arange(lo - cell, hi + 2 * cell, cell)
    r0, r1 = int(np.floor(lo / pitch)), int(np.ceil(hi / pitch))
    under = scene.backing_z - 0.5
    for r in range(r0, r1 + 1):
        yc = (r + 0.5) * pitch
        on = np.array([bool(motif(xn + cell / 2, yc)) for xn in nodes])
        # float nodes: on cells sit at z_top, off cells under the backing; the dive takes
        # half a texel at each end of a float
        xs = np.repeat(nodes, 2) + np.tile([0.25, cell - 0.25], len(nodes))
        zs = np.repeat(np.where(on, z_top, under), 2)
        base = np.interp(x, xs, zs)
        height = _ease(rng.normal(0.0, CRINKLE * cell, len(nodes)), nodes, x)
        twist = _ease(np.tan(np.deg2rad(rng.normal(0.0, TWIST_DEG, len(nodes)))), nodes, x)
        z = (base + height)[:, None] + twist[:, None] * v[None, :]
        if not (base > under + 1e-6).any():
            continue
        scene.parts.append(sheet(x, v, z, yc, f"strip{r}", "gold", 1))
        if bind is None:
            continue
        # binding warps: thin tubes across the band at every `bind` texels where it floats
        for xb in np.arange(np.ceil(lo / bind) * bind, hi, bind):
            if not motif(xb, yc):
                continue
            ys = np.arange(yc - width / 2 - 0.6, yc + width / 2 + 0.6 + STEP / 2, STEP)
            zb = np.where(np.abs(ys - yc) <= width / 2, z_top + 0.12, z_top - 0.25)
            zb = np.convolve(np.pad(zb, 2, mode="edge"), np.ones(5) / 5, mode="valid")
            path = np.stack([np.full_like(ys, xb), ys, zb], -1)
            scene.parts.append(tube(path, 0.3, 0.12, f"bind{r}_{xb:g}", bind_material, 0))


def _lozenges(x, y, period=16.0):
    """kinran motif: lozenges and discs on a `period` lattice; True where the gold floats."""
    u, w = np.mod(x, period) - period / 2, np.mod(y, period) - period / 2
    lozenge = np.abs(u) / (0.45 * period) + np.abs(w) / (0.4 * period) <= 1.0
    uc, wc = np.mod(x + period / 2, period) - period / 2, np.mod(y + period / 2, period) - period / 2
    disc = uc * uc + wc * wc <= (0.18 * period) ** 2
    return lozenge | disc


def _hex_outline(x, y, radius=8.0, width=1.8):
    """kikko motif: True within `width` of the edges of a pointy-top hexagonal lattice of
    circumradius `radius` (the tortoise-shell outlines)."""
    a1 = np.array([np.sqrt(3) * radius, 0.0])
    a2 = np.array([np.sqrt(3) / 2 * radius, 1.5 * radius])
    basis = np.stack([a1, a2], 1)
    p = np.array([x, y], float)
    f = np.linalg.solve(basis, p)
    best = np.inf
    dirs = [np.array([np.cos(a), np.sin(a)]) for a in np.deg2rad([30.0, 90.0, 150.0])]
    for i in range(int(np.floor(f[0])) - 1, int(np.floor(f[0])) + 3):
        for j in range(int(np.floor(f[1])) - 1, int(np.floor(f[1])) + 3):
            q = p - basis @ np.array([i, j])
            if q @ q < best:
                best = q @ q
                dh = max(abs(q @ d) for d in dirs)
    return np.sqrt(3) / 2 * radius - dh <= width


def build(kind: str, size: int = 16, seed: int = 0, margin: float = 6.0) -> WeaveScene:
    """The meshes of swatch `kind` (KINDS), `size` x `size` texels (module docstring)."""
    if kind not in KINDS:
        raise InputError(f"unknown fabric {kind!r}; the path-traced renderer builds {', '.join(KINDS)}",
                         entry="kind")
    if int(size) != size or size < 1:
        raise InputError(f"must be a whole number >= 1, got {size}", entry="size")
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    if kind == "kinran":
        sc = WeaveScene(kind, int(size), seed, margin, backing_material="backing_red")
        top = ground_weave(sc, TWILL_3_1, 2.0, "silk_red")
        strips(sc, _lozenges, pitch=3.0, width=2.75, cell=2.0, z_top=top + 0.06, rng=rng, bind=6.0)
    elif kind == "kikko":
        sc = WeaveScene(kind, int(size), seed, margin, backing_material="backing_green")
        top = ground_weave(sc, SATIN_5, 1.6, "silk_green")
        strips(sc, _hex_outline, pitch=2.2, width=1.9, cell=1.5, z_top=top + 0.06, rng=rng)
    else:   # shusu: warp-faced satin, the warp floats are the feature
        sc = WeaveScene(kind, int(size), seed, margin, regions=("ground", "floats", "borders"),
                        backing_material="backing_ivory")
        ground_weave(sc, SATIN_5, 2.5, "silk_ivory", feature_warp=True)
    return sc
