"""Fit accuracy on the virtual gonioreflectometer (issue 3, "What it must show").

For each swatch (kinran, shusu; 128 x 128 texels by default) of takigi.sim: render the full
OGM protocol (2,160 lights, camera overhead) noise-free (takigi.sim.noise_free: each texel
the mean of its 3 x 3 sub-facets' beckmann lobes), add HDR-merge noise (below), fit
`beckmann` with --holdout 0.2 (fit on 80 % of the lights, index % 5 != 4), and compare with
the simulator's single-lobe ground truth (takigi.sim.single_lobe_truth) on the texels whose
sub-facets form one lobe (truth.single_lobe):

- normal: angle between fitted and true N (degrees)
- rho_d, rho_s: |fit - truth| / |truth| of the RGB vectors
- sigma_x, sigma_y: |fit / truth - 1|, after mapping the fitted lobe to its equivalent
  (psi, sx, sy) == (psi + 90 deg, sy, sx) nearer the truth
- psi: angle difference mod 180 (degrees) where truth sigma_x / sigma_y >= 1.5 (either way)
- relighting: relative RMSE sqrt(sum (R_fit - R_obs)^2 / sum R_obs^2) over all texels on
  the 432 held-out lights (noisy observations; the noise alone contributes ~1 %), and the
  same over the single-lobe texels only (holdout_1lobe), predicted with all fitted lobes
  by the models' numpy reference (takigi.fit.extra_lobes.reference_reflectance)
- lobes: how many texels the fit gave 1, 2, 3 specular lobes (--lobes, docs/fit.md
  "Multi-lobe texels"); with several --lobes values each is fitted on the same data and
  the held-out ratio to the first is printed

Noise model (an HDR merge of the OGM's 6 exposures, each unsaturated pixel's best exposure
giving ~constant relative error over the range, with a shot-noise and a read-noise floor):
    var = (0.01 R)^2 + 2e-5 R + (5e-4)^2       (reflectance-factor units)

    python bench/bench_fit_accuracy.py                # kinran and shusu, 128 x 128
    python bench/bench_fit_accuracy.py --size 48      # quicker
    python bench/bench_fit_accuracy.py --chain capture   # camera images -> HDR merge -> store -> fit
    python bench/bench_fit_accuracy.py --lobes 1 3       # single-lobe baseline and multi-lobe, same data
    python bench/bench_fit_accuracy.py --chain capture --error-floor 0 2e-3 --workdir W   # weights with/without floor
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from takigi.capture.observations import from_arrays
from takigi.fit import fit, holdout_mask
from takigi.fit.extra_lobes import reference_reflectance
from takigi.fit.synthetic import ogm_light_dirs
from takigi.fit.accuracy import hdr_noise as noisy, parameter_errors as errors
from takigi.sim import noise_free, simulate_swatch, single_lobe_truth

TARGETS = {"normal_deg": 2.0, "rho_d": 0.05, "rho_s": 0.05, "sigma_x": 0.10, "sigma_y": 0.10, "psi_deg": 5.0,
           "holdout_rmse": 0.05}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--kinds", nargs="+", default=["kinran", "shusu"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chain", choices=("arrays", "capture"), default="arrays",
                    help="arrays: noise_free + hdr_noise -> from_arrays; capture: the full chain "
                         "sim.simulate_capture (camera model, 6 exposures, 8-bit PNGs) -> "
                         "capture.merge_capture (response recovery, HDR merge) -> zarr store -> fit")
    ap.add_argument("--workdir", default=None,
                    help="where --chain capture writes its folders (default: a temp dir); a complete store "
                         "already there (store_<kind>_<size>.zarr) is reused instead of simulated again")
    ap.add_argument("--error-floor", type=float, nargs="+", default=[None],
                    help="takigi fit --error-floor (default: the fit's); several values: one fit each")
    ap.add_argument("--lobes", type=int, nargs="+", default=[3],
                    help="at most this many lobes per texel (takigi fit --lobes); several values: one fit each")
    args = ap.parse_args()
    ld = ogm_light_dirs()
    rows = []
    for kind in args.kinds:
        rng = np.random.default_rng(args.seed)
        t0 = time.perf_counter()
        sw = simulate_swatch(kind, size=args.size, seed=args.seed)
        truth = single_lobe_truth(sw)
        if args.chain == "arrays":
            R = noise_free(sw, ld)
            obs, var = noisy(R, rng)
            del R
            cap = from_arrays(obs, ld, variance=var)
        else:
            import tempfile
            from pathlib import Path
            from takigi.capture.merge import merge_capture
            from takigi.capture.protocol import ogm_protocol
            from takigi.capture.store import open_store
            from takigi.sim.capture import simulate_capture
            work = Path(args.workdir or tempfile.mkdtemp(prefix="takigi_acc_"))
            proto = ogm_protocol()
            store = work / f"store_{kind}_{args.size}.zarr"
            if store.is_dir():
                print(f"reusing {store}")
            else:
                folder = simulate_capture(work / f"capture_{kind}_{args.size}", kind=kind, size=args.size,
                                          seed=args.seed, protocol=proto, quiet=True, swatch=sw)
                merge_capture(folder, store, quiet=True)
            cap = open_store(store)
            assert np.allclose(cap.light_dirs, ld, atol=1e-6), "protocol order differs from ogm_light_dirs"
            obs, _ = cap.read_tile(0, args.size, 0, args.size)
        t_sim = time.perf_counter() - t0
        for lobes, floor in [(n, f) for f in args.error_floor for n in args.lobes]:
            t0 = time.perf_counter()
            mat = fit(cap, "beckmann", holdout=0.2, quiet=True, lobes=lobes, error_floor=floor)
            t_fit = time.perf_counter() - t0
            e = errors(mat, truth)
            e["holdout_rmse"] = mat.metadata["summary"]["holdout"]["relative_rmse"]
            # the same held-out error restricted to single-lobe texels (what one lobe can represent)
            hm = holdout_mask(len(ld), 0.2)
            sl = truth.single_lobe
            pred = reference_reflectance(mat, ld[hm])[:, sl]
            o = obs[hm][:, sl]
            e["holdout_1lobe"] = float(np.sqrt(np.sum((pred - o) ** 2) / np.sum(o.astype(np.float64) ** 2)))
            # lobe counts over all fitted texels and over the single-lobe texels
            e["_lobes_all"] = mat.metadata["summary"]["lobe_counts"]
            e["_lobes_1lobe"] = np.bincount(mat.lobe_count()[sl], minlength=lobes + 1)[1:].tolist()
            rows.append((kind, lobes, e, t_sim, t_fit, mat.metadata["summary"]))
    print(f"bench_fit_accuracy: {args.size}x{args.size} texels, {len(ld)} lights (fit on 80 %), beckmann, "
          f"chain {args.chain}; medians over single-lobe texels")
    cols = list(TARGETS)
    print(f"{'swatch':8s} {'lobes':>5s} {'texels(1-lobe/aniso)':>21s} " + " ".join(f"{c:>12s}" for c in cols)
          + f" {'holdout_1lobe':>13s}  sim s  fit s")
    print(f"{'target':8s} {'':>5s} {'':>21s} " + " ".join(f"{'<=' + str(TARGETS[c]):>12s}" for c in cols))
    base = {}
    for kind, lobes, e, ts, tf, s in rows:
        floor = s["settings"]["error_floor"]
        vals = " ".join(f"{e[c]:12.4f}" for c in cols) + f" {e['holdout_1lobe']:13.4f}"
        ok = all(e[c] <= TARGETS[c] for c in cols)
        print(f"{kind:8s} {lobes:5d} {str(e['_single']) + '/' + str(e['_aniso']):>21s} {vals}  {ts:5.0f}  {tf:5.0f}  "
              f"{'PASS' if ok else 'FAIL'}  (error floor {floor:g}, conv {s['converged_fraction']:.3f}, "
              f"chi2 {s['median_chi2']:.2f}, "
              f"flags {s['flag_counts']})")
        b = base.setdefault(kind, (lobes, e["holdout_rmse"], tf, floor))
        print(f"{'':8s} {'':5s} lobe counts (1, 2, ...): all texels {list(e['_lobes_all'].values())}, "
              f"single-lobe texels {e['_lobes_1lobe']}"
              + (f"; held-out / first row (lobes={b[0]}, floor {b[3]:g}): {e['holdout_rmse'] / b[1]:.3f}, "
                 f"fit time / first row: {tf / b[2]:.2f}x" if (b[0], b[3]) != (lobes, floor) else ""))


if __name__ == "__main__":
    main()
