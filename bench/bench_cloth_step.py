"""The cloth step's time against an earlier revision's, in one run (docs/cloth.md, 'Speed').

    .venv/bin/python bench/bench_cloth_step.py [--against e5fc5ee] [--steps 120] [--soft-every 1,2,4] [--fine-grid]
                                               [--substeps 16,12] [--sor 1,1.5] [--threads edges,lines]

Both solvers (this tree's takigi.cloth.solver and the file at the revision `--against`,
loaded from git as a separate module) step the same relaxed default costume over the same
tracks (the scripted swing and walk after 1 s settling and 1 s lead-in), alternating
blocks of 10 steps so that load on a shared host hits both alike. Prints CPU time per step
(thread time: less sensitive than wall time to other processes on the host), the fraction
of a 60 Hz frame, the p99 / max thread stretch over the measured steps, and whether the
positions were the earlier revision's bits after every block (the same settings, the same
bits: what a change that only makes the step cheaper must keep). --fine-grid adds
this tree's solver on the earlier 5,800-vertex grid (13 x 100 body, 25 x 64 sleeve, 5 mm
margin), relaxed the same way, to the same interleaved run.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from takigi.cloth import drive, measure  # noqa: E402
from takigi.cloth.session import Run, Setup, default_setup  # noqa: E402


def load_old(rev: str, tmp: Path):
    src = subprocess.run(["git", "show", f"{rev}:src/takigi/cloth/solver.py"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    path = tmp / "solver_old.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("solver_old", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["solver_old"] = mod
    spec.loader.exec_module(mod)
    return mod


def fine_setup(base: Setup) -> Setup:
    """The default costume on the 5,800-vertex grid of the earlier revisions."""
    from takigi.cloth import garment as gm
    from takigi.cloth.solver import relax
    grids = gm.BODY_GRID, gm.SLEEVE_GRID
    gm.BODY_GRID, gm.SLEEVE_GRID = (13, 100), (25, 64)
    try:
        garment = gm.default_garment()
    finally:
        gm.BODY_GRID, gm.SLEEVE_GRID = grids
    settings = dataclasses.replace(base.settings, margin=0.005)
    bind = drive.Rig(drive.swing_walk_clip(), lead_in_s=1.0)
    bind.clip = bind.clip.replace(root_translation=np.tile(bind.clip.offsets[0], (bind.clip.frame_count, 1)))
    caps = drive.capsule_track(bind, base.capsules, [-10.0])[0]
    relaxed = relax(garment, base.masks, caps, settings)
    return Setup(dataclasses.replace(garment, positions=relaxed), base.capsules, base.masks, settings)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default="e5fc5ee")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--soft-every", default="1,2,4")
    ap.add_argument("--fine-grid", action="store_true")
    ap.add_argument("--substeps", default=None, help="this tree's substeps, e.g. 16,12 (default: the settings')")
    ap.add_argument("--sor", default=None, help="this tree's thread over-relaxation, e.g. 1,1.5 (Settings.sor)")
    ap.add_argument("--threads", default=None, help="this tree's thread solves, e.g. edges,lines (Settings.threads)")
    args = ap.parse_args(argv)
    base = default_setup()
    g = base.garment
    with tempfile.TemporaryDirectory() as tmp:
        old = load_old(args.against, Path(tmp))
        contenders = []
        subs = [int(a) for a in args.substeps.split(",")] if args.substeps else [base.settings.substeps]
        sors = [float(a) for a in args.sor.split(",")] if args.sor else [base.settings.sor]
        threads = args.threads.split(",") if args.threads else [base.settings.threads]
        for se in [int(a) for a in args.soft_every.split(",")]:
            for n in subs:
                for om in sors:
                    for th in threads:
                        st = dataclasses.replace(base.settings, soft_every=se, substeps=n, sor=om, threads=th)
                        run = Run(Setup(g, base.capsules, base.masks, st), drive.swing_walk_clip(), loop=True,
                                  settle_s=1.0, lead_in_s=1.0)
                        name = f"this tree, soft_every {se}" + (
                            f", {n} sub, sor {om:g}, {th}" if len(subs) * len(sors) * len(threads) > 1 else "")
                        contenders.append((name, run, run.solver))
        if args.fine_grid:
            fine = fine_setup(base)
            run = Run(fine, drive.swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
            run.garment = fine.garment
            contenders.append(("this tree, 5,800-vertex grid", run, run.solver))
        run = Run(base, drive.swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
        oldsol = old.Solver(g, base.masks, old.Settings(), start=run.solver.x.copy(), pins0=run.solver.pins.copy(),
                            caps0=run.solver.caps.copy())
        run.solver = oldsol
        contenders.insert(0, (f"{args.against} (before)", run, oldsol))
        stats = {name: [0.0, 0.0, [], [], True] for name, _, _ in contenders}
        for _, r, _ in contenders:          # compile, and leave the settling behind
            while r.time < 0.0:
                r.step()
        done = 0
        while done < args.steps:
            for name, r, sol in contenders:
                for _ in range(10):
                    pins, caps = r.tracks(r.k + 1)
                    t0, c0 = time.perf_counter(), time.thread_time()
                    sol.step(pins, caps)
                    stats[name][0] += time.thread_time() - c0
                    stats[name][1] += time.perf_counter() - t0
                    r.k += 1
                s = measure.thread_strain(sol.x, getattr(r, "garment", g))
                stats[name][2].append(np.percentile(s, 99))
                stats[name][3].append(s.max())
                stats[name][4] &= sol.x.shape == oldsol.x.shape and bool(np.array_equal(sol.x, oldsol.x))
            done += 10
    print(f"{g.n_vertices} vertices, {len(g.constraints.rest)} constraints, {base.settings.substeps} substeps, "
          f"{done} steps each, interleaved")
    ref = None
    for name, (cpu, wall, p99, mx, same) in stats.items():
        ms = 1000 * cpu / done
        ref = ref or ms
        print(f"{name:40s}: {ms:7.2f} ms/step CPU ({1000 * wall / done:7.2f} wall) = {ms / (1000 / 60):.3f} of a "
              f"60 Hz frame, x{ref / ms:.2f} vs before; stretch p99 {100 * max(p99):.2f} %  max {100 * max(mx):.2f} %; "
              f"same bits as before: {'yes' if same else 'no'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
