"""The XPBD step on small cases with known answers: the compiled kernel against its own
Python source, determinism, a hanging cloth's stretch, capsule and floor contact."""

from __future__ import annotations

import numpy as np

from takigi.cloth import solver as sv
from takigi.cloth.garment import BODY
from takigi.cloth.solver import Settings, Solver



def _args(sol, pins, caps):
    s = sol.settings
    return (sol.x, sol.v, sol.w, sol.pairs, sol.rest, sol.alpha, sol.sched, *sol.soft, s.soft_every, *sol.threads,
            s.sor, sol.line_start, sol.line_k, sol.in_line,
            sol.tv, sol.ta,
            sol.tl, sol.group,
            sol.caps if sol.caps is not None else caps, caps, sol.cap_mask, sol.pin_idx, sol.pins, pins,
            *s.gravity, s.drag, s.damping, s.floor_y, s.margin, s.friction, s.dt / s.substeps, s.substeps,
            s.cull_slack)


def test_compiled_kernel_matches_its_python_source(make_patch):
    caps = np.array([[0.05, 1.2, 0.06, 0.15, 1.2, 0.06, 0.05]])   # a bar in front of the cloth
    a = Solver(make_patch(), np.array([BODY], np.int32), Settings(substeps=4))
    b = Solver(make_patch(), np.array([BODY], np.int32), Settings(substeps=4))
    pins = a.x[a.pin_idx] + [0.0, 0.0, 0.01]
    for _ in range(3):
        a.step(pins, caps)
        sv._step.py_func(*_args(b, pins, caps))
        b.pins, b.caps = pins.copy(), caps.copy()
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)


def test_same_input_same_bits(make_patch):
    runs = []
    for _ in range(2):
        sol = Solver(make_patch(), np.zeros(0, np.int32))
        pins = sol.x[sol.pin_idx].copy()
        for k in range(30):
            sol.step(pins + [0.002 * k, 0.0, 0.0], np.zeros((0, 7)))
        runs.append(sol.x.copy())
    assert np.array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], make_patch().positions)


def test_hanging_cloth_keeps_its_threads_and_comes_to_rest(make_patch):
    g = make_patch(nu=13, nv=60)
    sol = Solver(g, np.zeros(0, np.int32))
    pins = sol.x[sol.pin_idx].copy()
    sol.x[:, 2] += 0.05 * np.linspace(0.0, 1.0, g.n_vertices)   # start it swinging
    for _ in range(240):
        sol.step(pins, np.zeros((0, 7)))
    c = g.constraints
    L = np.linalg.norm(sol.x[c.pairs[:, 0]] - sol.x[c.pairs[:, 1]], axis=1)
    threads = c.kind <= 1
    assert np.max(L[threads] / c.rest[threads] - 1.0) < 0.01
    assert np.max(np.linalg.norm(sol.v, axis=1)) < 0.05
    assert np.array_equal(sol.x[sol.pin_idx], pins)            # pins exactly on their targets


