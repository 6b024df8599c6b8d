"""Where the worst thread edges of the default costume are over the default kata
(docs/cloth.md, 'Where the worst edges are').

    .venv/bin/python bench/bench_cloth_worst.py [--seconds 3] [--top 16] [--clip kata|swing] [--threads lines]

Steps the relaxed default maiginu over the kata (2 s settling, 1 s lead-in) and, on every
other step from the kata's start, takes its 40 most stretched warp and weft edges above
3 % (length / fabric length - 1). Prints, per edge that was among them: its panel, grid
row and column, thread, how often and how far it was stretched, its distance through the
grid (thread edges) to the nearest seam vertex and pinned vertex, and the mean clearance
of its ends from the nearest capsule acting on them (the margin means touching).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from takigi.cloth import garment as gm, measure  # noqa: E402
from takigi.cloth.colliders import segment_distance  # noqa: E402
from takigi.cloth.session import Run, default_setup  # noqa: E402
from takigi.cloth.solver import Settings  # noqa: E402

PANELS = ("body left", "body right", "sleeve left", "sleeve right")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--top", type=int, default=16)
    ap.add_argument("--clip", choices=("kata", "swing"), default="kata",
                    help="swing: the scripted swing and walk of tests/cloth/test_motion.py (1 s settling, 1 s lead-in)")
    ap.add_argument("--threads", choices=("edges", "lines"), default=Settings().threads,
                    help="the threads solved edge by edge or as lines (Settings.threads)")
    ap.add_argument("--substeps", type=int, default=Settings().substeps)
    args = ap.parse_args(argv)
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra
    from takigi.motion.performance import performance
    setup = default_setup(dataclasses.replace(Settings(), threads=args.threads, substeps=args.substeps))
    g = setup.garment
    c = g.constraints
    sel = np.flatnonzero(c.kind <= 1)
    pairs = c.pairs[sel]
    V = g.n_vertices
    ns, nt = gm.BODY_GRID
    ms, mt = gm.SLEEVE_GRID
    offs = np.cumsum([0, ns * nt, ns * nt, ms * mt, ms * mt])
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(V, V))
    seam_v = np.unique(c.pairs[c.kind == c.KINDS.index("seam")])
    to_seam = dijkstra(graph, directed=False, unweighted=True, indices=seam_v, min_only=True)
    to_pin = dijkstra(graph, directed=False, unweighted=True, indices=np.flatnonzero(g.pinned), min_only=True)
    if args.clip == "swing":
        from takigi.cloth.drive import swing_walk_clip
        run = Run(setup, swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
    else:
        run = Run(setup, performance(None), settle_s=2.0, lead_in_s=1.0)
    rec = defaultdict(lambda: [0, 0.0, 0.0])
    frames = 0
    while run.time < args.seconds - 1e-9:
        run.step()
        if run.time < -1e-9 or run.k % 2:
            continue
        frames += 1
        x = run.solver.x
        strain = measure.thread_strain(x, g)
        _, caps = run.tracks(run.k)
        clear = np.full(V, np.inf)
        for ci in range(len(caps)):
            m = (g.group & setup.masks[ci]) != 0
            clear[m] = np.minimum(clear[m], segment_distance(x[m], caps[ci, :3], caps[ci, 3:6]) - caps[ci, 6])
        for k in np.argsort(strain)[::-1][:40]:
            if strain[k] <= 0.03:
                break
            r = rec[int(k)]
            r[0] += 1
            r[1] = max(r[1], float(strain[k]))
            r[2] += float(min(clear[pairs[k, 0]], clear[pairs[k, 1]]))
    print(f"{V} vertices, {frames} frames of the {args.clip} clip's first {args.seconds:g} s; edges among the 40 worst above 3 %:")
    print("panel         row col thread  frames  worst   to seam  to pin  clearance")
    for k, (n, worst, clear) in sorted(rec.items(), key=lambda kv: -kv[1][1])[:args.top]:
        i, j = pairs[k]
        part = int(np.searchsorted(offs, i, side="right") - 1)
        row, col = divmod(int(i - offs[part]), ns if part < 2 else ms)
        thread = c.KINDS[c.kind[sel[k]]]
        print(f"{PANELS[part]:13s} {row:3d} {col:3d}  {thread:5s} {n:7d} {100 * worst:6.2f} % "
              f"{min(to_seam[i], to_seam[j]):6.0f} {min(to_pin[i], to_pin[j]):7.0f} {1000 * clear / n:8.1f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
