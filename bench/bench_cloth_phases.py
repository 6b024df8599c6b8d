"""Where the cloth step's time goes, by phase (docs/cloth.md, 'Order and cost').

    .venv/bin/python bench/bench_cloth_phases.py [--at 0.5] [--reps 200] [--rev 39330b7]

The relaxed default costume on the scripted swing and walk (1 s settling, 1 s lead-in) is
run to --at seconds; from that state the kernel (solver._step) takes the next step --reps
times (the state put back before each), whole and with one phase's inputs emptied: no
constraints, no tethers, no capsules, none of the three. A phase's cost is the whole step's
CPU time less the time without it (the best of 5 groups of reps/5, thread time); what is
left with none of the three is the prediction, pins, velocity update and the per-step setup.
One step from one state, so the collision figure is that state's contacts. --rev: the
kernel of solver.py at that git revision instead (loaded as bench_cloth_step does; before the
constraint schedule it took a scratch array p after v, and no schedule).
"""

from __future__ import annotations

import argparse
import inspect
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

sys.path.insert(0, str(Path(__file__).resolve().parent))

from takigi.cloth import drive, solver as sv  # noqa: E402
from takigi.cloth.session import Run, default_setup  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--at", type=float, default=0.5, help="seconds into the swing and walk")
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--rev", default=None, help="time solver.py's kernel at this git revision")
    args = ap.parse_args(argv)
    kernel = sv._step
    if args.rev:
        from bench_cloth_step import load_old
        with tempfile.TemporaryDirectory() as tmp:
            kernel = load_old(args.rev, Path(tmp))._step
    scheduled = "sched" in inspect.signature(kernel.py_func).parameters
    base = default_setup()
    run = Run(base, drive.swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
    while run.time < args.at:
        run.step()
    sol, s = run.solver, run.solver.settings
    pins, caps = run.tracks(run.k + 1)
    x0, v0 = sol.x.copy(), sol.v.copy()
    i0, f0 = np.zeros(0, np.int32), np.zeros(0)
    full = dict(pairs=sol.pairs, rest=sol.rest, alpha=sol.alpha, sched=sol.sched, tv=sol.tv, ta=sol.ta, tl=sol.tl,
                caps0=sol.caps, caps1=caps, cap_mask=sol.cap_mask)
    no_c = dict(pairs=np.zeros((0, 2), np.int32), rest=f0, alpha=f0, sched=np.zeros(0, np.int64))
    no_t = dict(tv=i0, ta=i0, tl=f0)
    no_k = dict(caps0=np.zeros((0, 7)), caps1=np.zeros((0, 7)), cap_mask=i0)

    def cpu(**kw):
        d = {**full, **kw}
        head = (sol.x, sol.v, sol.w, d["pairs"], d["rest"], d["alpha"], d["sched"]) if scheduled else \
            (sol.x, sol.v, np.empty_like(sol.x), sol.w, d["pairs"], d["rest"], d["alpha"])
        a = (*head, *sol.soft, int(s.soft_every),
             *sol.threads, float(s.sor), d["tv"], d["ta"], d["tl"], sol.group, d["caps0"], d["caps1"], d["cap_mask"],
             sol.pin_idx, sol.pins, pins, *s.gravity, s.drag, s.damping, s.floor_y, s.margin, s.friction,
             s.dt / s.substeps, s.substeps, s.cull_slack)
        groups = []
        for _ in range(5):
            c = 0.0
            for _ in range(max(1, args.reps // 5)):
                sol.x[:], sol.v[:] = x0, v0
                c0 = time.thread_time()
                kernel(*a)
                c += time.thread_time() - c0
            groups.append(c / max(1, args.reps // 5))
        sol.x[:], sol.v[:] = x0, v0
        return 1000 * min(groups)

    whole = cpu()
    rows = [("constraints", whole - cpu(**no_c)), ("tethers", whole - cpu(**no_t)),
            ("capsules", whole - cpu(**no_k)), ("the rest", cpu(**no_c, **no_t, **no_k))]
    K = len(sol.pairs) * s.substeps
    print(f"kernel: {'solver.py at ' + args.rev if args.rev else 'this tree'}; {base.garment.n_vertices} vertices, "
          f"{len(sol.pairs)} constraints, {len(sol.cap_mask)} capsules, "
          f"{s.substeps} substeps; one step at {args.at:g} s of the swing and walk, best of 5 x {args.reps // 5}")
    print(f"{'whole step':12s}: {whole:6.3f} ms CPU")
    for name, ms in rows:
        extra = f" ({1e6 * ms / K:.1f} ns a constraint a substep)" if name == "constraints" else ""
        print(f"{name:12s}: {ms:6.3f} ms ({100 * ms / whole:4.1f} %){extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
