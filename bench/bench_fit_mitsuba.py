"""The fit's accuracy on data that is not the model (issue 23, items 2 and 3; docs/fit.md,
"Accuracy on data that is not the model").

For each woven swatch of the path-traced gonioreflectometer (takigi.sim.weave_geometry:
kinran, shusu, kikko): `takigi capture simulate --renderer mitsuba` (Mitsuba 3 path
tracing through the camera model into 8-bit exposure brackets and white references),
`takigi capture merge`, then the **default** fit, `takigi.fit.fit(open_store(store))`
(no options), and its relighting of the held-out lights (off the protocol's grid, rendered
before the camera at 4x the capture's samples) against the path-traced truth:

- relative RMSE sqrt(sum (R_fit - R_true)^2 / sum R_true^2) overall and per region
  (ground, strips / floats, borders: takigi.sim.mitsuba_render.SwatchRenderer.region_map);
- the truth's own Monte Carlo noise (two half-sample renders), a floor under the error;
- lobes per texel; non-physical lobes (takigi.fit.physical: mass > 2 mirrors, the
  rho_s ~1e14 of reduced protocols), and the error after dropping them;
- the same default fit on the merged reflectance factors as plain arrays without their
  variance, `fit(from_arrays(obs, light_dirs))` (issue 23's new user).

    python bench/bench_fit_mitsuba.py                                  # 16 x 16, theta 6 / phi 10 deg
    python bench/bench_fit_mitsuba.py --kinds kinran --size 16 --theta-step 9 --phi-step 15
    python bench/bench_fit_mitsuba.py --theta-step 3 --phi-step 5      # the full OGM protocol (slow)
    python bench/bench_fit_mitsuba.py --noise --size 16                # Monte Carlo noise and time per render

Captures are kept under --workdir (reused when their settings match) and merged again on
every run; a line per swatch is appended to --log with the command and the commit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

TARGET = 0.06


def run_kind(kind, a, work: Path) -> dict:
    from takigi.capture.merge import merge_capture
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.store import open_store
    from takigi.fit import fit
    from takigi.fit.physical import drop_nonphysical
    from takigi.sim.mitsuba_accuracy import heldout_errors
    from takigi.sim.mitsuba_capture import load_heldout, simulate_mitsuba_capture

    tag = f"{kind}_{a.size}_t{a.theta_step:g}_p{a.phi_step:g}_spp{a.spp}_h{a.heldout}x{a.heldout_spp}_s{a.seed}"
    cap, store = work / tag, work / f"{tag}.zarr"
    t_sim = t_merge = 0.0
    if not (cap / "manifest.json").is_file():
        t = time.perf_counter()
        simulate_mitsuba_capture(cap, kind=kind, size=a.size, seed=a.seed,
                                 protocol=ogm_protocol(a.theta_step, a.phi_step), spp=a.spp,
                                 n_heldout=a.heldout, heldout_spp=a.heldout_spp, quiet=a.quiet)
        t_sim = time.perf_counter() - t
    # merged every run (seconds): the merge's noise model is part of what the fit is judged on
    t = time.perf_counter()
    merge_capture(cap, store, quiet=a.quiet, resume=False)
    t_merge = time.perf_counter() - t
    obs = open_store(store)
    t = time.perf_counter()
    mat = fit(obs, quiet=a.quiet)
    t_fit = time.perf_counter() - t
    truth = load_heldout(cap / "heldout.npz")
    e = heldout_errors(mat, truth)
    clean, dropped = drop_nonphysical(mat)
    e["overall_after_drop"] = heldout_errors(clean, truth)["overall"] if dropped.any() else e["overall"]
    # issue 23's new user: the merged reflectance factors as arrays, without their variance
    from takigi.capture import from_arrays
    o, _ = obs.read_tile(0, obs.shape[1], 0, obs.shape[2])
    e["overall_from_arrays"] = heldout_errors(fit(from_arrays(o, obs.light_dirs), quiet=True), truth)["overall"]
    s = mat.metadata.get("summary", {})
    e.update(kind=kind, lights=int(obs.shape[0]), seconds={"simulate": round(t_sim, 1), "merge": round(t_merge, 1),
                                                            "fit": round(t_fit, 1)},
             median_chi2=s.get("median_chi2"), median_relative_rmse=s.get("median_relative_rmse"),
             simulation=json.loads((cap / "simulation.json").read_text()).get("heldout"))
    return e


def noise_table(a) -> list[str]:
    """Monte Carlo noise of one render against spp, per swatch and region: the relative RMS
    difference of two renders with different seeds, / sqrt(2) (the noise of one), at
    theta 30, phi 20 deg; and the seconds per render."""
    import numpy as np
    from takigi.frames import dir_from_angles_deg
    from takigi.sim.mitsuba_render import SwatchRenderer
    from takigi.sim.weave_geometry import build
    rows = ["swatch | spp | s per render | noise all | " + " | ".join(("ground", "feature", "borders"))]
    l = dir_from_angles_deg(30.0, 20.0)
    for kind in a.kinds:
        r = SwatchRenderer(build(kind, a.size, a.seed), spp=16)
        region, _ = r.region_map()
        for spp in (16, 64, 256, 1024):
            t = time.perf_counter()
            x = r.render(l, seed=1, spp=spp).astype(np.float64)
            dt = time.perf_counter() - t
            y = r.render(l, seed=2, spp=spp).astype(np.float64)
            d2 = (x - y) ** 2 / 2
            rel = lambda m: float(np.sqrt(d2[m].sum() / (x[m] ** 2).sum())) if m.any() else float("nan")  # noqa: E731
            cells = [rel(region == k) for k in range(3)]
            rows.append(f"{kind} | {spp} | {dt:.3f} | {rel(np.ones_like(region, bool)):.4f} | "
                        + " | ".join(f"{c:.4f}" for c in cells))
    return rows


def _code_state() -> str:
    """The commit measured, and whether the fit's or the simulator's files differ from it."""
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src/takigi/fit", "src/takigi/sim"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "not a git checkout"
    return f"{head}{' + uncommitted fit/sim changes' if dirty else ''}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kinds", nargs="+", default=["kinran", "shusu", "kikko"])
    p.add_argument("--size", type=int, default=16)
    p.add_argument("--theta-step", type=float, default=6.0)
    p.add_argument("--phi-step", type=float, default=10.0)
    p.add_argument("--spp", type=int, default=256)
    p.add_argument("--heldout", type=int, default=48)
    p.add_argument("--heldout-spp", type=int, default=1024)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", default="out/bench_mitsuba")
    p.add_argument("--log", default="bench/results/fit_mitsuba.txt")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--noise", action="store_true", help="only the Monte Carlo noise table (noise_table)")
    a = p.parse_args(argv)
    from takigi.sim.mitsuba_accuracy import format_errors
    work = Path(a.workdir)
    work.mkdir(parents=True, exist_ok=True)
    cmd = "python bench/bench_fit_mitsuba.py " + " ".join(sys.argv[1:] if argv is None else argv)
    lines = [f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  {cmd}  (code: {_code_state()})"]
    if a.noise:
        lines += noise_table(a)
        print("\n".join(lines[1:]))
    for kind in ([] if a.noise else a.kinds):
        e = run_kind(kind, a, work)
        line = (f"{kind} {a.size}x{a.size}, {e['lights']} lights (theta {a.theta_step:g} / phi {a.phi_step:g} deg), "
                f"{a.spp} spp, {a.heldout} held-out lights at {a.heldout_spp} spp: " + format_errors(e)
                + f"; after dropping non-physical lobes {e['overall_after_drop']:.4f}; from_arrays without "
                f"variance {e['overall_from_arrays']:.4f}; fit summary median "
                f"chi2 {e['median_chi2']:.3g}, median relative RMSE {e['median_relative_rmse']:.4f}; target "
                f"<= {TARGET}: {'met' if e['overall'] <= TARGET else 'NOT met'}; seconds {e['seconds']}")
        print(line, flush=True)
        lines.append(line)
    log = Path(a.log)
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as f:
        f.write("\n".join(lines) + "\n\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
