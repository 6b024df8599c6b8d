"""The TypeScript solver (viewer/src/cloth/solver.ts) against the Python reference: the
default costume over 200 steps of the scripted motion, bundled for node with the viewer's
own bundler (rolldown, which vite ships), replayed from the exported case."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from takigi.cloth.drive import swing_walk_clip
from takigi.cloth.session import Run, default_setup, export_case

ROOT = Path(__file__).resolve().parents[2]
ROLLDOWN = ROOT / "viewer" / "node_modules" / ".bin" / "rolldown"
STEPS = 200


def bundle_solver(out: Path) -> Path:
    """viewer/src/cloth/solver.ts as one ES module for node."""
    if shutil.which("node") is None or not ROLLDOWN.exists():
        pytest.skip("node and the viewer's npm packages (viewer/node_modules) are needed: `make` installs them")
    target = out / "solver.mjs"
    subprocess.run([str(ROLLDOWN), str(ROOT / "viewer/src/cloth/solver.ts"), "--format", "esm", "--platform", "node",
                    "--file", str(target)], check=True, capture_output=True, cwd=ROOT / "viewer")
    return target


def replay(tmp_path: Path, case: dict) -> dict:
    solver = bundle_solver(tmp_path)
    (tmp_path / "case.json").write_text(json.dumps(case))
    subprocess.run(["node", str(ROOT / "tests/cloth/replay.mjs"), str(solver), str(tmp_path / "case.json"),
                    str(tmp_path / "out.json")], check=True, capture_output=True)
    return json.loads((tmp_path / "out.json").read_text())


def test_typescript_solver_agrees_with_python_after_200_steps(tmp_path):
    run = Run(default_setup(), swing_walk_clip(), settle_s=0.0, lead_in_s=0.5)
    case = export_case(run, STEPS)
    start = run.solver.x.copy()
    for _ in range(STEPS):
        run.step()
    ts = np.array(replay(tmp_path, case)["positions"]).reshape(-1, 3)
    moved = np.linalg.norm(run.solver.x - start, axis=1).max()
    assert moved > 0.05                        # the motion moved the cloth, so agreement means something
    assert np.all(np.isfinite(ts))
    print(f"200 steps: max |TS - Python| {np.abs(ts - run.solver.x).max():.3g} m")
    assert np.abs(ts - run.solver.x).max() <= 1e-4


# settings whose branches the default case does not take in the port:
# soft_every = 2 (shear and bend every other substep, solver.py): the port takes it from the
#   exported settings (softEvery) and the model's softRange;
# threads = 'lines' (each warp and weft thread solved as one tridiagonal system, solver.py's
#   _lines): the port's solveLines, from the model's threadRange, lineStart and lineK;
# cull_slack = 0 (every capsule of the vertex's group tested every substep): the port's general
#   collision path (collideAny), which the default's culled path with at most 31 capsules
#   (collideOneWord) does not take
NON_DEFAULT = {"soft_every_2": ({"soft_every": 2}, lambda c: c["settings"]["softEvery"] == 2
                                and len(c["model"]["softRange"]) == 2),
               "no_capsule_culling": ({"cull_slack": 0.0}, lambda c: c["settings"]["cullSlack"] == 0.0),
               "thread_lines": ({"threads": "lines"},
                                lambda c: 0 < len(c["model"]["lineK"])
                                <= c["model"]["threadRange"][1] - c["model"]["threadRange"][0])}


@pytest.mark.parametrize("name", sorted(NON_DEFAULT))
def test_typescript_solver_agrees_with_python_with_other_settings(tmp_path, name):
    import dataclasses

    from takigi.cloth.session import Setup
    change, exported = NON_DEFAULT[name]
    base = default_setup()
    setup = Setup(base.garment, base.capsules, base.masks, dataclasses.replace(base.settings, **change))
    run = Run(setup, swing_walk_clip(), settle_s=0.0, lead_in_s=0.5)
    case = export_case(run, 60)
    assert exported(case)
    start = run.solver.x.copy()
    for _ in range(60):
        run.step()
    ts = np.array(replay(tmp_path, case)["positions"]).reshape(-1, 3)
    assert np.linalg.norm(run.solver.x - start, axis=1).max() > 0.01
    print(f"{name}, 60 steps: max |TS - Python| {np.abs(ts - run.solver.x).max():.3g} m")
    assert np.abs(ts - run.solver.x).max() <= 1e-4
