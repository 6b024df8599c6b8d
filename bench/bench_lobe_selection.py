"""Lobe selection with and without a variance (issue 23, item 1; docs/fit.md "Noise level and lobe selection").

Texels of 1, 2 and 3 lobes (takigi.fit.offmodel, a third each), rendered as the model's
own lobes (`--data model`) or with a shadowing factor and a sheen the model lacks
(`--data offmodel`), 1 % relative noise + 5e-4; fitted by `takigi.fit.fit` with the
default options and holdout 0.2, the variance given as: none, right, 10x too small, 10x
too large, a constant 1e-6 (the issue's workaround, `noise="given"`), and none trusted as
unit variance (`noise="given"`: the fit before the noise estimate). Prints per case the
lobe-count confusion (rows: true 1, 2, 3; columns: fitted 1, 2, 3), the share exactly
right, the held-out relative RMSE and the fit time.

    python bench/bench_lobe_selection.py --size 12 --data model offmodel
    python bench/bench_lobe_selection.py --protocol coarse         # 6 x 10 deg grid, 540 lights

`--baseline-src DIR` runs the same cases with another tree's takigi (e.g. `git archive
<commit> src | tar -x -C DIR`), for the code before the noise estimate; the data module is
always this tree's.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _offmodel():
    spec = importlib.util.spec_from_file_location("offmodel", HERE.parent / "src/takigi/fit/offmodel.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(size, data, protocol, seed=1):
    from takigi.capture import from_arrays
    from takigi.fit import fit
    from takigi.fit.synthetic import ogm_light_dirs
    om = _offmodel()
    LD = ogm_light_dirs(6.0, 10.0) if protocol == "coarse" else ogm_light_dirs()
    rng = np.random.default_rng(seed)
    p = om.parameters((size, size), rng)
    obs, var, _ = om.render(p, LD, rng=rng, off_model=data == "offmodel")
    K = p["lobes"]
    has_noise = "noise" in inspect.signature(fit).parameters
    cases = [("none", None, "estimate"), ("right", var, "estimate"), ("10x too small", var / 10, "estimate"),
             ("10x too large", var * 10, "estimate"), ("constant 1e-6, given", np.full_like(var, 1e-6), "given"),
             ("none, given (unit variance)", None, "given")]
    fit(from_arrays(obs[:, :1, :1], LD), quiet=True)        # compile outside the timings
    rows = []
    for name, v, mode in cases:
        kw = {"noise": mode} if has_noise else {}
        if not has_noise and mode == "given" and v is None:
            name = "none (this code)"
        t = time.perf_counter()
        mat = fit(from_arrays(obs, LD, variance=v), holdout=0.2, quiet=True, **kw)
        dt = time.perf_counter() - t
        lc = mat.lobe_count()
        conf = [[int(((K == a) & (lc == b)).sum()) for b in (1, 2, 3)] for a in (1, 2, 3)]
        rows.append({"case": name, "confusion": conf, "exact": float((lc == K).mean()),
                     "holdout": mat.metadata["summary"]["holdout"]["relative_rmse"], "seconds": dt})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=12, help="texels per side (a third of them of each lobe count)")
    ap.add_argument("--data", nargs="+", default=["model", "offmodel"], choices=("model", "offmodel"))
    ap.add_argument("--protocol", default="ogm", choices=("ogm", "coarse"))
    ap.add_argument("--baseline-src", help="another tree's src/ to run the cases with")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    for data in a.data:
        if a.baseline_src:
            env = {**os.environ, "PYTHONPATH": str(Path(a.baseline_src).resolve())}
            out = subprocess.run([sys.executable, __file__, "--size", str(a.size), "--data", data, "--protocol",
                                  a.protocol, "--json"], env=env, check=True, capture_output=True, text=True).stdout
            rows = json.loads(out.strip().splitlines()[-1])
        else:
            rows = run(a.size, data, a.protocol)
        if a.json:
            print(json.dumps(rows))
            continue
        src = a.baseline_src or "this tree"
        print(f"\n{data} lobes, {a.size} x {a.size} texels, protocol {a.protocol}, takigi from {src}\n")
        print("| variance | true 1 -> 1/2/3 | true 2 -> 1/2/3 | true 3 -> 1/2/3 | exact | held-out rel. RMSE | fit s |")
        print("|---|---|---|---|---|---|---|")
        for r in rows:
            c = r["confusion"]
            print(f"| {r['case']} | " + " | ".join("/".join(map(str, row)) for row in c)
                  + f" | {100 * r['exact']:.0f} % | {100 * r['holdout']:.2f} % | {r['seconds']:.1f} |")


if __name__ == "__main__":
    main()
