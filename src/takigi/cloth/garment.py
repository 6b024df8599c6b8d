"""The simulation mesh of the outer garment (maiginu) and its constraints.

A garment is a set of triangles whose vertices know their rest position in the fabric,
`fabric_uv_m` (metres in the fabric layout, u = weft, v = warp: docs/conventions.md;
TEXCOORD_0 = fabric_uv_m / LAYOUT_M, takigi.scene.performer), the bone region they hang
from, and the bind-pose (kamae) drape they start in. The triangles must lie on a grid
along the threads: every triangle has one edge along the warp (du = 0) and one along the
weft (dv = 0), the way a woven panel is cut. From that grid the constraints follow
(docs/cloth.md):

- stretch along the warp and along the weft: each grid edge, rest length = its fabric
  length (the threads barely stretch);
- shear: both diagonals of each grid cell, rest length = the fabric diagonal (woven
  cloth gives on the bias);
- bending: vertices two apart along a thread, rest length = their fabric distance (the
  "skip one" distance bend of position-based cloth, Mueller et al. 2007, section 4.2 of
  "Position based dynamics" names it as the simple alternative to the dihedral bend);
- seams: pairs of vertices of two panels sewn together, rest length 0, compliant (the
  procedural drape leaves the panels apart; a soft seam draws them together without
  fighting the threads);
- tethers (long range attachments, Kim, Chentanez and Mueller, "Long range attachments:
  a method to simulate inextensible clothing in computer games", SCA 2012): each free
  vertex may be no farther from its nearest pinned vertex than their distance through the
  fabric (the shortest path over the grid's edges and seams). One-sided, so they act only
  when the cloth hangs taut; they carry the garment's weight to the pins that a few
  Gauss-Seidel passes over 100 rows of warp cannot carry in one step.

The default garment is the bundle's maiginu (takigi.scene.performer: two body panels and
two double-width sleeves) cut finer, about 3.5-4 cm between threads of the grid, with its
sleeves sewn to the body panels along the armhole and the two back panels sewn up the
centre back, and pins at the collar, the chest cord and the waist.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from takigi.errors import InputError
from takigi.scene import performer as pf
from takigi.scene import skeleton as sk

THREAD_TOLERANCE_M = 1e-5   # an edge is along a thread when its other fabric coordinate changes by less

# vertex groups, as bits: which colliders act on a vertex (takigi.cloth.colliders)
BODY, SLEEVE_LEFT, SLEEVE_RIGHT = 1, 2, 4


@dataclass(frozen=True)
class Pin:
    """Vertices held rigidly to a bone: name (collar, chest, waist...), the bone (a joint
    name of the skeleton), and the vertex indices."""

    name: str
    bone: str
    vertices: np.ndarray


@dataclass
class Constraints:
    """Distance constraints, in solving order: pairs (K, 2) int32, rest lengths (K) m,
    kind (K) int8 indexing KINDS. Sorted by kind, then by the first vertex (a fixed order,
    so the solver is deterministic)."""

    pairs: np.ndarray
    rest: np.ndarray
    kind: np.ndarray

    KINDS = ("warp", "weft", "shear", "bend", "seam")

    def count(self, kind: str) -> int:
        return int(np.sum(self.kind == self.KINDS.index(kind)))


@dataclass
class Tethers:
    """vertex (N) int32, anchor (N) int32 (a pinned vertex), length (N) m: |x_vertex -
    x_anchor| <= length. Sorted by vertex."""

    vertex: np.ndarray
    anchor: np.ndarray
    length: np.ndarray


@dataclass
class Garment:
    """positions (V, 3) float64 m, the bind-pose drape (performer frame); faces (T, 3)
    int32; fabric_uv_m (V, 2) float64; group (V) uint8 bits (BODY / SLEEVE_*); skin_joints
    (V, 4) and skin_weights (V, 4): the bones each vertex hangs from (its region = the
    strongest, `region`), used to place the garment on a pose other than the bind pose;
    pins; constraints (built by `build_constraints`)."""

    positions: np.ndarray
    faces: np.ndarray
    fabric_uv_m: np.ndarray
    group: np.ndarray
    skin_joints: np.ndarray
    skin_weights: np.ndarray
    bone_names: tuple[str, ...]
    pins: list[Pin] = field(default_factory=list)
    constraints: Constraints | None = None
    tethers: Tethers | None = None
    source: str = "garment"

    @property
    def n_vertices(self) -> int:
        return len(self.positions)

    @property
    def region(self) -> np.ndarray:
        """Index into bone_names of the bone each vertex hangs from most."""
        return self.skin_joints[np.arange(self.n_vertices), np.argmax(self.skin_weights, axis=1)]

    @property
    def pinned(self) -> np.ndarray:
        out = np.zeros(self.n_vertices, bool)
        for p in self.pins:
            out[p.vertices] = True
        return out

    def add_pin(self, name: str, bone: str, vertices) -> None:
        """Hold `vertices` to `bone`; a bone the skeleton does not have is an InputError."""
        if bone not in self.bone_names:
            raise InputError(f"pin {name!r} names bone {bone!r}, which the skeleton does not have; "
                             f"use one of {', '.join(self.bone_names)}", path=self.source, entry=f"pins.{name}")
        v = np.unique(np.asarray(vertices, dtype=np.int64))
        if v.size == 0 or v[0] < 0 or v[-1] >= self.n_vertices:
            raise InputError(f"pin {name!r}: vertex indices must be in 0..{self.n_vertices - 1} and not empty",
                             path=self.source, entry=f"pins.{name}")
        self.pins.append(Pin(name, bone, v.astype(np.int32)))


# ---------------------------------------------------------------------- the thread grid

def thread_grid(faces: np.ndarray, fabric_uv_m: np.ndarray, source: str = "garment"):
    """The neighbours along the threads: up (V) = the next vertex along the warp (+v),
    right (V) = the next along the weft (+u), -1 where there is none. A triangle without
    one edge along each thread is an InputError (the UVs do not follow the threads)."""
    uv = np.asarray(fabric_uv_m, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    V = len(uv)
    up = np.full(V, -1, np.int64)
    right = np.full(V, -1, np.int64)
    for k, tri in enumerate(f):
        n_warp = n_weft = 0
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            d = uv[b] - uv[a]
            if abs(d[0]) < THREAD_TOLERANCE_M and abs(d[1]) > THREAD_TOLERANCE_M:
                n_warp += 1
                lo, hi = (a, b) if d[1] > 0 else (b, a)
                up[lo] = hi
            elif abs(d[1]) < THREAD_TOLERANCE_M and abs(d[0]) > THREAD_TOLERANCE_M:
                n_weft += 1
                lo, hi = (a, b) if d[0] > 0 else (b, a)
                right[lo] = hi
        if n_warp != 1 or n_weft != 1:
            raise InputError(f"triangle {k} (vertices {tri.tolist()}) has {n_warp} edges along the warp and "
                             f"{n_weft} along the weft in fabric_uv_m; a simulated garment needs UVs along the "
                             "threads (u = weft, v = warp), each triangle half of a grid cell",
                             path=source, entry="fabric_uv_m")
    return up, right


def build_constraints(garment: Garment, seams: np.ndarray | None = None) -> Constraints:
    """Warp, weft, shear, bend constraints from the thread grid, then the seams (pairs of
    vertices sewn together, rest length 0)."""
    up, right = thread_grid(garment.faces, garment.fabric_uv_m, garment.source)
    V = garment.n_vertices
    idx = np.arange(V)
    groups = []
    has = up >= 0
    groups.append(np.stack([idx[has], up[has]], 1))                                  # warp
    has = right >= 0
    groups.append(np.stack([idx[has], right[has]], 1))                               # weft
    r = right
    u = up
    ur = np.where(r >= 0, up[np.maximum(r, 0)], -1)
    cell = (r >= 0) & (u >= 0) & (ur >= 0)
    shear = np.concatenate([np.stack([idx[cell], ur[cell]], 1), np.stack([r[cell], u[cell]], 1)])
    groups.append(shear[np.lexsort((shear[:, 1], shear[:, 0]))])                     # shear
    uu = np.where(u >= 0, up[np.maximum(u, 0)], -1)
    rr = np.where(r >= 0, right[np.maximum(r, 0)], -1)
    bend = np.concatenate([np.stack([idx[uu >= 0], uu[uu >= 0]], 1), np.stack([idx[rr >= 0], rr[rr >= 0]], 1)])
    groups.append(bend[np.lexsort((bend[:, 1], bend[:, 0]))])                        # bend
    seams = np.zeros((0, 2), np.int64) if seams is None else np.asarray(seams, np.int64).reshape(-1, 2)
    groups.append(seams)
    pairs = np.concatenate(groups).astype(np.int32)
    kind = np.concatenate([np.full(len(g), k, np.int8) for k, g in enumerate(groups)])
    uv = garment.fabric_uv_m
    rest = np.linalg.norm(uv[pairs[:, 0]] - uv[pairs[:, 1]], axis=1)
    rest[kind == Constraints.KINDS.index("seam")] = 0.0
    return Constraints(pairs, rest, kind)


def build_tethers(garment: Garment) -> Tethers:
    """Each vertex reachable from a pin, to its nearest pinned vertex through the fabric
    (Dijkstra over the warp, weft and shear edges at their rest lengths; not across the
    seams, which are compliant)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    c = garment.constraints
    pinned = np.flatnonzero(garment.pinned)
    if c is None or pinned.size == 0:
        return Tethers(np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0))
    use = c.kind < Constraints.KINDS.index("bend")     # the threads and the bias, not the (soft) seams
    a, b = c.pairs[use, 0], c.pairs[use, 1]
    w = np.maximum(c.rest[use], 1e-9)      # a seam (rest 0) as a very short edge
    V = garment.n_vertices
    graph = coo_matrix((np.concatenate([w, w]), (np.concatenate([a, b]), np.concatenate([b, a]))), shape=(V, V)).tocsr()
    dist, _, src = dijkstra(graph, directed=False, indices=pinned, return_predecessors=True, min_only=True)
    free = np.flatnonzero(np.isfinite(dist) & ~garment.pinned)
    return Tethers(free.astype(np.int32), src[free].astype(np.int32), dist[free].astype(np.float64))