def test_capsule_holds_the_cloth_outside_and_floor_stops_it(make_patch):
    g = make_patch(nu=9, nv=13, top_y=0.5, pinned_top=False)
    g.positions[:, 2] = g.positions[:, 1] - 0.5               # lay it flat above the bar
    g.positions[:, 1] = 0.5
    bar = np.array([[-0.1, 0.4, -0.15, 0.3, 0.4, -0.15, 0.06]])
    s = Settings()
    sol = Solver(g, np.array([BODY], np.int32), s, caps0=bar)
    for _ in range(120):
        sol.step(np.zeros((0, 3)), bar)
        ab = bar[0, 3:6] - bar[0, :3]
        t = np.clip((sol.x - bar[0, :3]) @ ab / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(sol.x - (bar[0, :3] + t[:, None] * ab), axis=1)
        assert d.min() >= bar[0, 6] + s.margin - 1e-9          # never inside the bar (nor its margin)
    assert sol.x[:, 1].min() < bar[0, 1]                      # it fell onto the bar and hangs over it
    floor = Solver(g, np.zeros(0, np.int32), s)
    for _ in range(120):
        floor.step(np.zeros((0, 3)), np.zeros((0, 7)))
        assert floor.x[:, 1].min() >= s.floor_y + s.margin - 1e-12
    assert np.allclose(floor.x[:, 1], s.floor_y + s.margin)   # fallen flat onto the floor


def test_colour_order_keeps_the_threads_sweep_and_colours_the_soft_kinds(small_patch):
    """The step's order: a permutation, sorted by kind; warp and weft in the grid's own
    order; within shear and bend, runs of one colour share no vertex."""
    c = small_patch.constraints
    coloured = ("shear", "bend")
    assert sv.colour_order(c.pairs, c.kind).tolist() == list(range(len(c.pairs)))   # default: the given order
    order = sv.colour_order(c.pairs, c.kind, coloured)
    assert sorted(order.tolist()) == list(range(len(c.pairs)))
    kinds = c.kind[order]
    assert np.all(np.diff(kinds) >= 0)
    for name in ("warp", "weft"):
        k = c.KINDS.index(name)
        assert np.array_equal(order[kinds == k], np.flatnonzero(c.kind == k))
    sol = Solver(small_patch, np.array([BODY], np.int32))
    lo, hi = sol.soft
    assert set(c.kind[sol.order][lo:hi].tolist()) == {c.KINDS.index("shear"), c.KINDS.index("bend")}
    for name in coloured:
        idx = order[kinds == c.KINDS.index(name)]
        # split into colour runs: a run ends where a vertex repeats
        seen: set = set()
        runs = 1
        for k in idx:
            i, j = c.pairs[k]
            if i in seen or j in seen:
                seen, runs = set(), runs + 1
            seen |= {i, j}
        assert runs <= 8                       # a grid's shear and bend pairs take a few colours


def test_soft_every_must_divide_the_substeps():
    import pytest
    from takigi.errors import InputError
    with pytest.raises(InputError, match="soft_every"):
        Settings(substeps=16, soft_every=3).check()
    Settings(substeps=16, soft_every=4).check()


def test_capsule_culling_never_changes_the_result(make_patch):
    """The per-step capsule candidates (Settings.cull_slack) skip only capsules that cannot
    be reached: a cloth swept fast through a moving bar gives the same bits with culling
    and without (cull_slack 0), with and without vertices outrunning the slack, and with the
    two capsules at bits 0-1 and, behind 38 capsules far away, at bits 38-39 (the candidates'
    upper word)."""
    import dataclasses
    far = np.tile([0.0, 10.0, 0.0, 0.1, 10.0, 0.0, 0.05], (38, 1))
    for lead in (0, 38):
        for slack in (0.03, 0.002):
            out = []
            for s in (Settings(cull_slack=slack), Settings(cull_slack=0.0)):
                g = make_patch(nu=9, nv=14)
                sol = Solver(g, np.full(lead + 2, BODY, np.int32), dataclasses.replace(s, substeps=8))
                pins = sol.x[sol.pin_idx].copy()
                touched = 0
                for k in range(90):
                    z = 0.15 * np.sin(k / 9.0)
                    caps = np.array([[-0.05, 1.30, z, 0.25, 1.30, z, 0.04], [0.1, 1.0, -z, 0.1, 1.3, -z, 0.03]])
                    sol.step(pins + [0.0, 0.0, 0.3 * np.sin(k / 15.0)], np.vstack([far[:lead], caps]))
                    ab = caps[0, 3:6] - caps[0, :3]
                    t = np.clip((sol.x - caps[0, :3]) @ ab / (ab @ ab), 0.0, 1.0)
                    d = np.linalg.norm(sol.x - (caps[0, :3] + t[:, None] * ab), axis=1)
                    touched += int(np.sum(d < caps[0, 6] + s.margin + 1e-6))
                out.append(sol.x.copy())
                assert touched > 20                                # the bar really pushes the cloth
            assert np.array_equal(out[0], out[1])


def test_soft_constraints_solved_every_nth_substep_give_the_same_impulse(make_patch):
    """Settings.soft_every = n solves shear and bend every n-th substep with alpha / (n h^2)
    (the correction becomes velocity over one substep, so it must carry n substeps' impulse).
    A free patch stretched 3 % with only its shear diagonals acting (threads and bending made
    ~1e6 times softer): after one step the velocities with n = 4 are within 10 % of those with
    n = 1; the earlier alpha / (n h)^2 gave ~4 times the impulse (a spring n times stiffer)."""
    import dataclasses
    g = make_patch(nu=6, nv=6, pinned_top=False)
    g.positions = g.positions * 1.03
    soft = {"warp": 1e6, "weft": 1e6, "shear": 0.5, "bend": 1e6, "seam": 1e6}
    vel = {}
    for n in (1, 4):
        s = dataclasses.replace(Settings(), compliance=soft, gravity=(0.0, 0.0, 0.0), drag=0.0, damping=0.0,
                                soft_every=n)
        sol = Solver(g, np.zeros(0, np.int32), s)
        sol.step(np.zeros((0, 3)), np.zeros((0, 7)))
        vel[n] = sol.v.copy()
    scale = np.abs(vel[1]).max()
    assert scale > 1e-4                                   # the stretched diagonals pull the patch in
    assert np.abs(vel[4] - vel[1]).max() <= 0.1 * scale


def test_the_outward_order_sweeps_each_kind_from_the_pins(make_patch):
    """Settings(order='outward'): within each kind, constraints by their nearer vertex's
    distance through the fabric from the pins (solver.pin_distance), so a warp thread hung
    from its top is swept top down; 'grid' keeps the grid's order; both are permutations."""
    import dataclasses
    import pytest
    from takigi.errors import InputError
    from takigi.cloth import garment as gm
    g = make_patch(nu=5, nv=8, pinned_top=False)
    g.add_pin("bottom", "Hips", np.arange(35, 40))               # pinned at the bottom row: the grid sweeps inward
    g.tethers = gm.build_tethers(g)
    c = g.constraints
    grid = Solver(g, np.zeros(0, np.int32), Settings())
    out = Solver(g, np.zeros(0, np.int32), dataclasses.replace(Settings(), order="outward"))
    assert sorted(out.order.tolist()) == list(range(len(c.rest)))
    d = sv.pin_distance(g)
    kinds = c.kind[out.order]
    assert np.all(np.diff(kinds) >= 0)                             # still by kind: the soft range holds
    near = np.minimum(d[out.pairs[:, 0]], d[out.pairs[:, 1]])
    for k in np.unique(kinds):
        assert np.all(np.diff(near[kinds == k]) >= 0)
    assert not np.array_equal(grid.order, out.order)
    with pytest.raises(InputError, match="order"):
        Settings(order="random").check()


def _one_rigid_link(omega: float, n_sub: int, e0: float = 1e-3) -> np.ndarray:
    """A free vertex on a rigid link (alpha = 0) to a pinned one, started stretched by e0 at
    rest, no gravity, drag or damping: the link's stretch after each of n_sub substeps."""
    out = []
    x = np.array([[0.0, 0.0, 0.0], [0.1 + e0, 0.0, 0.0]])
    v = np.zeros_like(x)
    w = np.array([0.0, 2500.0])
    i32 = np.zeros(0, np.int32)
    for _ in range(n_sub):
        sv._step(x, v, w, np.array([[0, 1]], np.int32), np.array([0.1]), np.array([0.0]), np.zeros(1, np.int64), 0, 0,
                 1, 0, 1, omega, np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(1, np.bool_), i32, i32,
                 np.zeros(0), np.zeros(2, np.int32), np.zeros((0, 7)),
                 np.zeros((0, 7)), i32, i32, np.zeros((0, 3)), np.zeros((0, 3)), 0.0, 0.0, 0.0, 0.0, 0.0, -10.0,
                 0.0, 0.0,
                 1.0 / 960.0, 1, 0.0)
        out.append(np.linalg.norm(x[1] - x[0]) - 0.1)
    return np.array(out)


def test_over_relaxed_threads_follow_the_sor_recurrence():
    """Settings.sor = omega scales the threads' dlambda: a rigid link's stretch e after the
    sweep is (1 - omega) times its predicted stretch, and the prediction x + h v carries the
    last substep's change, so e_{n+1} = (1 - omega)(2 e_n - e_{n-1}) (e_{-1} = e_0: at rest).
    Its roots r = c +- sqrt(c^2 - c), c = 1 - omega, leave the unit circle for omega > 4/3:
    one sweep a substep with over-relaxation is stable only below that (docs/cloth.md,
    'Over-relaxing the threads')."""
    import pytest
    from takigi.errors import InputError
    for omega in (1.0, 1.2, 1.3, 1.4):
        got = _one_rigid_link(omega, 120)
        e, prev, want = 1e-3, 1e-3, []
        for _ in range(120):
            e, prev = (1.0 - omega) * (2.0 * e - prev), e
            want.append(e)
        assert np.allclose(got[:30], want[:30], rtol=1e-6, atol=1e-15)   # (past that, 1.4 leaves the linear range)
        if omega < 4.0 / 3.0:
            assert abs(got[-1]) < 1e-6                      # decays (omega 1.3: by 0.92 a substep)
        else:
            assert abs(got[-1]) > 1e-3                      # grows: unstable
    with pytest.raises(InputError, match="sor"):
        Settings(sor=2.0).check()


def test_schedule_reorders_only_constraints_that_share_no_vertex(make_patch):
    """solver.schedule: a permutation that keeps the soft range and, for every vertex, the
    order of the constraints on it (checked against the sweep's order directly, vertex by
    vertex), while consecutive constraints almost never share a vertex (in the grid's order
    45 % of them do: each thread's edges follow each other)."""
    g = make_patch(nu=13, nv=20)
    sol = Solver(g, np.array([BODY], np.int32))
    pairs, K = sol.pairs, len(sol.pairs)
    lo, hi = sol.soft
    for block in (7, 64, sv.SCHEDULE_BLOCK, 10 * K):
        sched = sv.schedule(pairs, g.n_vertices, sol.soft, block)
        assert sorted(sched.tolist()) == list(range(K))
        assert sorted(sched[lo:hi].tolist()) == list(range(lo, hi))
        pos = np.empty(K, np.int64)
        pos[sched] = np.arange(K)
        for vtx in range(g.n_vertices):
            on = np.flatnonzero((pairs[:, 0] == vtx) | (pairs[:, 1] == vtx))   # in the sweep's order
            assert np.all(np.diff(pos[on]) > 0)
    def shared(p):
        return np.mean([len({*p[k]} & {*p[k + 1]}) > 0 for k in range(len(p) - 1)])
    assert shared(pairs) > 0.4
    assert shared(pairs[sol.sched]) < 0.02


def test_scheduled_step_gives_the_sweeps_bits(make_patch):
    """The kernel run in the schedule's order against the same kernel run in the sweep's
    own order (the identity schedule), with capsules, floor, pins, tethers and the soft
    kinds every other substep: the same bits."""
    import dataclasses
    bar = np.array([[-0.05, 1.3, 0.03, 0.3, 1.3, 0.03, 0.04]])
    moved = bar + [0.0, 0.0, -0.06, 0.0, 0.0, -0.06, 0.0]
    for s in (Settings(substeps=8), dataclasses.replace(Settings(), soft_every=2, sor=1.1)):
        a = Solver(make_patch(nu=11, nv=16), np.array([BODY], np.int32), s, caps0=bar)
        b = Solver(make_patch(nu=11, nv=16), np.array([BODY], np.int32), s, caps0=bar)
        b.sched = np.arange(len(b.pairs))
        assert not np.array_equal(a.sched, b.sched)
        pins = a.x[a.pin_idx].copy()
        for k in range(40):
            caps = bar + (moved - bar) * min(1.0, k / 20)
            a.step(pins + [0.003 * k, 0.0, 0.0], caps)
            b.step(pins + [0.003 * k, 0.0, 0.0], caps)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
        assert not np.array_equal(a.x, make_patch(nu=11, nv=16).positions)


def _packed_line(p, x, w, rest, alpha, beta, h):
    """One thread line's vertex rows (flat, 8 a vertex: p, x, w) and _lines' packed records."""
    M = len(rest)
    q = np.zeros(8 * (M + 1))
    for v in range(M + 1):
        q[8 * v:8 * v + 3], q[8 * v + 3:8 * v + 6], q[8 * v + 6] = p[v], x[v], w[v]
    gam = alpha * beta / h
    den = (1.0 + gam) * (w[:-1] + w[1:]) + alpha / h ** 2
    lij = np.stack([8 * np.arange(M), 8 * np.arange(1, M + 1)], 1).astype(np.uint32)
    ldat = np.stack([rest, np.full(M, gam), 1.0 / den, (1.0 + gam) * w[:-1] / den, (1.0 + gam) * w[1:] / den], 1)
    return q, lij, ldat


def test_a_thread_line_is_the_linearised_xpbd_system_solved_exactly():
    """_lines against the same system assembled and solved densely: for a chain of distance
    constraints, XPBD's eq. 26 at lambda = 0, ((1 + gamma) J W J^T + alpha / h^2) dlambda =
    -C - gamma J (p - x), then p += W J^T dlambda (J: row m is +n_m at v_m, -n_m at v_m+1),
    with a pinned vertex (w = 0) inside the chain and one at its end."""
    rng = np.random.default_rng(7)
    M = 12
    p = np.cumsum(rng.normal(0.0, 0.03, (M + 1, 3)), axis=0)
    x = p - rng.normal(0.0, 0.002, p.shape)
    w = rng.uniform(1000.0, 4000.0, M + 1)
    w[[4, M]] = 0.0
    rest = np.linalg.norm(p[1:] - p[:-1], axis=1) * rng.uniform(0.9, 1.1, M)
    alpha, beta, h = 1e-6, 0.01, 1.0 / 960.0
    q, lij, ldat = _packed_line(p, x, w, rest, alpha, beta, h)
    sv._lines(q, np.array([0, M], np.int64), lij, ldat, np.empty((8, M)))
    got = q.reshape(M + 1, 8)[:, :3]
    d = p[:-1] - p[1:]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    J = np.zeros((M, 3 * (M + 1)))
    for m in range(M):
        J[m, 3 * m:3 * m + 3], J[m, 3 * m + 3:3 * m + 6] = n[m], -n[m]
    W = np.diag(np.repeat(w, 3))
    gam = alpha * beta / h
    A = (1.0 + gam) * J @ W @ J.T + alpha / h ** 2 * np.eye(M)
    C = np.linalg.norm(d, axis=1) - rest
    dlam = np.linalg.solve(A, -C - gam * J @ (p - x).ravel())
    want = p + (W @ J.T @ dlam).reshape(-1, 3)
    assert np.abs(got - want).max() < 1e-12 * np.abs(want).max() * 1e3
    assert np.abs(got - p).max() > 1e-3                       # it moved: the check means something
    assert np.array_equal(got[[4, M]], p[[4, M]])             # pinned vertices stay


def test_thread_lines_cover_the_threads_and_leave_pieces_between_two_pins_to_the_sweep(make_patch):
    g = make_patch(nu=5, nv=10)
    g.add_pin("mid", "Hips", np.array([5 * 6 + 2]))            # row 6, column 2
    sol = Solver(g, np.zeros(0, np.int32), Settings(threads="lines"))
    start, ks = sol.line_start, sol.line_k
    kinds = sol.garment.constraints.kind[sol.order]
    pinned = g.pinned
    covered = np.zeros(len(kinds), bool)
    for l in range(len(start) - 1):
        seg = ks[start[l]:start[l + 1]]
        assert len(set(kinds[seg])) == 1 and kinds[seg[0]] <= 1
        for a, b in zip(seg[:-1], seg[1:]):
            assert sol.pairs[a, 1] == sol.pairs[b, 0]          # a chain along the thread
            assert not pinned[sol.pairs[a, 1]]                 # cut at every pinned vertex
        assert not (pinned[sol.pairs[seg[0], 0]] and pinned[sol.pairs[seg[-1], 1]])
        covered[seg] = True
    threads = kinds <= 1
    # left to the sweep: the top row's wefts (pinned both ends) and column 2's warps from the top
    # row to row 6 (pinned at both ends of that piece)
    left = np.flatnonzero(threads & ~covered)
    want = [k for k in np.flatnonzero(threads)
            if pinned[sol.pairs[k, 0]] and pinned[sol.pairs[k, 1]]
            or (kinds[k] == 0 and sol.pairs[k, 0] % 5 == 2 and sol.pairs[k, 0] < 6 * 5)]
    assert sorted(left) == sorted(want)


def test_thread_lines_hold_a_hanging_strip_without_tethers(make_patch):
    """Without the tethers, one Gauss-Seidel sweep a substep leaves a 60-row strip hanging
    from its top row stretched by several per cent (the correction crosses one edge a
    constraint, and gravity loads every row each substep); the line solve makes each thread's
    length exact to the linearisation in every substep."""
    out = {}
    for threads in ("edges", "lines"):
        g = make_patch(nu=13, nv=60)
        g.tethers = None
        sol = Solver(g, np.zeros(0, np.int32), Settings(substeps=8, threads=threads))
        pins = sol.x[sol.pin_idx].copy()
        for _ in range(240):
            sol.step(pins, np.zeros((0, 7)))
        c = g.constraints
        t = c.kind <= 1
        L = np.linalg.norm(sol.x[c.pairs[t, 0]] - sol.x[c.pairs[t, 1]], axis=1)
        out[threads] = np.max(L / c.rest[t] - 1.0)
    assert out["edges"] > 0.02
    assert out["lines"] < 1e-5


def test_thread_lines_need_sor_1():
    import pytest
    from takigi.errors import InputError
    with pytest.raises(InputError, match="sor"):
        Settings(threads="lines", sor=1.1).check()
    with pytest.raises(InputError, match="threads"):
        Settings(threads="rows").check()


def test_the_rest_shape_does_not_depend_on_the_drag(make_patch):
    """Static equilibrium does not depend on damping: a patch hung to rest at a heavy drag
    (the relaxation's 12/s) stays where it is at the motion's 1/s. With the drag applied to
    gravity's impulse too, (v + h g)(1 - c h), each drag had its own rest shape (a gravity
    c h smaller), and this patch moved 1.4e-8 m at up to 1.7e-7 m/s (docs/cloth.md, 'The drag
    and gravity's impulse')."""
    g = make_patch()
    sol = Solver(g, np.zeros(0, np.int32), Settings())
    pins = sol.x[sol.pin_idx].copy()
    sol.x[:, 2] += 0.02 * np.linspace(0.0, 1.0, g.n_vertices)
    for _ in range(900):
        sol.step(pins, np.zeros((0, 7)), drag=12.0)
    assert np.abs(sol.v).max() < 1e-10                       # at rest
    x0 = sol.x.copy()
    fastest = 0.0
    for _ in range(120):
        sol.step(pins, np.zeros((0, 7)))
        fastest = max(fastest, np.abs(sol.v).max())
    assert np.abs(sol.x - x0).max() < 1e-12
    assert fastest < 1e-10
