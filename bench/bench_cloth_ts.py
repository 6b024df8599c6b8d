"""The viewer's cloth step (viewer/src/cloth/solver.ts, V8 in node) against an earlier
revision of the same file and against the Python reference's numba step, one run
(issue 20, "Where it runs"; docs/cloth.md, "The step in the viewer").

    .venv/bin/python bench/bench_cloth_ts.py [--against HEAD] [--steps 120] [--rounds 5]

The case: the default costume over the scripted swing and walk (settle 0, lead-in 0.5 s,
as tests/cloth/test_ts_port.py), `--steps` steps exported by takigi.cloth.session.export_case.
solver.ts of this tree and of `--against` (from git) are bundled for node with the viewer's
rolldown; bench/bench_cloth_ts.mjs steps each over the whole case in interleaved rounds
(CPU time of the node process). The numba step (takigi.cloth.solver, CPU time of this
thread) runs the same steps in rounds before and after the node run. Prints each one's
median and minimum ms a step, the fraction of a 60 Hz frame, the ratio to numba, and
whether every build's positions after the last step are Python's bits (max |TS - Python|).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from takigi.cloth.drive import swing_walk_clip  # noqa: E402
from takigi.cloth.session import Run, default_setup, export_case  # noqa: E402

ROLLDOWN = ROOT / "viewer" / "node_modules" / ".bin" / "rolldown"
FRAME_MS = 1000.0 / 60.0


def bundle(src: Path, out: Path) -> Path:
    subprocess.run([str(ROLLDOWN), str(src), "--format", "esm", "--platform", "node", "--file", str(out)],
                   check=True, capture_output=True, cwd=ROOT / "viewer")
    return out


def numba_rounds(setup, steps: int, rounds: int) -> tuple[list[float], np.ndarray]:
    ms = []
    for _ in range(rounds):
        run = Run(setup, swing_walk_clip(), settle_s=0.0, lead_in_s=0.5)
        k0 = run.k
        tracks = [run.tracks(k0 + i) for i in range(1, steps + 1)]
        t0 = time.thread_time()
        for p, c in tracks:
            run.solver.step(p, c)
        ms.append((time.thread_time() - t0) * 1000.0 / steps)
    return ms, run.solver.x.copy()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", default="HEAD", help="git revision of viewer/src/cloth/solver.ts to compare with")
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    setup = default_setup()
    run = Run(setup, swing_walk_clip(), settle_s=0.0, lead_in_s=0.5)
    case = export_case(run, a.steps)
    numba_rounds(setup, 5, 1)                                    # compile
    load0 = os.getloadavg()[0]
    nb_before, ref = numba_rounds(setup, a.steps, a.rounds)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        (t / "case.json").write_text(json.dumps(case))
        old_src = subprocess.run(["git", "show", f"{a.against}:viewer/src/cloth/solver.ts"], cwd=ROOT, check=True,
                                 capture_output=True, text=True).stdout
        (t / "solver_old.ts").write_text(old_src)
        builds = {"this tree": bundle(ROOT / "viewer/src/cloth/solver.ts", t / "new.mjs"),
                  f"solver.ts at {a.against}": bundle(t / "solver_old.ts", t / "old.mjs")}
        subprocess.run(["node", str(ROOT / "bench/bench_cloth_ts.mjs"), str(t / "case.json"), str(a.rounds),
                        str(t / "out.json"), *map(str, builds.values())], check=True)
        out = json.loads((t / "out.json").read_text())
    nb_after, _ = numba_rounds(setup, a.steps, a.rounds)
    load1 = os.getloadavg()[0]
    nb = nb_before + nb_after
    nb_med = float(np.median(nb))
    print(f"default costume, {a.steps} steps of the swing and walk, {a.rounds} rounds each; load {load0:.1f} -> {load1:.1f}")
    print(f"numba (Python reference): median {nb_med:.2f} ms, min {min(nb):.2f} ms CPU a step "
          f"= {nb_med / FRAME_MS:.2f} of a 60 Hz frame")
    for name, r in zip(builds, out):
        med = float(np.median(r["ms"]))
        diff = np.abs(np.asarray(r["positions"]).reshape(-1, 3) - ref).max()
        print(f"TS {name}: median {med:.2f} ms, min {min(r['ms']):.2f} ms CPU a step = {med / FRAME_MS:.2f} of a "
              f"frame, {med / nb_med:.2f} x numba; max |TS - Python| after {a.steps} steps {diff:.3g} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
