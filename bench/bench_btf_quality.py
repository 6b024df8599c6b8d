"""Quality of the multi-resolution BTF on the simulated kinran swatch (issue 4, "must show").

Methods: naive parameter averaging (the trilinear-mipmap baseline), K = 1 (LEAN moment
matching), K = 2 with mass weights (the literal hierarchical EM), K = 2 and K = 3 with
peak-height weights (takigi.btf's default for K >= 2, docs/btf.md).

Chain: virtual gonioreflectometer (takigi.sim) -> observations -> the real fit
(takigi.fit.fit, beckmann) -> pyramids -> relative L2 error per level against the footprint
mean of the fitted level 0 (takigi.btf.quality).

The observations come from the capture path (simulate a capture folder of 8-bit exposure
brackets, HDR merge, observation store; --chain capture, the default when available) or
from the simulator's noise-free renderer wrapped by takigi.capture.from_arrays (--chain
arrays); the script prints which. The fitted material is cached under
out/cache/btf_quality/ (delete it to refit).

    python bench/bench_btf_quality.py [--size 128] [--lights-theta-step 3] [--lights-phi-step 5]
                                      [--chain capture|arrays] [--plot PNG] [--fig6 PNG] [--quick]

The default (128 x 128, the paper's full protocol) takes ~15 minutes the first time on 2
shared cores (simulate + merge ~6 min, fit ~6 min, metric ~5 min); later runs reuse the
fitted material (~5 min). --quick: 32 x 32, reduced protocol, ~1 minute.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def protocol(theta_step: float, phi_step: float, theta_max: float = 87.0):
    """OGM-like light directions (paper section 3.1: theta 0..87 step 3, phi step 5), reduced."""
    from takigi.frames import dir_from_angles_deg
    th = np.arange(0.0, theta_max + 1e-9, theta_step)
    dirs = [dir_from_angles_deg(0.0, 0.0)]
    for t in th[1:]:
        for p in np.arange(0.0, 360.0 - 1e-9, phi_step):
            dirs.append(dir_from_angles_deg(t, p))
    return np.array(dirs)


def _capture_chain_available() -> bool:
    try:
        import takigi.capture.merge  # noqa: F401
        import takigi.capture.store  # noqa: F401
        import takigi.sim.capture  # noqa: F401
        return True
    except ImportError:
        return False


def fitted_kinran(size: int, seed: int, theta_step: float, phi_step: float, cache: Path, chain: str):
    """The fitted level 0 (cached): chain "capture" = simulate a capture folder (images,
    white references, manifest) -> HDR merge -> observation store -> fit; chain "arrays" =
    the simulator's noise-free reflectance -> from_arrays -> fit."""
    from takigi.material_io import read_material, write_material_files
    # 2: fits since the noise estimate (issue 23): arrays without variance get their lobes
    key = hashlib.sha1(json.dumps([size, seed, theta_step, phi_step, chain, 2]).encode()).hexdigest()[:12]
    d = cache / f"kinran_{size}_{chain}_{key}"
    if (d / "material.exr").exists() and (d / "chain.json").exists():
        return read_material(d), json.loads((d / "chain.json").read_text())
    from takigi.fit import fit
    t0 = time.perf_counter()
    if chain == "capture":
        from takigi.capture.merge import merge_capture
        from takigi.capture.protocol import ogm_protocol
        from takigi.capture.store import open_store
        from takigi.sim.capture import simulate_capture
        proto = ogm_protocol(theta_step_deg=theta_step, phi_step_deg=phi_step)
        folder = simulate_capture(cache / f"capture_{size}_{key}", kind="kinran", size=size, seed=seed,
                                  protocol=proto, quiet=True)
        store = merge_capture(folder, cache / f"store_{size}_{key}.zarr", quiet=True)
        capture = open_store(store)
        n_lights = len(proto)
        path = "sim.simulate_capture -> capture.merge_capture -> capture.open_store -> fit.fit(beckmann)"
    else:
        from takigi.capture import from_arrays
        from takigi.sim import noise_free, simulate_swatch
        sw = simulate_swatch("kinran", size=size, seed=seed)
        lights = protocol(theta_step, phi_step)
        capture = from_arrays(noise_free(sw, lights), lights)
        n_lights = len(lights)
        path = "sim.noise_free -> capture.from_arrays -> fit.fit(beckmann)"
    t1 = time.perf_counter()
    m = fit(capture, model="beckmann", quiet=True)
    t2 = time.perf_counter()
    info = {"path": path, "lights": int(n_lights), "size": size, "seed": seed,
            "simulate_s": t1 - t0, "fit_s": t2 - t1}
    write_material_files(d, m)
    (d / "chain.json").write_text(json.dumps(info, indent=1))
    if chain == "capture":      # the fitted material is the cache; the images and store are large
        import shutil
        shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(store, ignore_errors=True)
    return read_material(d), info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=128, help="swatch size in texels (default 128)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lights-theta-step", type=float, default=3.0,
                    help="degrees (default 3, the paper's OGM protocol: 2,160 lights)")
    ap.add_argument("--lights-phi-step", type=float, default=5.0, help="degrees (default 5, the paper's)")
    ap.add_argument("--eval-lights", type=int, default=512, help="Fibonacci lights of the metric (x 7 views)")
    ap.add_argument("--cache", default=str(ROOT / "out" / "cache" / "btf_quality"))
    ap.add_argument("--plot", default=None, help="write the error plot (PNG) here")
    ap.add_argument("--fig6", default=None, help="write the figure-6 plot (PNG, level 3) here")
    ap.add_argument("--chain", choices=("capture", "arrays"), default=None,
                    help="how level 0's observations are made (default: capture if takigi.capture has the "
                         "merge and takigi.sim the capture writer, else arrays)")
    ap.add_argument("--quick", action="store_true", help="small run for a smoke test (size 32, 128 eval lights)")
    args = ap.parse_args(argv)
    if args.quick:
        args.size, args.eval_lights = 32, 128
        args.lights_theta_step, args.lights_phi_step = 6.0, 10.0
    from takigi.btf import build_pyramid, naive_pyramid
    from takigi.btf.quality import (coarse_mask, format_table, median_errors, plausible_texels, pooled_errors,
                                    texel_sums, truth_btf)
    chain = args.chain or ("capture" if _capture_chain_available() else "arrays")
    mat, info = fitted_kinran(args.size, args.seed, args.lights_theta_step, args.lights_phi_step, Path(args.cache),
                              chain)
    print(f"level 0: simulated kinran {args.size}x{args.size}, {info['lights']} lights, via {info['path']}")
    print(f"         (simulate {info['simulate_s']:.1f} s, fit {info['fit_s']:.1f} s; cached in {args.cache})")
    t = time.perf_counter()
    methods = {"naive": naive_pyramid(mat), "K=1 LEAN": build_pyramid(mat, lobes=1, weighting="mass"),
               "K=2 mass": build_pyramid(mat, lobes=2, weighting="mass"),
               "K=2": build_pyramid(mat, lobes=2, weighting="peak"),
               "K=3": build_pyramid(mat, lobes=3, weighting="peak")}
    tb = time.perf_counter() - t
    levels = [lv for lv in (1, 2, 3, 4) if lv < len(methods["K=2"].levels)]
    t = time.perf_counter()
    valid = plausible_texels(mat)
    num, den = texel_sums(truth_btf(mat), methods, levels, n_lights=args.eval_lights)   # level 0 = every fitted lobe
    keep = coarse_mask(valid, levels, methods["K=2"].sizes)
    err = pooled_errors(num, den, keep)
    err_all = pooled_errors(num, den)
    med = median_errors(num, den)
    te = time.perf_counter() - t
    print(f"pyramids built in {tb:.2f} s; metric over {args.eval_lights} lights x 7 views in {te:.1f} s")
    print()
    kept = {lv: float(np.mean(keep[lv])) for lv in levels}
    print(f"relative L2 error of each level's reflectance against the footprint mean of level 0,")
    print(f"over coarse texels whose footprint has only plausible level-0 lobes (mass <= 2 mirrors;")
    print(f"{int((~valid).sum())} of {valid.size} level-0 texels implausible; coarse texels kept: "
          + ", ".join(f"level {lv} {100 * kept[lv]:.0f}%" for lv in levels) + ")")
    print(format_table(err, baseline="naive"))
    print()
    print("the same over all texels (dominated by the implausible lobes' huge values)")
    print(format_table(err_all, baseline="naive"))
    print()
    print("median over all coarse texels of each texel's relative L2 error")
    print(format_table(med, baseline="naive"))
    print()
    print("methods: naive = box-filtered parameter maps (trilinear mipmap); K=1 LEAN = moment matching;")
    print("K=2 mass = hierarchical EM with mass weights (literal); K=2, K=3 = EM with peak-height weights (default)")
    ok = True
    for name in ("K=2", "K=2 mass"):
        for lv in (2, 3):
            if lv in err[name]:
                a = err[name][lv] <= 0.5 * err["naive"][lv]
                b = err[name][lv] < err["K=1 LEAN"][lv]
                print(f"{name:8s} level {lv}: <= 0.5 x naive: {'yes' if a else 'NO'} "
                      f"({err[name][lv] / err['naive'][lv]:.3f}); < K=1 LEAN: {'yes' if b else 'NO'}")
                if name == "K=2":
                    ok &= a and b
    if args.plot:
        from takigi.plots.btf import plot_errors
        plot_errors(err, args.plot, median=med, title="kinran (simulated, fitted)")
        print(f"plot: {args.plot}")
    if args.fig6:
        from takigi.plots.btf import plot_slope_distribution
        plot_slope_distribution(methods["K=2"], 3, None, args.fig6)
        print(f"figure 6: {args.fig6}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
