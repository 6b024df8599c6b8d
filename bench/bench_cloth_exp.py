"""One solver setting against issue 20's cloth targets, in one process (docs/cloth.md,
bench/results/cloth.txt 'experiments').

    .venv/bin/python bench/bench_cloth_exp.py [--soft-every 4] [--substeps 16] [--compliance bend=0.5]
                                              [--coloured shear,bend] [--order outward] [--seams-first] [--sor 1.5]
                                              [--threads lines]
                                              [--kata-s 3] [--swing-s 2]

For the default costume relaxed with the given settings (takigi.cloth.session.default_setup):
- rest: standing still in kamae, the fastest vertex 2 s after 2 s of settling (velocity, and
  displacement over the last step), as tests/cloth/test_motion.py -k rest;
- kata: the default performance's first --kata-s seconds after the lead-in, every frame at
  30 Hz: the worst thread edge and the worst frame's 99th percentile (measure.thread_strain);
  the capsule depth; the BTF tangents on every one of those frames, per triangle corner: the
  shader's (frames.shader_tangents, what btf_frag.glsl uses) against the triangle's dP/du in
  the shading plane and in full (frames.seen_cosines), and the vertex tangents of the bake
  (frames.tangent_cosines); the worst frame's share of corners below cos 0.99 and the lowest
  cosine of each;
- swing: the scripted swing and walk (1 s settling, 1 s lead-in, --swing-s of motion, every
  5th step), worst edge and p99, as the swing_walk fixture;
- CPU time per step (time.process_time over the kata's steps; a loaded host inflates it:
  compare settings with bench/bench_cloth_step.py, which interleaves them).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from takigi.cloth import drive, frames, measure  # noqa: E402
from takigi.cloth.session import Run, default_setup  # noqa: E402
from takigi.cloth.solver import Settings  # noqa: E402


def settings_from(args) -> Settings:
    s = Settings()
    comp = dict(s.compliance)
    for kv in args.compliance:
        k, v = kv.split("=")
        comp[k] = float(v)
    return dataclasses.replace(s, soft_every=args.soft_every, substeps=args.substeps, compliance=comp,
                               order=args.order, seams_first=args.seams_first or Settings().seams_first,
                               sor=args.sor, threads=args.threads)


def edge_name(g, k: int) -> str:
    """Thread edge k of measure.thread_strain as 'panel row col thread'."""
    from takigi.cloth import garment as gm
    c = g.constraints
    sel = np.flatnonzero(c.kind <= 1)
    i = int(c.pairs[sel[k], 0])
    ns, nt = gm.BODY_GRID
    ms, mt = gm.SLEEVE_GRID
    offs = np.cumsum([0, ns * nt, ns * nt, ms * mt, ms * mt])
    part = int(np.searchsorted(offs, i, side="right") - 1)
    row, col = divmod(i - int(offs[part]), ns if part < 2 else ms)
    name = ("body left", "body right", "sleeve left", "sleeve right")[part]
    return f"{name} row {row} col {col} {c.KINDS[c.kind[sel[k]]]}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--soft-every", type=int, default=Settings().soft_every)
    ap.add_argument("--substeps", type=int, default=Settings().substeps)
    ap.add_argument("--compliance", action="append", default=[])
    ap.add_argument("--order", default=Settings().order, choices=("grid", "outward"))
    ap.add_argument("--seams-first", action="store_true")
    ap.add_argument("--sor", type=float, default=Settings().sor, help="over-relaxation of the threads (Settings.sor)")
    ap.add_argument("--threads", default=Settings().threads, choices=("edges", "lines"),
                    help="the threads solved edge by edge or as lines (Settings.threads)")
    ap.add_argument("--kata-s", type=float, default=3.0)
    ap.add_argument("--swing-s", type=float, default=2.0)
    ap.add_argument("--coloured", default="", help="kinds solved in colour order, e.g. shear,bend (solver.COLOURED)")
    args = ap.parse_args(argv)
    if args.coloured:
        import functools

        from takigi.cloth import solver
        solver.colour_order = functools.partial(solver.colour_order, coloured=tuple(args.coloured.split(",")))
    st = settings_from(args)
    t0 = time.process_time()
    setup = default_setup(st)
    g = setup.garment
    print(f"settings: substeps {st.substeps}, soft_every {st.soft_every}, compliance {st.compliance}, "
          f"coloured {args.coloured or 'none'}, order {st.order}, seams first {st.seams_first}, "
          f"sor {st.sor:g}, threads {st.threads}; "
          f"relaxed in {time.process_time() - t0:.1f} s CPU")

    run = Run(setup, drive.swing_walk_clip(stride=0.0, travel_m=0.0), settle_s=2.0, lead_in_s=0.0)
    run.advance_to(2.0 - run.dt)
    before = run.solver.x.copy()
    run.step()
    v = np.linalg.norm(run.solver.v, axis=1).max()
    moved = np.linalg.norm(run.solver.x - before, axis=1).max() / run.dt
    print(f"rest: fastest vertex {1000 * v:.2f} mm/s (velocity), {1000 * moved:.2f} mm/s (step)")

    from takigi.motion.performance import performance
    run = Run(setup, performance(None), settle_s=2.0, lead_in_s=1.0)
    mx, p99, depth, cpu, n = 0.0, 0.0, 0.0, 0.0, 0
    uv, faces = g.fabric_uv_m, g.faces.astype(np.int64)
    tan = {"shader in frame": [0.0, 1.0], "shader full": [0.0, 1.0], "vertex": [0.0, 1.0]}
    worst_at = None
    while run.time < args.kata_s - 1e-9:
        c = time.process_time()
        run.step()
        if run.time >= 0.0:
            cpu += time.process_time() - c
            n += 1
        if run.time >= -1e-9 and run.k % 2 == 0:
            x = run.solver.x
            s = measure.thread_strain(x, g)
            if s.max() > mx:
                worst_at = (run.time, int(np.argmax(s)))
            mx, p99 = max(mx, s.max()), max(p99, np.percentile(s, 99))
            _, caps = run.tracks(run.k)
            depth = max(depth, measure.capsule_depth(x, g.group, caps, setup.masks).max())
            nrm, t = frames.normals_and_tangents(x, faces, uv)
            inf, full = frames.seen_cosines(x, faces, uv, nrm, frames.shader_tangents(x, faces, uv, nrm))
            for key, cv in (("shader in frame", inf), ("shader full", full),
                            ("vertex", frames.tangent_cosines(x, faces, uv, t))):
                tan[key] = [max(tan[key][0], float(np.mean(cv < 0.99))), min(tan[key][1], float(cv.min()))]
    print(f"kata {args.kata_s:g} s: worst edge {100 * mx:.2f} % ({edge_name(g, worst_at[1])} at {worst_at[0]:.2f} s), "
          f"p99 {100 * p99:.2f} %, capsule depth {1000 * depth:.2f} mm; {1000 * cpu / max(n, 1):.2f} ms CPU a step")
    print("kata tangents, corners below cos 0.99 on the worst frame (lowest cos): " + ", ".join(
        f"{k} {100 * v[0]:.2f} % ({v[1]:.4f})" for k, v in tan.items()))

    run = Run(setup, drive.swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
    mx, p99 = 0.0, 0.0
    while run.time < args.swing_s - 1e-9:
        run.step()
        if run.k % 5 == 0:
            s = measure.thread_strain(run.solver.x, g)
            mx, p99 = max(mx, s.max()), max(p99, np.percentile(s, 99))
    print(f"swing and walk {args.swing_s:g} s: worst edge {100 * mx:.2f} %, p99 {100 * p99:.2f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
