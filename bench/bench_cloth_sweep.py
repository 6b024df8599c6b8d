"""One constraint sweep of the cloth step, by order and layout (docs/cloth.md, 'The same
sweep, cheaper').

    .venv/bin/python bench/bench_cloth_sweep.py [--at 0.5] [--passes 16] [--blocks 16,64,256,1024]

From a state of the relaxed default costume on the scripted swing and walk (--at seconds;
p = x + h v), --passes sweeps over its 13,416 constraints, timed (thread time, best of 3):
- plain: the sweep as the kernel ran it before solver.schedule, in the solver's order,
  p, x and w in separate (V, 3) and (V,) arrays;
- plain, scheduled: the same code in solver.schedule's order (whole pass as one block, and
  blocks of --blocks);
- kernel: solver._sweep itself on the packed rows, in the schedule's order (as _step runs it).
Each prints ns a constraint a pass and whether its positions are the plain sweep's bits.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from takigi.cloth import drive, solver as sv  # noqa: E402
from takigi.cloth.session import Run, default_setup  # noqa: E402


@numba.njit(cache=False)
def plain(p, x, w, pairs, rest, gam, inv_den, passes):
    for _ in range(passes):
        for k in range(pairs.shape[0]):
            i = pairs[k, 0]
            j = pairs[k, 1]
            if inv_den[k] == 0.0:
                continue
            dx = p[i, 0] - p[j, 0]
            dy = p[i, 1] - p[j, 1]
            dz = p[i, 2] - p[j, 2]
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            if length < 1e-12:
                continue
            inv_len = 1.0 / length
            rate = (dx * ((p[i, 0] - x[i, 0]) - (p[j, 0] - x[j, 0])) + dy * ((p[i, 1] - x[i, 1]) - (p[j, 1] - x[j, 1]))
                    + dz * ((p[i, 2] - x[i, 2]) - (p[j, 2] - x[j, 2]))) * inv_len
            dl = -((length - rest[k]) + gam[k] * rate) * inv_den[k]
            f = dl * inv_len
            p[i, 0] += w[i] * f * dx
            p[i, 1] += w[i] * f * dy
            p[i, 2] += w[i] * f * dz
            p[j, 0] -= w[j] * f * dx
            p[j, 1] -= w[j] * f * dy
            p[j, 2] -= w[j] * f * dz


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--at", type=float, default=0.5)
    ap.add_argument("--passes", type=int, default=16)
    ap.add_argument("--blocks", default="16,64,256,1024")
    args = ap.parse_args(argv)
    base = default_setup()
    run = Run(base, drive.swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
    while run.time < args.at:
        run.step()
    sol, s = run.solver, run.solver.settings
    h = s.dt / s.substeps
    K = len(sol.pairs)
    gam = sol.alpha * s.damping / h
    wsum = sol.w[sol.pairs[:, 0]] + sol.w[sol.pairs[:, 1]]
    with np.errstate(divide="ignore"):
        inv_den = np.where(wsum == 0.0, 0.0, 1.0 / ((1.0 + gam) * wsum + sol.alpha / (h * h)))
    x = sol.x.copy()
    p0 = x + h * sol.v

    def best(fn):
        ts = []
        for _ in range(3):
            c0 = time.thread_time()
            out = fn()
            ts.append(time.thread_time() - c0)
        return out, 1e9 * min(ts) / (K * args.passes)

    def run_plain(order):
        a = (np.ascontiguousarray(sol.pairs[order]), sol.rest[order].copy(), gam[order].copy(), inv_den[order].copy())
        plain(p0.copy(), x, sol.w, *a, 1)

        def go():
            p = p0.copy()
            plain(p, x, sol.w, *a, args.passes)
            return p
        return best(go)

    def run_kernel(order):
        keep = order[inv_den[order] != 0.0]
        q = np.zeros((len(x), 8))
        q[:, 3:6], q[:, 6] = x, sol.w
        cij = np.ascontiguousarray(8 * sol.pairs[keep], np.uint32)
        cdat = np.ascontiguousarray(np.stack([sol.rest[keep], gam[keep], inv_den[keep]], 1))
        qf = q.reshape(-1)
        sv._sweep(qf, cij, cdat, 0, len(keep))

        def go():
            q[:, :3] = p0
            for _ in range(args.passes):
                sv._sweep(qf, cij, cdat, 0, len(keep))
            return q[:, :3].copy()
        return best(go)

    print(f"{K} constraints, {len(x)} vertices, {args.passes} passes from the state at {args.at:g} s")
    ref, t = run_plain(np.arange(K))
    print(f"{'plain, the solver order':34s}: {t:5.1f} ns a constraint")
    rows = [("plain, scheduled as one block", run_plain(sv.schedule(sol.pairs, len(x), sol.soft, 10 * K)))]
    for b in [int(v) for v in args.blocks.split(",")]:
        rows.append((f"plain, scheduled, block {b}", run_plain(sv.schedule(sol.pairs, len(x), sol.soft, b))))
    rows.append((f"kernel _sweep, block {sv.SCHEDULE_BLOCK}", run_kernel(sol.sched)))
    for name, (out, t) in rows:
        print(f"{name:34s}: {t:5.1f} ns a constraint; same bits as plain: {np.array_equal(out, ref)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