# ---------------------------------------------------------------------- the default maiginu

# (weft columns, warp rows) of a body panel: 3.75 cm x 3.5 cm; of a sleeve: 3.75 cm x 4.0 cm.
# 2,440 vertices. The earlier 13 x 100 and 25 x 64 (5,800 vertices, 2.5 cm) cost 2.5 times the
# step and, at the same 16 substeps, stretched more (a Gauss-Seidel sweep carries a correction
# over a thread of fewer edges in the same passes): docs/cloth.md, "The garment mesh".
BODY_GRID = (9, 60)
SLEEVE_GRID = (17, 40)
SEAM_DEPTH_M = 0.10       # the sleeve is sewn to the body this far down from the shoulder fold (front and back)
COLLAR_M = 0.075          # the collar pins: the fabric within this of the centre back seam, beside the neck
WAIST_M = 0.15            # the waist pins: the row over the obi, within this of the centre line


def _sleeve(side: float, n_s: int, n_t: int):
    """A sleeve as takigi.scene.performer._sleeve drapes it (the fold along the arm, the
    two sheets hanging from it), except that the sheets' side direction is kept continuous
    along the fold: where the fold runs steeply down the upper arm its horizontal
    direction is short and flips, which twists the procedural sleeve through itself (a
    knot the cloth cannot undo); here it turns smoothly instead."""
    name = "sleeve_left" if side > 0 else "sleeve_right"
    fold = pf._fold_line(side, n_s)
    r, q = pf.SLEEVE_RADIUS_M, np.pi * pf.SLEEVE_RADIUS_M / 2
    total = pf.PANELS[name][3]
    t = np.linspace(0.0, total, n_t)
    tau = t - total / 2
    a = np.gradient(fold, axis=0) * [1, 0, 1]
    # weight each horizontal direction by its length, so the short ones follow their neighbours
    for _ in range(6):
        a[1:-1] = 0.5 * a[1:-1] + 0.25 * (a[:-2] + a[2:])
    nf = np.stack([-a[:, 2], np.zeros(len(a)), a[:, 0]], 1) * side
    nf /= np.linalg.norm(nf, axis=1, keepdims=True)
    for k in range(1, len(nf)):
        if nf[k] @ nf[k - 1] < 0:
            nf[k] = -nf[k]
    Y = np.array([0.0, 1.0, 0.0])
    P = np.empty((n_t, n_s, 3))
    for j, tj in enumerate(tau):
        if abs(tj) <= q:
            phi = tj / r
            P[j] = fold - r * np.sin(phi) * nf + r * (np.cos(phi) - 1) * Y
        else:
            P[j] = fold - np.sign(tj) * r * nf - r * Y - (abs(tj) - q) * Y
    s_m = np.linspace(0.0, 2 * pf.FABRIC_WIDTH_M, n_s)
    UV = pf._uv(name, np.broadcast_to(s_m[None, :], (n_t, n_s)), np.broadcast_to(t[:, None], (n_t, n_s)))
    return pf._outward(pf.surface(P, UV), center=None, axis_line=fold)


