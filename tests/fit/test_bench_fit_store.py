"""bench/bench_fit.py on the texels of an observation store (--store), end to end on a
small simulated capture: both solvers run, the table and the ratio are printed (also with
--one-start and --scipy-multistart), and a store smaller than --size is refused with its name.

The bench runs in this process (its main() with sys.argv set), not in four subprocesses:
each subprocess paid the interpreter, numba's import and the kernels' cache load again
(issue 22, item 8). What it prints is what `python bench/bench_fit.py ...` prints."""

import importlib.util
import sys
from pathlib import Path

import pytest

from takigi.cli import main
from takigi.fit import core

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_fit.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_fit_under_test", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(bench, monkeypatch, capsys, *argv):
    monkeypatch.setattr(sys, "argv", [str(BENCH), *argv])
    monkeypatch.setattr(core, "_multistart", core._multistart)     # --one-start replaces it: restored after
    bench.main()
    return capsys.readouterr().out


def test_bench_fit_on_a_store(tmp_path, bench, monkeypatch, capsys):
    cap, store = tmp_path / "cap", tmp_path / "obs.zarr"
    assert main(["capture", "simulate", str(cap), "--kind", "kikko", "--size", "8", "--theta-step-deg", "10",
                 "--phi-step-deg", "30", "--quiet"]) == 0
    assert main(["capture", "merge", str(cap), str(store), "--quiet"]) == 0
    capsys.readouterr()
    common = ("--store", str(store), "--size", "8", "--scipy-texels", "4", "--repeat", "1")
    out = _run(bench, monkeypatch, capsys, *common)
    takigi_row = next(line for line in out.splitlines() if line.startswith("takigi batched"))
    assert takigi_row.split()[5] == "64"            # the store's 8 x 8 texels
    assert "speed ratio takigi / scipy" in out and "(baseline)" in out
    one = _run(bench, monkeypatch, capsys, *common, "--one-start")
    assert "takigi without its multi-start refits" in one and "speed ratio takigi / scipy" in one
    ms = _run(bench, monkeypatch, capsys, *common, "--scipy-multistart")
    rows = [line for line in ms.splitlines() if line.startswith("scipy ")]
    assert len(rows) == 4 and {r.split()[1] for r in rows} == {"trf", "dogbox"}
    assert ("speed ratio takigi / scipy" in ms) != ("no scipy configuration reached" in ms)
    with pytest.raises(SystemExit, match="obs.zarr: 8 x 8 texels, fewer than --size 16"):
        _run(bench, monkeypatch, capsys, "--store", str(store), "--size", "16")
