"""The cloth step: XPBD distance constraints in small substeps, pins, capsules, floor.

Extended position-based dynamics, Macklin, Mueller and Chentanez, "XPBD: position-based
simulation of compliant constrained dynamics", MIG 2016, with one constraint iteration
per substep and the Lagrange multipliers reset every substep, as in Macklin, Storey, Lu,
Terdiman, Chentanez, Jeschke and Mueller, "Small steps in physics simulation", SCA 2019
(their Algorithm 1). For one substep of length h:

    v <- v (1 - c_drag h) + h g                  (explicit gravity, linear air drag)
    p <- x + h v                                 (prediction; pinned: p = the pin's target)
    for each distance constraint C = |p_i - p_j| - L, in a fixed order (Gauss-Seidel):
        dlambda = -(C + gamma grad C . (p - x)) / ((1 + gamma)(w_i + w_j) + alpha / h^2)
                                                     (XPBD eqs. 18 and 26 with lambda = 0,
                                                      gamma = alpha beta / h: Rayleigh damping)
        p_i += w_i dlambda n;  p_j -= w_j dlambda n, n = (p_i - p_j) / |p_i - p_j|
    (or, with Settings.threads = 'lines', each warp and weft thread as one tridiagonal
    system: _lines)
    for each tether (vertex i, pinned anchor j, length L), in order: if |p_i - p_j| > L,
        p_i <- p_j + L (p_i - p_j) / |p_i - p_j|   (long range attachments, Kim et al. 2012)
    for each vertex: out of every capsule acting on it (to radius + margin; again, up to three
    passes, while a pass moved it), above the floor
    v <- (p - x) / h;  x <- p;  v <- (1 - friction) v where a capsule or the floor touched
    (contact friction, as the velocity pass of Mueller et al. 2007, "Position based
    dynamics", section 3.5, damps colliding vertices; without it a vertex resting on a
    capsule keeps the push-out of every substep as velocity and the garment never rests)

w = 1 / mass (0 for a pinned vertex); alpha the constraint's compliance (m/N; 0 = rigid).
The pins' targets and the capsules move linearly across the substeps of a step, from their
pose at the start of the step to their pose at its end, so at the end of each step a pinned
vertex is exactly on its bone. Everything is float64, in one fixed order and without
randomness: the same inputs give the same bits, and the TypeScript port
(viewer/src/cloth/solver.ts) does the same operations in the same order. (The numba kernel
runs the constraints in `schedule`'s order, which differs from the fixed order only between
constraints that share no vertex, so it gives the fixed order's bits.)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numba
import numpy as np

from takigi.cloth.garment import Constraints, Garment
from takigi.errors import InputError

MIN_DT, MAX_DT = 1.0 / 1000.0, 1.0 / 30.0
MAX_SUBSTEPS = 64
COLLISION_PASSES = 3   # passes over the capsules a substep, for a vertex that the previous pass moved


@dataclass(frozen=True)
class Settings:
    """dt: the fixed step (s), substeps per step; compliances (m/N) per constraint kind;
    drag (1/s); damping: beta (s), the compliant constraints' stiffness-proportional
    damping (a spring of stiffness 1/alpha gets the damping beta / alpha); density: the
    fabric's mass per area (kg/m^2, a heavy brocade); margin:
    the distance kept outside a capsule (m); friction: the fraction of a touching vertex's
    velocity taken away each substep; floor_y (m); gravity (m/s^2); soft_every: shear and
    bend solved every n-th substep; cull_slack (m): how far a vertex may move in a step
    before the capsules culled for it at the step's start are tested again (0: no culling;
    the result is the same either way, see _step); order: 'grid' (each kind in the grid's
    order) or 'outward' (each kind swept from the pins, colour_order); seams_first: the seams
    solved before the threads, so the stiff threads have the last word in each sweep
    (measured: the kata's worst edge 6.73 -> 5.28 % with the seam at 0.01; docs/cloth.md,
    'Seams first'). Bending at 0.1 m/N, not 5: softer, the sleeves crumpled at the grid's
    scale and the weft tangents missed dP/du (cos < 0.99) at 19 % of the triangle corners,
    2.8 % at 0.1 (docs/cloth.md, 'BTF frames'). sor: the over-relaxation factor omega of the
    thread (warp, weft) constraints in the Gauss-Seidel sweep, 0 < omega < 2 (1: plain
    XPBD; docs/cloth.md, 'Over-relaxing the threads'). threads: 'edges' (each warp and weft
    constraint in the Gauss-Seidel sweep) or 'lines' (each warp thread, then each weft thread,
    solved as one linearised XPBD system, tridiagonal along the thread: thread_lines, _lines;
    docs/cloth.md, 'The threads as lines')."""

    dt: float = 1.0 / 60.0
    substeps: int = 16
    compliance: dict = field(default_factory=lambda: {"warp": 1e-8, "weft": 2e-8, "shear": 0.5, "bend": 0.1,
                                                      "seam": 0.01})
    drag: float = 1.0
    damping: float = 0.01
    density: float = 0.28
    margin: float = 0.011     # no grid edge (<= 5.5 cm) can pass through the 3 cm hand capsule with both
                              # ends outside: 2 r m + m^2 >= L^2 / 4 (docs/cloth.md, 'The margin')
    friction: float = 0.1
    floor_y: float = 0.0
    gravity: tuple = (0.0, -9.81, 0.0)
    soft_every: int = 1
    cull_slack: float = 0.03
    order: str = "grid"
    seams_first: bool = True
    sor: float = 1.0
    threads: str = "edges"

    def check(self) -> None:
        if not (MIN_DT <= self.dt <= MAX_DT):
            raise InputError(f"time step {self.dt!r} s is out of range; use {MIN_DT:g} to {MAX_DT:.6g} s "
                             "(1000 to 30 steps a second)", entry="dt")
        if not (isinstance(self.substeps, (int, np.integer)) and 1 <= self.substeps <= MAX_SUBSTEPS):
            raise InputError(f"substeps {self.substeps!r} must be an integer from 1 to {MAX_SUBSTEPS}",
                             entry="substeps")
        if not (isinstance(self.soft_every, (int, np.integer)) and 1 <= self.soft_every <= self.substeps
                and self.substeps % self.soft_every == 0):
            raise InputError(f"soft_every {self.soft_every!r} must divide the substeps ({self.substeps})",
                             entry="soft_every")
        for k in Constraints.KINDS:
            a = self.compliance.get(k)
            if a is None or not (np.isfinite(a) and a >= 0):
                raise InputError(f"compliance of {k!r} is {a!r}; give a finite value >= 0 (m/N)", entry="compliance")
        if not (np.isfinite(self.sor) and 0.0 < self.sor < 2.0):
            raise InputError(f"sor {self.sor!r} must be in (0, 2)", entry="sor")
        if self.threads not in ("edges", "lines"):
            raise InputError(f"threads {self.threads!r} must be 'edges' or 'lines'", entry="threads")
        if self.threads == "lines" and self.sor != 1.0:
            raise InputError(f"sor {self.sor!r} over-relaxes the edge sweep; the thread lines are solved "
                             "directly: use sor 1 with threads 'lines'", entry="sor")
        if self.order not in ("grid", "outward"):
            raise InputError(f"order {self.order!r} must be 'grid' or 'outward'", entry="order")
        if not (0.0 <= self.friction <= 1.0):
            raise InputError(f"friction {self.friction!r} must be from 0 to 1", entry="friction")
        for name in ("drag", "damping", "density", "margin", "cull_slack"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val >= 0) or (name == "density" and val == 0):
                raise InputError(f"{name} {val!r} must be a finite value > 0" if name == "density"
                                 else f"{name} {val!r} must be finite and >= 0", entry=name)


# The kinds the step solves in colour order: none by default. Colouring the soft kinds
# (shear, bend) was measured in one interleaved run at 3 % less step time but 0.26 points
# more p99 thread stretch (4.70 -> 4.96 %) on the scripted motion; colouring the threads
# too, 4.9 -> 6.0 % (docs/cloth.md, "Order and cost").
COLOURED: tuple = ()


def colour_order(pairs: np.ndarray, kind: np.ndarray, coloured=COLOURED, outward: np.ndarray | None = None,
                 seams_first: bool = False) -> np.ndarray:
    """The order the step solves the constraints in: by kind (warp, weft, shear, bend,
    seam), then, for the `coloured` kinds, by colour, then as given (by first vertex, the
    grid's order). A Gauss-Seidel sweep in the grid's order carries a correction down a
    whole thread in one pass, where a red-black order carries it one edge a pass, which is
    why the threads are not worth colouring (COLOURED). Colours are greedy within a kind: a constraint
    gets the lowest colour that no earlier constraint on either of its vertices has, so the
    constraints of one colour share no vertex. Gauss-Seidel in this order is still
    Gauss-Seidel (each constraint sees its predecessors' corrections), but consecutive
    constraints no longer wait on each other's writes to a shared vertex, which lets the
    CPU overlap their square roots and divisions (the colouring of parallel PBD solvers,
    e.g. Fratarcangeli and Pellacini 2015, used here for instruction-level parallelism).
    outward (V), a distance of each vertex from the pins (through the fabric): within a kind,
    the constraints in the order of their nearer vertex's distance (pins outward: a sweep then
    corrects an edge after the edge between it and the pin, as a chain hung from its top is
    solved top down in one pass) instead of the grid's order; ties in the grid's order.
    seams_first: the seams before the threads (seam, warp, weft, shear, bend) instead of last,
    so that the stiff threads, not the soft seams, have the last word in each substep's sweep.
    Returns the permutation (K) of the constraints."""
    pairs = np.asarray(pairs)
    kind = np.asarray(kind)
    colour = np.zeros(len(pairs), np.int64)
    used: dict = {}
    which = {Constraints.KINDS.index(k) for k in coloured}
    for k in range(len(pairs)):
        i, j, t = int(pairs[k, 0]), int(pairs[k, 1]), int(kind[k])
        if t not in which:
            continue
        taken = used.get((t, i), 0) | used.get((t, j), 0)
        c = 0
        while taken >> c & 1:
            c += 1
        colour[k] = c
        used[(t, i)] = used.get((t, i), 0) | (1 << c)
        used[(t, j)] = used.get((t, j), 0) | (1 << c)
    rank = kind.astype(np.int64)
    if seams_first:
        seam = Constraints.KINDS.index("seam")
        rank = np.where(kind == seam, -1, rank)
    if outward is None:
        return np.lexsort((np.arange(len(pairs)), colour, rank))
    near = np.minimum(outward[pairs[:, 0]], outward[pairs[:, 1]])
    return np.lexsort((np.arange(len(pairs)), near, colour, rank))


def pin_distance(garment: Garment) -> np.ndarray:
    """Each vertex's distance through the fabric from its nearest pinned vertex (its tether's
    length; 0 pinned; inf where no pin reaches it), for the 'outward' order."""
    d = np.full(garment.n_vertices, np.inf)
    d[garment.pinned] = 0.0
    t = garment.tethers
    if t is not None:
        d[t.vertex] = t.length
    return d


def vertex_masses(garment: Garment, density: float) -> np.ndarray:
    """A third of each adjacent triangle's fabric area times the density (kg)."""
    uv = garment.fabric_uv_m
    f = garment.faces
    e1, e2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    m = np.zeros(garment.n_vertices)
    for k in range(3):
        np.add.at(m, f[:, k], area * density / 3.0)
    return m


