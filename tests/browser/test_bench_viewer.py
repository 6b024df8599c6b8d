"""bench/bench_viewer.py runs (tiny canvas, one round): the close-up camera really fills the
frame with the costume (the ID pass's share), and the per-pixel ratio is printed as a number.
Timings themselves are the bench's business, never asserted here (docs/viewer.md "Shader cost")."""

from __future__ import annotations

import importlib.util
import math
import re
from pathlib import Path

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]   # the default bundle + ~20-60 s of SwiftShader
BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_viewer.py"


def test_bench_viewer_runs_on_a_tiny_canvas(bundle_dir, capsys):
    spec = importlib.util.spec_from_file_location("bench_viewer", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main([str(bundle_dir), "--width", "64", "--height", "36", "--rounds", "1", "--frames", "1",
                     "--views", "closeup", "--settings", "off"]) == 0
    out = capsys.readouterr().out
    assert "SwiftShader" in out or "renderer:" in out
    row = next(line for line in out.splitlines() if line.startswith("| closeup |"))
    share = float(row.split("|")[2].strip().rstrip("%")) / 100
    assert share > 0.6, row                                      # the costume fills the frame
    m = re.search(r"per-pixel ratio BTF / MeshPhysical, closeup, shadows\+reflection off: (\S+)", out)
    assert m and (math.isfinite(float(m.group(1))) or m.group(1) == "nan"), out
