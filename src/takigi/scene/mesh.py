"""Triangle meshes for the generated scene: primitives, normals and tangents.

A `Mesh` holds what a glTF primitive holds (docs/formats/bundle.md): positions, normals,
TEXCOORD_0, TANGENT (xyz = dP/du, w = handedness, B = w (N x T), glTF 2.0 spec 3.7.2.1),
and optionally skin joints/weights. All arrays are float32 / uint32, metres, Y up.

Tangents are computed per vertex from the UV parametrisation by Lengyel's method
(E. Lengyel, "Computing tangent space basis vectors for an arbitrary mesh", 2001):
per triangle solve dP = T du + B dv, accumulate over the triangles of each vertex,
Gram-Schmidt T against N. This is not MikkTSpace (approximation: identical on the
grid-like meshes generated here, up to per-vertex averaging), but its T is the weft
direction the BTF needs, which is what the bundle promises.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Mesh:
    positions: np.ndarray                 # (N, 3) float32
    indices: np.ndarray                   # (M, 3) uint32, counter-clockwise = front
    uvs: np.ndarray | None = None         # (N, 2) float32, TEXCOORD_0
    normals: np.ndarray | None = None     # (N, 3) float32
    tangents: np.ndarray | None = None    # (N, 4) float32
    joints: np.ndarray | None = None      # (N, 4) uint16
    weights: np.ndarray | None = None     # (N, 4) float32
    extras: dict = field(default_factory=dict)

    def __post_init__(self):
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float32).reshape(-1, 3)
        self.indices = np.ascontiguousarray(self.indices, dtype=np.uint32).reshape(-1, 3)
        if self.uvs is not None:
            self.uvs = np.ascontiguousarray(self.uvs, dtype=np.float32).reshape(-1, 2)

    @property
    def n_vertices(self) -> int:
        return len(self.positions)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.positions.min(axis=0), self.positions.max(axis=0)

    def finish(self, tangents: bool = True) -> "Mesh":
        """Fill normals (if missing) and tangents (if asked and UVs exist)."""
        if self.normals is None:
            self.normals = vertex_normals(self.positions, self.indices)
        if tangents and self.uvs is not None and self.tangents is None:
            self.tangents = vertex_tangents(self.positions, self.normals, self.uvs, self.indices)
        return self


# ---------------------------------------------------------------------- normals, tangents

def vertex_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unit; +Y where a vertex has no area)."""
    p = positions.astype(np.float64)
    tri = p[indices]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])   # length = 2 x area
    n = np.zeros_like(p)
    for k in range(3):
        np.add.at(n, indices[:, k], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 1e-20, n / np.where(length > 0, length, 1), [0.0, 1.0, 0.0])
    return n.astype(np.float32)


def triangle_uv_frames(positions, uvs, indices):
    """Per-triangle (dP/du, dP/dv, valid) from dP = T du + B dv (Lengyel 2001)."""
    p = positions.astype(np.float64)[indices]
    t = uvs.astype(np.float64)[indices]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    valid = np.abs(det) > 1e-14
    inv = np.where(valid, 1.0 / np.where(valid, det, 1.0), 0.0)[:, None]
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv
    dpdv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv
    return dpdu, dpdv, valid


def vertex_tangents(positions, normals, uvs, indices) -> np.ndarray:
    """glTF tangents (N, 4): xyz = dP/du made orthogonal to N, w = handedness."""
    dpdu, dpdv, valid = triangle_uv_frames(positions, uvs, indices)
    # weight each triangle's direction by its area so slivers do not dominate
    p = positions.astype(np.float64)[indices]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    tu = dpdu / np.maximum(np.linalg.norm(dpdu, axis=1, keepdims=True), 1e-20) * area[:, None]
    tv = dpdv / np.maximum(np.linalg.norm(dpdv, axis=1, keepdims=True), 1e-20) * area[:, None]
    tu[~valid] = 0
    tv[~valid] = 0
    T = np.zeros_like(positions, dtype=np.float64)
    B = np.zeros_like(T)
    for k in range(3):
        np.add.at(T, indices[:, k], tu)
        np.add.at(B, indices[:, k], tv)
    n = normals.astype(np.float64)
    T = T - n * np.sum(n * T, axis=1, keepdims=True)
    length = np.linalg.norm(T, axis=1, keepdims=True)
    # fallback where u is degenerate: any vector orthogonal to n
    fallback = np.cross(n, np.where(np.abs(n[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]]))
    T = np.where(length > 1e-12, T / np.where(length > 0, length, 1), fallback)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    w = np.where(np.sum(np.cross(n, T) * B, axis=1) < 0.0, -1.0, 1.0)
    return np.concatenate([T, w[:, None]], axis=1).astype(np.float32)