# the index of a 32-bit word's one set bit: its product with the de Bruijn sequence 0x077CB531,
# bits 27-31 (Leiserson, Prokop and Randall 1998, "Using de Bruijn sequences to index a 1 in a
# computer word"); the product stays below 2^59, so int64 arithmetic holds it without overflow
_DE_BRUIJN = 0x077CB531
_LOW_BIT = np.zeros(32, np.int64)
for _b in range(32):
    _LOW_BIT[((1 << _b) * _DE_BRUIJN & 0xFFFFFFFF) >> 27] = _b
del _b

# constraints a block of the schedule (schedule): one sweep measured 9.4-9.7 ns a constraint with
# blocks of 64 to 4096, 13.3 at 16 (docs/cloth.md, 'The same sweep, cheaper')
SCHEDULE_BLOCK = 256


@numba.njit(cache=True)
def _block_levels(pairs, n_vertices, block):   # pragma: no cover - compiled
    """Each constraint's level within its block of `block` consecutive constraints: one more
    than the highest level of an earlier constraint of the block on either of its vertices."""
    K = pairs.shape[0]
    lev = np.zeros(K, np.int64)
    last = np.zeros(n_vertices, np.int64)
    stamp = np.full(n_vertices, -1, np.int64)
    for k in range(K):
        b = k // block
        i = pairs[k, 0]
        j = pairs[k, 1]
        li = last[i] if stamp[i] == b else -1
        lj = last[j] if stamp[j] == b else -1
        lv = max(li, lj) + 1
        lev[k] = lv
        last[i] = lv
        last[j] = lv
        stamp[i] = b
        stamp[j] = b
    return lev