def _panel_uv_m(mesh) -> np.ndarray:
    return mesh.uvs.astype(np.float64) * np.asarray(pf.LAYOUT_M)


def default_garment() -> Garment:
    """The bundle's maiginu as a simulation mesh (2,440 vertices), its seams, its pins (collar
    and chest to Spine2 and Spine1, waist to Hips, the sleeves' shoulder points to the upper arms)
    and its tethers."""
    ns, nt = BODY_GRID
    ms, mt = SLEEVE_GRID
    parts = [pf._body_panel(1.0, ns, nt), pf._body_panel(-1.0, ns, nt), _sleeve(1.0, ms, mt), _sleeve(-1.0, ms, mt)]
    offs = np.cumsum([0] + [p.n_vertices for p in parts])
    # the panels are built as float32 meshes; the grid in float64 again from their UVs
    positions = np.concatenate([p.positions.astype(np.float64) for p in parts])
    faces = np.concatenate([p.indices.astype(np.int64) + o for p, o in zip(parts, offs)]).astype(np.int32)
    uv = np.concatenate([_panel_uv_m(p) for p in parts])
    # each panel's fabric as the rectangle it is cut from: weft columns at the panel's
    # spacing, warp rows evenly spaced over the longest column's drape length (the
    # procedural drape shortens the outer columns of a body panel, which the cloth then
    # lets hang; no edge starts stretched)
    for p, o, name, (nu, nv) in zip(parts, offs, ("body_left", "body_right", "sleeve_left", "sleeve_right"),
                                     (BODY_GRID, BODY_GRID, SLEEVE_GRID, SLEEVE_GRID)):
        u0, v0, w, _, _ = pf.PANELS[name]
        g = uv[o:o + nu * nv].reshape(nv, nu, 2)
        length = float(np.max(g[-1, :, 1] - g[0, :, 1]))
        g[:, :, 0] = u0 + np.linspace(0.0, w, nu)[None, :]
        g[:, :, 1] = v0 + np.linspace(0.0, length, nv)[:, None]
    group = np.concatenate([np.full(parts[0].n_vertices + parts[1].n_vertices, BODY, np.uint8),
                            np.full(parts[2].n_vertices, SLEEVE_LEFT, np.uint8),
                            np.full(parts[3].n_vertices, SLEEVE_RIGHT, np.uint8)])
    torso = ["Hips", "Spine", "Spine1", "Spine2", "LeftShoulder", "RightShoulder", "LeftUpLeg", "RightUpLeg"]
    arm_l = ["Spine2", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand"]
    arm_r = [j.replace("Left", "Right") if j.startswith("Left") else j for j in arm_l]
    sj, sw = [], []
    for sl, only in ((slice(offs[0], offs[2]), torso), (slice(offs[2], offs[3]), arm_l),
                     (slice(offs[3], offs[4]), arm_r)):
        j, w = sk.skin_weights(positions[sl], only=only)
        sj.append(j.astype(np.int32))
        sw.append(w.astype(np.float64))
    g = Garment(positions, faces, uv, group, np.concatenate(sj), np.concatenate(sw), tuple(sk.JOINT_NAMES),
                source="default maiginu")
    g.constraints = build_constraints(g, _default_seams(positions, uv, offs))
    _default_pins(g, offs)
    g.tethers = build_tethers(g)
    return g


def _grid(offs, part: int, nu: int, nv: int) -> np.ndarray:
    """Vertex indices (nv, nu) of panel `part`."""
    return offs[part] + np.arange(nu * nv).reshape(nv, nu)


def _default_seams(positions: np.ndarray, uv: np.ndarray, offs) -> np.ndarray:
    ns, nt = BODY_GRID
    ms, mt = SLEEVE_GRID
    seams = []
    # centre back: column 0 of the left and right body panels, behind the shoulder apex
    gl, gr = _grid(offs, 0, ns, nt), _grid(offs, 1, ns, nt)
    apex = int(np.argmax(positions[gl[:, 0], 1]))
    for j in range(apex, nt):
        if j >= apex + 4 and np.linalg.norm(positions[gl[j, 0]] - positions[gr[j, 0]]) <= 0.045:   # below the neck
            seams.append((gl[j, 0], gr[j, 0]))
    # armholes: the sleeve's inner column (s = 0) within SEAM_DEPTH_M of its fold, to the
    # body panel's outer column, front to front and back to back, at matching distances
    # from the fold and from the shoulder (along the warp, in the fabric)
    for body, sleeve in ((0, 2), (1, 3)):
        edge = _grid(offs, body, ns, nt)[:, ns - 1]
        col = _grid(offs, sleeve, ms, mt)[:, 0]
        apex = int(np.argmax(positions[edge, 1]))
        fold = (mt - 1) // 2
        # the rows' spacing in the fabric (fabric_uv_m), so that a seam joins equal lengths of
        # the two edges: sewing 10 cm of sleeve to 12 cm of body stretches the sleeve's edge
        dv_body = abs(float(uv[edge[1], 1] - uv[edge[0], 1]))
        dv_sleeve = abs(float(uv[col[1], 1] - uv[col[0], 1]))
        front_body = positions[edge[max(apex - 5, 0)], 2] > positions[edge[min(apex + 5, nt - 1)], 2]
        front_sleeve_low = positions[col[max(fold - 5, 0)], 2] > positions[col[min(fold + 5, mt - 1)], 2]
        for k in range(1, int(SEAM_DEPTH_M / dv_sleeve) + 1):
            kb = int(round(k * dv_sleeve / dv_body))
            for sgn in (-1, 1):
                js = fold + sgn * k
                # the body row on the same side (front or back) as sleeve row js
                same = (sgn < 0) == front_sleeve_low
                jb = apex - kb if same == front_body else apex + kb
                if 0 <= js < mt and 0 <= jb < nt:
                    seams.append((edge[jb], col[js]))
    return np.array(seams, np.int64)


def _default_pins(g: Garment, offs) -> None:
    ns, nt = BODY_GRID
    P = g.positions
    collar, chest, waist = [], [], []
    for part in (0, 1):
        grid = _grid(offs, part, ns, nt)
        apex = int(np.argmax(P[grid[:, 0], 1]))
        # collar: the shoulder ridge next to the neck (the columns within COLLAR_M of the
        # centre back seam, 3 rows), in metres of fabric so a coarser grid pins the same cloth
        du = float(g.fabric_uv_m[grid[0, 1], 0] - g.fabric_uv_m[grid[0, 0], 0])
        n_collar = int(COLLAR_M / du + 1e-6) + 1
        n_waist = int(WAIST_M / du + 1e-6) + 1
        collar += grid[apex - 1:apex + 2, :n_collar].ravel().tolist()
        # chest cord (munahimo): the front edge at the breastbone
        front = grid[:apex, 0]
        chest += front[np.abs(P[front, 1] - 1.17) <= 0.03].tolist()
        # waist (over the obi): the row nearest 0.95 m, front and back, the columns within WAIST_M
        for rows in (np.arange(apex), np.arange(apex, nt)):
            j = rows[int(np.argmin(np.abs(P[grid[rows, 0], 1] - 0.95)))]
            waist += grid[j, :n_waist].tolist()
    g.add_pin("collar", "Spine2", collar)
    g.add_pin("chest", "Spine1", chest)
    g.add_pin("waist", "Hips", waist)
    # the sleeves' tops at the shoulder point, where the sleeve is sewn to the body, on the upper arm
    ms, mt = SLEEVE_GRID
    fold = (mt - 1) // 2
    for part, bone in ((2, "LeftArm"), (3, "RightArm")):
        g.add_pin(f"shoulder_{bone[:-3].lower()}", bone, _grid(offs, part, ms, mt)[fold - 1:fold + 2, :2].ravel())