# ---------------------------------------------------------------------- combining

def merge(meshes: list[Mesh]) -> Mesh:
    """Concatenate meshes (all must have the same optional attributes)."""
    meshes = [m for m in meshes if m.n_vertices]
    offs = np.cumsum([0] + [m.n_vertices for m in meshes[:-1]])
    out = Mesh(np.concatenate([m.positions for m in meshes]),
               np.concatenate([m.indices + o for m, o in zip(meshes, offs)]))
    for name in ("uvs", "normals", "tangents", "joints", "weights"):
        vals = [getattr(m, name) for m in meshes]
        if all(v is not None for v in vals):
            setattr(out, name, np.concatenate(vals))
    return out


def transformed(mesh: Mesh, matrix: np.ndarray) -> Mesh:
    """Apply a 4x4 affine transform (positions, normals, tangent xyz)."""
    m = np.asarray(matrix, dtype=np.float64)
    lin = m[:3, :3]
    out = Mesh(mesh.positions @ lin.T + m[:3, 3], mesh.indices.copy(), mesh.uvs)
    flip = np.linalg.det(lin) < 0
    if flip:
        out.indices = out.indices[:, ::-1].copy()
    if mesh.normals is not None:
        nrm = mesh.normals @ np.linalg.inv(lin)
        out.normals = (nrm / np.linalg.norm(nrm, axis=1, keepdims=True)).astype(np.float32)
    if mesh.tangents is not None:
        t = mesh.tangents[:, :3] @ lin.T
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        out.tangents = np.concatenate([t, mesh.tangents[:, 3:] * (-1 if flip else 1)], axis=1).astype(np.float32)
    out.joints, out.weights = mesh.joints, mesh.weights
    return out