def schedule(pairs: np.ndarray, n_vertices: int, bounds=(), block: int = SCHEDULE_BLOCK) -> np.ndarray:
    """The order the kernel runs the constraints (K, 2) of the solver's order in: the same
    Gauss-Seidel sweep, reordered only where two constraints share no vertex. Within each
    block of `block` consecutive constraints they go by level (_block_levels), ties in the
    sweep's order; blocks, and the runs between `bounds` (the soft range's ends), keep their
    order. Two constraints on the same vertices keep their order (within a block the later
    one has the higher level), and two on disjoint vertices commute exactly (each reads and
    writes only its two vertices' p, and x and w, which the pass does not write), so the
    positions are the same bits as the sweep's. What changes is that consecutive constraints
    no longer wait on each other's writes (in the grid's order a thread's next edge needs its
    predecessor's corrected vertex), so the CPU overlaps their square roots and divisions:
    16.3 -> 9.5 ns a constraint (docs/cloth.md, 'Order and cost'). Returns the permutation (K)."""
    pairs = np.ascontiguousarray(pairs, np.int64)
    K = len(pairs)
    cuts = [0] + sorted(int(b) for b in bounds if 0 < b < K) + [K]
    out = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        if hi <= lo:
            continue
        lev = _block_levels(pairs[lo:hi], n_vertices, block)
        idx = np.arange(hi - lo)
        out.append(lo + np.lexsort((idx, lev, idx // block)))
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def thread_lines(pairs: np.ndarray, kind: np.ndarray, pinned: np.ndarray,
                 kinds=("warp", "weft")) -> tuple[np.ndarray, np.ndarray]:
    """The threads as chains of constraints, for the line solve (Settings.threads = 'lines').
    pairs (K, 2) and kind (K) in the solver's order, pinned (V) bool. The constraints of
    `kinds` (a warp edge (i, up[i]), a weft edge (i, right[i])) form threads: chains whose next
    constraint starts at the vertex where the previous one ends. Each thread is cut at its
    pinned vertices (whose w = 0 decouples the two sides exactly); a piece with a pinned vertex
    at both ends stays in the edge sweep, because there J W J^T is singular where the piece
    lies straight (its length is fixed by the pins whatever its free vertices do), so the
    linearised solve of a piece stretched or compressed between its pins throws its vertices
    sideways; every other piece is a line. Lines go kind by kind, within a kind in the order of
    their first constraint. Returns start (L + 1) and the constraint indices (E), line l being
    the constraints k[start[l]:start[l + 1]] in the chain's order. The lines of one kind share
    no free vertex (on the thread grid each vertex has one warp and one weft neighbour each
    way), so they can be solved in any order with the same result."""
    pairs = np.asarray(pairs, np.int64)
    kind = np.asarray(kind)
    starts, ks = [0], []
    for name in kinds:
        sel = np.flatnonzero(kind == Constraints.KINDS.index(name))
        after = {}                       # vertex -> the constraint of this kind that starts there
        ends = set()
        for k in sel:
            a, b = int(pairs[k, 0]), int(pairs[k, 1])
            if a in after:
                raise InputError(f"vertex {a} starts two {name} constraints; a thread line needs the "
                                 "thread grid's one neighbour a side", entry="threads")
            after[a] = int(k)
            ends.add(b)
        seen = np.zeros(len(kind), bool)
        for k in sel:
            if seen[k] or int(pairs[k, 0]) in ends:
                continue
            piece = []
            while k is not None and not seen[k]:
                seen[k] = True
                piece.append(int(k))
                b = int(pairs[k, 1])
                k = after.get(b)
                if pinned[b] or k is None:
                    if piece and not (pinned[int(pairs[piece[0], 0])] and pinned[b]):
                        ks.extend(piece)
                        starts.append(len(ks))
                    piece = []
        if not seen[sel].all():
            raise InputError(f"the {name} constraints close a loop; a thread line needs open threads",
                             entry="threads")
    return np.array(starts, np.int64), np.array(ks, np.int64)


@numba.njit(cache=True)
def _pack_lines(pairs, rest, w, gam, inv_den, line_start, line_k):   # pragma: no cover - compiled
    """The thread lines' constraints packed for _lines, fixed over a step: the vertex rows'
    offsets, and rest length, gamma, inverse denominator, (1 + gamma) w_i and (1 + gamma) w_j
    times it; and _lines' scratch, 8 rows as long as the longest line."""
    E = line_k.shape[0]
    lij = np.empty((E, 2), np.uint32)
    ldat = np.empty((E, 5))
    for e in range(E):
        k = line_k[e]
        lij[e, 0] = 8 * pairs[k, 0]
        lij[e, 1] = 8 * pairs[k, 1]
        ldat[e, 0] = rest[k]
        ldat[e, 1] = gam[k]
        ldat[e, 2] = inv_den[k]
        ldat[e, 3] = (1.0 + gam[k]) * w[pairs[k, 0]] * inv_den[k]
        ldat[e, 4] = (1.0 + gam[k]) * w[pairs[k, 1]] * inv_den[k]
    longest = 1
    for l in range(line_start.shape[0] - 1):
        longest = max(longest, line_start[l + 1] - line_start[l])
    return lij, ldat, np.empty((8, longest))


@numba.njit(cache=True, inline="always")
def _eliminate(m, up, e, ldat, cc, rhs, cp, dp):   # pragma: no cover - compiled
    """The Thomas algorithm's forward elimination of row m of a thread line (_lines): row m
    is lo_m dlambda_m-1 + dlambda_m + up_m dlambda_m+1 = rhs_m, lo_m = -(1 + gamma) w_i
    (n_m-1 . n_m) / den_m; it leaves dlambda_m + cp_m dlambda_m+1 = dp_m."""
    if m == 0:
        cp[m] = up
        dp[m] = rhs[m]
    else:
        lo = -(ldat[e, 3] * cc[m - 1])
        r = 1.0 / (1.0 - lo * cp[m - 1])
        cp[m] = up * r
        dp[m] = (rhs[m] - lo * dp[m - 1]) * r


@numba.njit(cache=True)
def _lines(q, line_start, lij, ldat, scratch):   # pragma: no cover - compiled
    """Each thread line of _step solved as one linearised XPBD system on the vertex rows q
    (flat, as _sweep). For a chain of distance constraints m = 0 .. M-1 between vertices
    v_m, v_m+1 (J bidiagonal: row m is +n_m at v_m, -n_m at v_m+1, n_m the unit edge
    direction), XPBD's eq. 26 with the multipliers at 0 is
        ((1 + gamma) J W J^T + alpha / h^2) dlambda = -C - gamma J (p - x),
    tridiagonal: diagonal (1 + gamma_m)(w_m + w_m+1) + alpha_m / h^2 (the sweep's
    denominator), off-diagonals -(1 + gamma_m) w_m (n_m-1 . n_m) and -(1 + gamma_m) w_m+1
    (n_m . n_m+1). Each row is scaled by its inverse denominator (unit diagonal, right-hand
    side the sweep's dlambda) and solved by the Thomas algorithm (forward elimination, back
    substitution); then p_v += w_v (dlambda_m n_m - dlambda_m-1 n_m-1). A line of one edge
    is the sweep's correction. The same linearised projection as Goldenthal et al. 2007
    ("Efficient simulation of inextensible cloth", fast projection) takes, per thread, one
    step of it a substep. lij: the rows' offsets (E, 2); ldat (E, 5): rest length, gamma,
    inverse denominator, (1 + gamma) w_i and (1 + gamma) w_j times it; scratch (8, the longest
    line's edges)."""
    ex = scratch[0]
    ey = scratch[1]
    ez = scratch[2]
    il = scratch[3]
    cc = scratch[4]
    rhs = scratch[5]
    cp = scratch[6]
    dp = scratch[7]
    for l in range(line_start.shape[0] - 1):
        e0 = line_start[l]
        M = line_start[l + 1] - e0
        # the edges at the linearisation point: direction, inverse length, the sweep's dlambda
        for m in range(M):
            e = e0 + m
            i = lij[e, 0]
            j = lij[e, 1]
            pix = q[i]
            piy = q[i + 1]
            piz = q[i + 2]
            pjx = q[j]
            pjy = q[j + 1]
            pjz = q[j + 2]
            dx = pix - pjx
            dy = piy - pjy
            dz = piz - pjz
            ex[m] = dx
            ey[m] = dy
            ez[m] = dz
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            if length < 1e-12:
                il[m] = 0.0
                rhs[m] = 0.0
            else:
                inv_len = 1.0 / length
                il[m] = inv_len
                rate = (dx * ((pix - q[i + 3]) - (pjx - q[j + 3])) + dy * ((piy - q[i + 4]) - (pjy - q[j + 4]))
                        + dz * ((piz - q[i + 5]) - (pjz - q[j + 5]))) * inv_len
                rhs[m] = -((length - ldat[e, 0]) + ldat[e, 1] * rate) * ldat[e, 2]
            if m > 0:
                cc[m - 1] = (ex[m - 1] * dx + ey[m - 1] * dy + ez[m - 1] * dz) * il[m - 1] * il[m]
                # row m - 1's forward elimination, now that its coupling to row m is known
                _eliminate(m - 1, -(ldat[e - 1, 4] * cc[m - 1]), e - 1, ldat, cc, rhs, cp, dp)
        _eliminate(M - 1, 0.0, e0 + M - 1, ldat, cc, rhs, cp, dp)
        # back substitution, each edge's correction applied as the sweep applies one
        lam = 0.0
        for m in range(M - 1, -1, -1):
            e = e0 + m
            lam = dp[m] - cp[m] * lam
            f = lam * il[m]
            i = lij[e, 0]
            j = lij[e, 1]
            wi = q[i + 6]
            wj = q[j + 6]
            q[i] = q[i] + wi * f * ex[m]
            q[i + 1] = q[i + 1] + wi * f * ey[m]
            q[i + 2] = q[i + 2] + wi * f * ez[m]
            q[j] = q[j] - wj * f * ex[m]
            q[j + 1] = q[j + 1] - wj * f * ey[m]
            q[j + 2] = q[j + 2] - wj * f * ez[m]


@numba.njit(cache=True, inline="always")
def _predict(q, v, w, i, h, gx, gy, gz, damp):   # pragma: no cover - compiled
    """A substep's prediction of vertex i (q's row: p, x, w): drag and gravity on its
    velocity if it is free, v <- v (1 - c_drag h) + h g (explicit Euler of dv/dt = g - c_drag v,
    so gravity's impulse does not depend on the drag, nor does the cloth's rest shape), then
    p = x + h v (Verlet in velocity form, XPBD Algorithm 1)."""
    if w[i] > 0.0:
        v[i, 0] = v[i, 0] * damp + h * gx
        v[i, 1] = v[i, 1] * damp + h * gy
        v[i, 2] = v[i, 2] * damp + h * gz
    q[i, 0] = q[i, 3] + h * v[i, 0]
    q[i, 1] = q[i, 4] + h * v[i, 1]
    q[i, 2] = q[i, 5] + h * v[i, 2]


@numba.njit(cache=True)
def _sweep(q, cij, cdat, k0, k1):   # pragma: no cover - compiled
    """The packed constraints k0 .. k1 of _step on the vertex rows q (flat, 8 a vertex: p, x,
    w, unused; cij: the rows' offsets): XPBD eqs. 18 and 26, one Gauss-Seidel sweep."""
    for k in range(k0, k1):
        i = cij[k, 0]
        j = cij[k, 1]
        pix = q[i]
        piy = q[i + 1]
        piz = q[i + 2]
        pjx = q[j]
        pjy = q[j + 1]
        pjz = q[j + 2]
        dx = pix - pjx
        dy = piy - pjy
        dz = piz - pjz
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        if length < 1e-12:
            continue
        inv_len = 1.0 / length
        # XPBD damping (Macklin et al. 2016, eq. 26): gamma = alpha beta / h, times the
        # constraint's rate over the substep, grad C . (p - x)
        rate = (dx * ((pix - q[i + 3]) - (pjx - q[j + 3])) + dy * ((piy - q[i + 4]) - (pjy - q[j + 4]))
                + dz * ((piz - q[i + 5]) - (pjz - q[j + 5]))) * inv_len
        dl = -((length - cdat[k, 0]) + cdat[k, 1] * rate) * cdat[k, 2]
        f = dl * inv_len
        wi = q[i + 6]
        wj = q[j + 6]
        q[i] = pix + wi * f * dx
        q[i + 1] = piy + wi * f * dy
        q[i + 2] = piz + wi * f * dz
        q[j] = pjx - wj * f * dx
        q[j + 1] = pjy - wj * f * dy
        q[j + 2] = pjz - wj * f * dz


@numba.njit(cache=True)
def _step(x, v, w, pairs, rest, alpha, sched, soft0, soft1, soft_every, thr0, thr1, sor, line_start, line_k, in_line,
          tv, ta, tl, group,
          caps0, caps1, cap_mask, pin_idx, pin0, pin1,
          gx, gy, gz, drag, beta, floor_y, margin, friction, h, n_sub, slack):   # pragma: no cover - compiled
    V = x.shape[0]
    K = pairs.shape[0]
    C = caps0.shape[0]
    P = pin_idx.shape[0]
    damp = 1.0 - drag * h
    inv_h = 1.0 / h
    keep = 1.0 - friction
    caps = np.empty((C, 7))
    cd = np.empty((C, 13))
    # per constraint, fixed over the step: the damping gamma = alpha beta / h and the inverse
    # of the XPBD denominator (1 + gamma)(w_i + w_j) + alpha / h^2 (0: both ends pinned, skip)
    gam = np.empty(K)
    inv_den = np.empty(K)
    # the soft constraints soft0 .. soft1 are solved every n = soft_every-th substep. Their
    # correction becomes velocity over one substep (v = (p - x) / h), so for the impulse of
    # n substeps their compliance term is alpha / (n h^2), not alpha / (n h)^2 (which made
    # them n times stiffer), and the damping, whose rate is one substep's, keeps
    # gamma = alpha beta / h (docs/cloth.md, 'Order and cost'); n = 1 is plain XPBD
    ih2 = inv_h * inv_h
    ih2s = ih2 / soft_every
    for k in range(K):
        gam[k] = alpha[k] * beta * inv_h
        wsum = w[pairs[k, 0]] + w[pairs[k, 1]]
        if wsum == 0.0:
            inv_den[k] = 0.0
        else:
            inv_den[k] = 1.0 / ((1.0 + gam[k]) * wsum + alpha[k] * (ih2s if soft0 <= k < soft1 else ih2))
            # successive over-relaxation of the threads thr0 .. thr1: dlambda times omega, so the
            # position correction and the multiplier alike (Macklin et al. 2014, "Unified
            # particle physics for real-time applications", sec. 4.2, SOR for PBD)
            if thr0 <= k < thr1:
                inv_den[k] *= sor
    # the constraints in the schedule's order (schedule: the same sweep, the same bits), those
    # with both ends pinned left out (the sweep skips them), packed for the pass: vertex
    # rows' offsets in q (unsigned: no negative-index wrap), rest length, gamma, inverse denominator
    # with thread lines (line_k not empty) their constraints (in_line) are left out of the
    # sweep: _lines solves them after the sweep of the constraints before thr1 (the threads'
    # end), so after the thread pieces pinned at both ends (thread_lines), which stay in it
    lines_on = line_k.shape[0] > 0
    cij = np.empty((K, 2), np.uint32)
    cdat = np.empty((K, 3))
    n = 0
    s0 = 0
    s1 = 0
    t1 = 0
    for kk in range(K):
        if kk == soft0:
            s0 = n
        if kk == soft1:
            s1 = n
        if kk == thr1:
            t1 = n
        k = sched[kk]
        if inv_den[k] == 0.0 or in_line[k]:
            continue
        cij[n, 0] = 8 * pairs[k, 0]
        cij[n, 1] = 8 * pairs[k, 1]
        cdat[n, 0] = rest[k]
        cdat[n, 1] = gam[k]
        cdat[n, 2] = inv_den[k]
        n += 1
    if soft1 >= K:
        s1 = n
    if soft0 >= K:
        s0 = n
    if thr1 >= K:
        t1 = n
    lij, ldat, lscratch = _pack_lines(pairs, rest, w, gam, inv_den, line_start, line_k)
    # the vertices, one 64-byte row each for the constraint pass: p (3), x (3), w, unused
    q = np.zeros((V, 8))
    qf = q.reshape(V * 8)
    for i in range(V):
        q[i, 3] = x[i, 0]
        q[i, 4] = x[i, 1]
        q[i, 5] = x[i, 2]
        q[i, 6] = w[i]
    # capsule candidates for the step (a bit per capsule, C <= 62): capsule c can touch vertex i
    # during the step only if i starts within `slack` of the sphere that bounds the capsule
    # over the whole step (the capsule moves linearly from caps0 to caps1: its bounding
    # sphere's centre moves linearly and its radius is at most the larger of the two ends');
    # a vertex that has moved more than `slack` from its start (x, which the step leaves as
    # it is until its end) is tested against all capsules of its group, so the culling never
    # misses a contact
    full = np.zeros(V, np.int64)
    cand = np.zeros(V, np.int64)
    cull = C <= 62 and slack > 0.0
    for c in range(C if cull else 0):
        bit = np.int64(1) << np.int64(c)
        ex0 = caps0[c, 3] - caps0[c, 0]
        ey0 = caps0[c, 4] - caps0[c, 1]
        ez0 = caps0[c, 5] - caps0[c, 2]
        ex1 = caps1[c, 3] - caps1[c, 0]
        ey1 = caps1[c, 4] - caps1[c, 1]
        ez1 = caps1[c, 5] - caps1[c, 2]
        r0 = 0.5 * np.sqrt(ex0 * ex0 + ey0 * ey0 + ez0 * ez0) + caps0[c, 6]
        r1 = 0.5 * np.sqrt(ex1 * ex1 + ey1 * ey1 + ez1 * ez1) + caps1[c, 6]
        c0x = caps0[c, 0] + 0.5 * ex0
        c0y = caps0[c, 1] + 0.5 * ey0
        c0z = caps0[c, 2] + 0.5 * ez0
        c1x = caps1[c, 0] + 0.5 * ex1
        c1y = caps1[c, 1] + 0.5 * ey1
        c1z = caps1[c, 2] + 0.5 * ez1
        mx = c1x - c0x
        my = c1y - c0y
        mz = c1z - c0z
        rb = 0.5 * np.sqrt(mx * mx + my * my + mz * mz) + max(r0, r1) + margin + slack
        rb2 = rb * rb
        cx = c0x + 0.5 * mx
        cy = c0y + 0.5 * my
        cz = c0z + 0.5 * mz
        for i in range(V):
            if (group[i] & cap_mask[c]) == 0 or w[i] == 0.0:
                continue
            full[i] |= bit
            sx = x[i, 0] - cx
            sy = x[i, 1] - cy
            sz = x[i, 2] - cz
            if sx * sx + sy * sy + sz * sz < rb2:
                cand[i] |= bit
    slack2 = slack * slack
    # the first substep's prediction; each later one's is made in the previous substep's
    # last pass over the vertices (each vertex's operations in the same order as in separate
    # passes: the passes touch one vertex at a time)
    for i in range(V):
        _predict(q, v, w, i, h, gx, gy, gz, damp)
    for s in range(n_sub):
        a = (s + 1.0) / n_sub
        for k in range(P):
            i = pin_idx[k]
            for d in range(3):
                q[i, d] = pin0[k, d] + a * (pin1[k, d] - pin0[k, d])
        soft_now = (s + 1) % soft_every == 0
        if lines_on:
            _sweep(qf, cij, cdat, 0, t1)
            _lines(qf, line_start, lij, ldat, lscratch)
            _sweep(qf, cij, cdat, t1, s0)
        else:
            _sweep(qf, cij, cdat, 0, s0)
        _sweep(qf, cij, cdat, s0 if soft_now else s1, n)
        for k in range(tv.shape[0]):
            i = tv[k]
            j = ta[k]
            dx = q[i, 0] - q[j, 0]
            dy = q[i, 1] - q[j, 1]
            dz = q[i, 2] - q[j, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 <= tl[k] * tl[k]:
                continue
            f = tl[k] / np.sqrt(d2)
            q[i, 0] = q[j, 0] + f * dx
            q[i, 1] = q[j, 1] + f * dy
            q[i, 2] = q[j, 2] + f * dz
        for c in range(C):
            for d in range(7):
                caps[c, d] = caps0[c, d] + a * (caps1[c, d] - caps0[c, d])
            # per capsule and substep: end a, b - a, |b - a|^2, radius + margin and its square,
            # and the bounding sphere (centre, squared radius) for an early out
            ex = caps[c, 3] - caps[c, 0]
            ey = caps[c, 4] - caps[c, 1]
            ez = caps[c, 5] - caps[c, 2]
            rb = 0.5 * np.sqrt(ex * ex + ey * ey + ez * ez) + caps[c, 6] + margin
            cd[c, 0] = caps[c, 0]
            cd[c, 1] = caps[c, 1]
            cd[c, 2] = caps[c, 2]
            cd[c, 3] = ex
            cd[c, 4] = ey
            cd[c, 5] = ez
            cd[c, 6] = ex * ex + ey * ey + ez * ez
            r = caps[c, 6] + margin
            cd[c, 7] = r
            cd[c, 8] = r * r
            cd[c, 9] = caps[c, 0] + 0.5 * ex
            cd[c, 10] = caps[c, 1] + 0.5 * ey
            cd[c, 11] = caps[c, 2] + 0.5 * ez
            cd[c, 12] = rb * rb
        last = s + 1 == n_sub
        # per vertex: collisions, the velocity update, the next substep's prediction
        for i in range(V):
            hit = False
            if w[i] != 0.0:
                m = cand[i]
                if cull:
                    ux = q[i, 0] - x[i, 0]
                    uy = q[i, 1] - x[i, 1]
                    uz = q[i, 2] - x[i, 2]
                    if ux * ux + uy * uy + uz * uz > slack2:
                        m = full[i]
                # up to COLLISION_PASSES passes over the capsules: a vertex pushed out of one capsule
                # into an overlapping one (the crook of a bent elbow) is pushed again
                for rep in range(COLLISION_PASSES):
                    pushed = False
                    rem = m     # culled: the capsules still to test this pass, lowest first
                    low = np.int64(0)
                    c = -1
                    while True:
                        if cull:
                            if rem == 0:
                                break
                            low = rem & -rem
                            rem ^= low
                            if low >> 32 == 0:
                                c = _LOW_BIT[((low * _DE_BRUIJN) & 0xFFFFFFFF) >> 27]
                            else:
                                c = 32 + _LOW_BIT[(((low >> 32) * _DE_BRUIJN) & 0xFFFFFFFF) >> 27]
                        else:
                            c += 1
                            if c >= C:
                                break
                            if (group[i] & cap_mask[c]) == 0:
                                continue
                        sx = q[i, 0] - cd[c, 9]
                        sy = q[i, 1] - cd[c, 10]
                        sz = q[i, 2] - cd[c, 11]
                        if sx * sx + sy * sy + sz * sz >= cd[c, 12]:
                            continue
                        ax = cd[c, 0]
                        ay = cd[c, 1]
                        az = cd[c, 2]
                        bx = cd[c, 3]
                        by = cd[c, 4]
                        bz = cd[c, 5]
                        qx = q[i, 0] - ax
                        qy = q[i, 1] - ay
                        qz = q[i, 2] - az
                        bb = cd[c, 6]
                        t = 0.0
                        if bb > 0.0:
                            t = (qx * bx + qy * by + qz * bz) / bb
                            if t < 0.0:
                                t = 0.0
                            elif t > 1.0:
                                t = 1.0
                        dx = qx - t * bx
                        dy = qy - t * by
                        dz = qz - t * bz
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 >= cd[c, 8] or d2 < 1e-24:
                            continue
                        f = cd[c, 7] / np.sqrt(d2)
                        q[i, 0] = ax + t * bx + f * dx
                        q[i, 1] = ay + t * by + f * dy
                        q[i, 2] = az + t * bz + f * dz
                        hit = True
                        pushed = True
                        if cull and m != full[i]:
                            # pushed out: once farther than slack from its start, all its group's
                            # capsules (those after c in this pass)
                            ux = q[i, 0] - x[i, 0]
                            uy = q[i, 1] - x[i, 1]
                            uz = q[i, 2] - x[i, 2]
                            if ux * ux + uy * uy + uz * uz > slack2:
                                m = full[i]
                                rem = m & ~((low << np.int64(1)) - np.int64(1))
                    if not pushed:
                        break
                if q[i, 1] < floor_y + margin:
                    q[i, 1] = floor_y + margin
                    hit = True
            for d in range(3):
                v[i, d] = (q[i, d] - q[i, 3 + d]) * inv_h
                q[i, 3 + d] = q[i, d]
            if hit:
                for d in range(3):
                    v[i, d] = v[i, d] * keep
            if not last:
                _predict(q, v, w, i, h, gx, gy, gz, damp)
    for i in range(V):
        x[i, 0] = q[i, 3]
        x[i, 1] = q[i, 4]
        x[i, 2] = q[i, 5]


class Solver:
    """The cloth of `garment` against capsules (with masks) at a fixed step.

    state: x (V, 3) positions, v (V, 3) velocities (m, m/s), float64. step(pins, capsules)
    advances one dt to where the pins' targets (P, 3) and the capsule track (C, 7) are at
    the end of the step (they start where the previous step left them)."""

    def __init__(self, garment: Garment, cap_masks, settings: Settings = Settings(), start: np.ndarray | None = None,
                 pins0: np.ndarray | None = None, caps0: np.ndarray | None = None):
        settings.check()
        if garment.constraints is None:
            raise InputError("the garment has no constraints; build them with takigi.cloth.garment.build_constraints",
                             path=garment.source)
        self.garment, self.settings = garment, settings
        c = garment.constraints
        self.order = colour_order(c.pairs, c.kind, outward=None if settings.order == "grid" else pin_distance(garment),
                                  seams_first=bool(settings.seams_first))
        self.pairs = np.ascontiguousarray(c.pairs[self.order], np.int32)
        self.rest = np.ascontiguousarray(c.rest[self.order], np.float64)
        self.alpha = np.array([settings.compliance[c.KINDS[k]] for k in c.kind[self.order]], np.float64)
        kinds = c.kind[self.order]
        soft = np.flatnonzero((kinds == c.KINDS.index("shear")) | (kinds == c.KINDS.index("bend")))
        self.soft = (int(soft[0]), int(soft[-1]) + 1) if soft.size else (0, 0)
        thr = np.flatnonzero((kinds == c.KINDS.index("warp")) | (kinds == c.KINDS.index("weft")))
        self.threads = (int(thr[0]), int(thr[-1]) + 1) if thr.size else (0, 0)
        if settings.sor != 1.0 and thr.size != self.threads[1] - self.threads[0]:
            raise InputError(f"sor {settings.sor!r} needs the threads solved in one run; order "
                             f"{settings.order!r} interleaves them: use sor 1 or order 'grid'", entry="sor")
        lines = settings.threads == "lines"
        if lines and (thr.size != self.threads[1] - self.threads[0] or self.threads[1] > self.soft[0]):
            raise InputError("threads 'lines' needs the threads in one run before the shear and bend; "
                             f"order {settings.order!r} does not give it", entry="threads")
        self.line_start, self.line_k = thread_lines(self.pairs, kinds, garment.pinned) if lines else \
            (np.zeros(1, np.int64), np.zeros(0, np.int64))
        self.in_line = np.zeros(len(self.pairs), np.bool_)
        self.in_line[self.line_k] = True
        self.sched = schedule(self.pairs, garment.n_vertices, self.soft + (self.threads if lines else ()))
        self.mass = vertex_masses(garment, settings.density)
        t = garment.tethers
        self.tv = np.zeros(0, np.int32) if t is None else np.ascontiguousarray(t.vertex, np.int32)
        self.ta = np.zeros(0, np.int32) if t is None else np.ascontiguousarray(t.anchor, np.int32)
        self.tl = np.zeros(0) if t is None else np.ascontiguousarray(t.length, np.float64)
        self.pin_idx = np.concatenate([p.vertices for p in garment.pins]).astype(np.int32) if garment.pins \
            else np.zeros(0, np.int32)
        self.w = 1.0 / self.mass
        self.w[self.pin_idx] = 0.0
        self.group = np.ascontiguousarray(garment.group, np.int32)
        self.cap_mask = np.ascontiguousarray(cap_masks, np.int32)
        self.x = np.array(garment.positions if start is None else start, np.float64)
        self.v = np.zeros_like(self.x)
        self.pins = np.array(self.x[self.pin_idx] if pins0 is None else pins0, np.float64)
        self.caps = None if caps0 is None else np.array(caps0, np.float64)
        self.steps = 0

    def step(self, pins: np.ndarray, caps: np.ndarray, drag: float | None = None) -> None:
        """drag: instead of the settings' for this step (the settling before a motion)."""
        s = self.settings
        pins = np.ascontiguousarray(pins, np.float64).reshape(len(self.pin_idx), 3)
        caps = np.ascontiguousarray(caps, np.float64).reshape(len(self.cap_mask), 7)
        caps0 = caps if self.caps is None else self.caps
        _step(self.x, self.v, self.w, self.pairs, self.rest, self.alpha, self.sched, self.soft[0], self.soft[1],
              int(s.soft_every), self.threads[0], self.threads[1], float(s.sor), self.line_start, self.line_k,
              self.in_line,
              self.tv, self.ta, self.tl,
              self.group, caps0, caps,
              self.cap_mask, self.pin_idx, self.pins, pins, float(s.gravity[0]), float(s.gravity[1]),
              float(s.gravity[2]), float(s.drag if drag is None else drag), float(s.damping), float(s.floor_y),
              float(s.margin), float(s.friction), s.dt / s.substeps,
              int(s.substeps), float(s.cull_slack))
        self.pins = pins.copy()
        self.caps = caps.copy()
        self.steps += 1
        if not np.all(np.isfinite(self.x[:1])):   # a cheap sentinel; measure.py checks every vertex
            raise FloatingPointError("the cloth diverged (NaN)")


def relax(garment: Garment, cap_masks, caps: np.ndarray, settings: Settings = Settings(),
          iterations: int = 300, ramp: int = 200, sag: int = 480, sag_drag: float = 12.0, hang: int = 400,
          min_substeps: int = 16) -> np.ndarray:
    """The procedural drape made consistent with the fabric and hung in equilibrium before
    any motion, in three phases:

    1. `iterations` quasi-static steps (velocity thrown away after each) without gravity and
       without pins, shear free, while every constraint's rest length moves linearly, over
       the first `ramp`, from its length in the drape to its length in the fabric (the seams
       close, the drape's over-long rows shorten, gradually, so no vertex is yanked through
       a capsule), and the capsules `caps` (C, 7) of the bind pose grow from their axis to
       their radius (the procedural drape cuts into some of them, the elbows most: a growing
       capsule pushes the sheet aside as a whole instead of splitting it around itself);
    2. `hang` quasi-static steps with the pins held where phase 1 left them and gravity on
       (the tethers, which phase 1 has not, pull the cloth in: as dynamics that is a kick of
       tens of m/s), then `sag` steps (8 s) of dynamics with a heavy drag `sag_drag` (1/s):
       the sleeves drop ~25 cm from the procedural drape onto the arms, which quasi-static
       steps (~1.4 mm each) take hundreds of steps to do;
    3. `hang` quasi-static steps again: what swing is left is removed (400, not 150: with the
       stiffer bending, 0.1 m/N, 150 left the garment at 1.4-1.6 mm/s 2 s after the settling,
       400 at 0.8 mm/s; docs/cloth.md, 'At rest').

    The relaxation runs at `min_substeps` substeps at least, whatever the settings' (its
    result is the start of every run, not a per-frame cost). Returns positions (V, 3), the
    bind-pose drape the simulation starts from and pins to."""
    sub = max(int(settings.substeps), int(min_substeps))
    settings = replace(settings, substeps=sub, soft_every=1)
    quiet = replace(settings, compliance={**settings.compliance, "shear": 1e3}, drag=0.0,
                    gravity=(0.0, 0.0, 0.0))
    free = replace(garment, pins=[], tethers=None)
    sol = Solver(free, cap_masks, quiet)
    pairs = sol.pairs
    start = np.linalg.norm(garment.positions[pairs[:, 0]] - garment.positions[pairs[:, 1]], axis=1)
    target = sol.rest.copy()
    for k in range(iterations):
        a = min(1.0, (k + 1) / ramp)
        sol.rest = start + a * (target - start)
        grown = np.array(caps, np.float64)
        grown[:, 6] *= a
        sol.caps = grown
        sol.step(np.zeros((0, 3)), grown)
        sol.v[:] = 0.0
    hung = Solver(replace(garment, positions=sol.x.copy()), cap_masks, replace(settings, drag=0.0), caps0=caps)
    pins = hung.x[hung.pin_idx].copy()
    for k in range(hang + sag + hang):
        hung.step(pins, caps, drag=sag_drag)
        if k < hang or k >= hang + sag:
            hung.v[:] = 0.0
    return hung.x.copy()