def translation(x, y, z) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def rotation_y(angle_rad: float) -> np.ndarray:
    """Right-handed rotation about +Y (x' = x cos + z sin, z' = -x sin + z cos)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    m = np.eye(4)
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = c, s, -s, c
    return m


# ---------------------------------------------------------------------- primitives

def grid_indices(nu: int, nv: int, wrap_u: bool = False) -> np.ndarray:
    """Two triangles per cell of an (nv, nu) vertex grid, row-major; CCW when u right, v up."""
    cols = nu if wrap_u else nu - 1
    i, j = np.meshgrid(np.arange(cols), np.arange(nv - 1), indexing="xy")
    i, j = i.ravel(), j.ravel()
    a = j * nu + i
    b = j * nu + (i + 1) % nu
    c = (j + 1) * nu + (i + 1) % nu
    d = (j + 1) * nu + i
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def surface(points: np.ndarray, uvs: np.ndarray, flip: bool = False) -> Mesh:
    """A mesh from an (nv, nu, 3) grid of points and an (nv, nu, 2) grid of UVs."""
    nv, nu = points.shape[:2]
    idx = grid_indices(nu, nv)
    if flip:
        idx = idx[:, ::-1]
    return Mesh(points.reshape(-1, 3), idx, uvs.reshape(-1, 2))


def quad(p0, p1, p2, p3, uv_scale: float = 1.0) -> Mesh:
    """A planar quad p0-p1-p2-p3 (CCW seen from the front); UVs in metres / uv_scale:
    u along p0->p1, v along p0->p3."""
    p = np.array([p0, p1, p2, p3], dtype=np.float64)
    lu = np.linalg.norm(p[1] - p[0])
    lv = np.linalg.norm(p[3] - p[0])
    uv = np.array([[0, 0], [lu, 0], [lu, lv], [0, lv]]) / uv_scale
    return Mesh(p, [[0, 1, 2], [0, 2, 3]], uv)


def polygon_fan(points, uv_axes=((1, 0, 0), (0, 0, 1))) -> Mesh:
    """A convex (or star-shaped from point 0) planar polygon, fan-triangulated from
    point 0; UVs = projections on two axes (metres)."""
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    idx = [[0, k, k + 1] for k in range(1, n - 1)]
    ax = np.asarray(uv_axes, dtype=np.float64)
    return Mesh(p, idx, p @ ax.T)


def box(center, size, uv_scale: float = 1.0) -> Mesh:
    """Axis-aligned box, 24 vertices (flat faces), UVs in metres / uv_scale per face."""
    c = np.asarray(center, dtype=np.float64)
    h = np.asarray(size, dtype=np.float64) / 2
    faces = []
    # (normal axis, sign): build each face as a quad seen from outside
    for axis in range(3):
        for sign in (-1.0, 1.0):
            a1, a2 = [(axis + 1) % 3, (axis + 2) % 3]
            if sign < 0:
                a1, a2 = a2, a1
            corners = []
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                q = c.copy()
                q[axis] += sign * h[axis]
                q[a1] += du * h[a1]
                q[a2] += dv * h[a2]
                corners.append(q)
            faces.append(quad(*corners, uv_scale=uv_scale))
    return merge(faces)


def prism(outline_xz, y0: float, y1: float, caps: bool = True, uv_scale: float = 1.0) -> Mesh:
    """A vertical prism over a CCW (seen from +Y) polygon outline in the x-z plane.

    Side UVs: u = perimeter length (metres) / uv_scale, v = height / uv_scale, so a
    texture's u runs around and v runs along the prism (a pillar's grain is along v).
    """
    o = np.asarray(outline_xz, dtype=np.float64)
    n = len(o)
    sides = []
    perim = 0.0
    for k in range(n):
        a, b = o[k], o[(k + 1) % n]
        seg = np.linalg.norm(b - a)
        # outside is to the right of a->b when the outline is CCW seen from +Y in (x, z)?
        # (x, z) CCW seen from +Y is clockwise in the (x, z) plot; we build the quad so the
        # normal points away from the centroid and fix orientation below.
        q = quad([a[0], y0, a[1]], [b[0], y0, b[1]], [b[0], y1, b[1]], [a[0], y1, a[1]], uv_scale)
        q.uvs[:, 0] += perim / uv_scale
        perim += seg
        sides.append(q)
    m = merge(sides)
    parts = [m]
    if caps:
        top = polygon_fan([[x, y1, z] for x, z in o], uv_axes=((1, 0, 0), (0, 0, 1)))
        bot = polygon_fan([[x, y0, z] for x, z in o[::-1]], uv_axes=((1, 0, 0), (0, 0, 1)))
        top.uvs /= uv_scale
        bot.uvs /= uv_scale
        parts += [top, bot]
    return orient_outward(merge(parts), center=[o[:, 0].mean(), (y0 + y1) / 2, o[:, 1].mean()])


def orient_outward(mesh: Mesh, center) -> Mesh:
    """Flip triangles whose normal points towards `center` (for convex solids)."""
    p = mesh.positions.astype(np.float64)
    tri = p[mesh.indices]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = tri.mean(axis=1) - np.asarray(center, dtype=np.float64)
    bad = np.sum(fn * out, axis=1) < 0
    mesh.indices[bad] = mesh.indices[bad][:, ::-1]
    return mesh


def chamfered_square(side: float, chamfer: float, cx: float = 0.0, cz: float = 0.0) -> np.ndarray:
    """Octagonal outline of a square post of `side` with 45-degree chamfers of leg
    `chamfer` (the men-tori of Japanese posts), as (8, 2) x-z points."""
    h, c = side / 2, chamfer
    pts = [(h - c, -h), (h, -h + c), (h, h - c), (h - c, h), (-h + c, h), (-h, h - c), (-h, -h + c), (-h + c, -h)]
    return np.array(pts) + [cx, cz]


def tube(path: np.ndarray, radii, n_around: int = 12, caps: bool = True, uv_scale: float = 1.0,
         up=(0.0, 1.0, 0.0)) -> Mesh:
    """A tube along a polyline `path` (K, 3) with per-point radius (K,) or scalar.

    UVs: u around (0..circumference in metres), v along the path (metres), / uv_scale.
    Frames are propagated along the path (parallel transport) to avoid twisting.
    """
    path = np.asarray(path, dtype=np.float64)
    k = len(path)
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (k,))
    tang = np.gradient(path, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    ref = np.asarray(up, dtype=np.float64)
    if abs(np.dot(ref, tang[0])) > 0.9:
        ref = np.array([1.0, 0.0, 0.0])
    n0 = np.cross(tang[0], ref)
    n0 /= np.linalg.norm(n0)
    normals = [n0]
    for i in range(1, k):
        n = normals[-1] - tang[i] * np.dot(normals[-1], tang[i])
        n /= np.linalg.norm(n)
        normals.append(n)
    normals = np.array(normals)
    binorm = np.cross(tang, normals)
    ang = np.linspace(0, 2 * np.pi, n_around + 1)   # duplicate seam column for UVs
    ca, sa = np.cos(ang), np.sin(ang)
    pts = path[:, None, :] + r[:, None, None] * (ca[None, :, None] * normals[:, None, :]
                                                 + sa[None, :, None] * binorm[:, None, :])
    seglen = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    circ = 2 * np.pi * r.mean()
    uv = np.stack(np.broadcast_arrays(ang[None, :] / (2 * np.pi) * circ, seglen[:, None]), axis=-1) / uv_scale
    m = surface(pts, uv)
    # orientation: make normals point away from the axis
    p = m.positions.astype(np.float64)
    tri = p[m.indices]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    axis_pt = np.repeat(path, n_around + 1, axis=0)[m.indices[:, 0]]
    if np.mean(np.sum(fn * (tri[:, 0] - axis_pt), axis=1)) < 0:
        m.indices = m.indices[:, ::-1].copy()
    parts = [m]
    if caps:
        for end, sign in ((0, -1.0), (k - 1, 1.0)):
            ring = pts[end, :-1]
            cap = Mesh(np.vstack([path[end], ring]),
                       [[0, 1 + i, 1 + (i + 1) % n_around] for i in range(n_around)],
                       np.vstack([[0, 0], np.stack([ca[:-1], sa[:-1]], 1) * r[end]]) / uv_scale)
            fn = np.cross(cap.positions[2] - cap.positions[0], cap.positions[1] - cap.positions[0])
            if np.dot(np.cross(cap.positions[1] - cap.positions[0], cap.positions[2] - cap.positions[0]),
                      tang[end] * sign) < 0:
                cap.indices = cap.indices[:, ::-1].copy()
            parts.append(cap)
    return merge(parts)


def ellipsoid(center, radii, n_u: int = 24, n_v: int = 16, uv_scale: float | None = None) -> Mesh:
    """A UV ellipsoid; u = longitude (around +Y), v = latitude from the bottom.
    UVs in [0, 1] unless uv_scale is given (then metres of the equator / uv_scale)."""
    c = np.asarray(center, dtype=np.float64)
    a = np.asarray(radii, dtype=np.float64)
    lon = np.linspace(0, 2 * np.pi, n_u + 1)
    lat = np.linspace(-np.pi / 2, np.pi / 2, n_v + 1)
    LON, LAT = np.meshgrid(lon, lat)
    pts = np.stack([np.cos(LAT) * np.sin(LON) * a[0], np.sin(LAT) * a[1], np.cos(LAT) * np.cos(LON) * a[2]], -1) + c
    uv = np.stack([LON / (2 * np.pi), (LAT + np.pi / 2) / np.pi], -1)
    if uv_scale is not None:
        uv = uv * [2 * np.pi * a.mean() / uv_scale, np.pi * a.mean() / uv_scale]
    m = surface(pts, uv)
    return orient_outward(m, c)
