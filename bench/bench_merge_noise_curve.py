"""A recovered response's own error in the merge's variances, on small and larger captures
(issue 23, item 4; docs/capture.md "Noise calibration").

Simulated captures (takigi.sim, kinran) through two 8-bit cameras unknown to the merge
(`camera.response: "recover"`): the log-like curve of tests/capture/test_response_ml.py
(z = 255 ln(1 + 30 x) / ln(1 + 30), 12k e- well, 8 e- read) and the simulator's own sRGB
camera (20k e- well, 5 e- read); each merged three ways:

- before: the ML-refined curve, no term for its own error (the merge before the curve's
  covariance and bootstrap bias correction: `recover_response(bootstrap=0)`, no curve_var);
- after: the default (curve bias-corrected by parametric bootstrap where the capture has
  few pixels, its ML covariance's diagonal in every sample's variance);
- true: the true curve given as a response file (the rest of the noise model's reference).

Prints median |R - T| / sd over unsaturated observations with T > 1e-3 (0.674 for a unit
Gaussian; the issue's band 0.607-0.741), the bootstrap refits used, the curve's error
(median |x / x_true - 1| over codes 10..245, one scale per channel) and the merge's CPU
time (process time, this process's threads) before / after.

    python bench/bench_merge_noise_curve.py            # the table of bench/results/merge_noise_curve.md
    python bench/bench_merge_noise_curve.py --small    # only the rows with bootstrap refits
    python bench/bench_merge_noise_curve.py --cost     # CPU time of one default material's merge (cotton)
    python bench/bench_merge_noise_curve.py --only log:16:3 srgb:24:5   # some rows (camera:size:seed)
    python bench/bench_merge_noise_curve.py --white    # the white reference's smoothing alone, and its cost
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

ROWS = [  # camera, size, (theta step, phi step), seeds
    ("log", 24, (30, 60), (3, 4, 5, 6)),
    ("log", 16, (15, 30), (3,)),
    ("log", 32, (15, 30), (3, 4)),
    ("srgb", 24, (30, 60), (3, 5)),
    ("srgb", 32, (15, 30), (3,)),
]


def _cameras():
    from takigi.capture.response import srgb_table
    from takigi.sim.camera import Camera, LogCurveCamera

    log = LogCurveCamera()
    return {"log": (log, log.inverse_response(np.arange(256))), "srgb": (Camera(), srgb_table()[:, 0])}


def _merge(mg, m, out, mode, true_file):
    from takigi.capture.store import open_store
    real = mg.recover_response
    if mode == "true":
        m.camera["response"] = {"file": str(true_file)}
    elif mode == "before":
        mg.recover_response = lambda m, **kw: (real(m, **{**kw, "return_var": False, "bootstrap": 0}), None)
    t = time.process_time()
    try:
        st = mg.merge_capture(m, out, dtype="float32", quiet=True)
    finally:
        mg.recover_response = real
    return st, time.process_time() - t, open_store(st).metadata


def table():
    from takigi.capture import merge as mg
    from takigi.capture.manifest import load_manifest
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.response import ML_PIXELS, bootstrap_count
    from takigi.capture.store import open_store
    from takigi.sim import noise_free, simulate_swatch
    from takigi.sim.capture import simulate_capture

    cams = _cameras()
    d = Path(tempfile.mkdtemp())
    print("| camera | size | lights | seed | bootstrap refits | curve error before / after | "
          "median abs(R-T)/sd before | after | true curve | merge CPU s before / after |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for cam_name, size, (th, ph), seeds in ROWS:
        cam, x_true = cams[cam_name]
        tf = d / f"{cam_name}.json"
        tf.write_text(json.dumps({"table": np.repeat(x_true[:, None], 3, 1).tolist()}))
        for seed in seeds:
            cap = d / f"{cam_name}{size}_{th}_{seed}"
            sw = simulate_swatch("kinran", size, seed=seed)
            simulate_capture(cap, swatch=sw, protocol=ogm_protocol(th, ph), camera=cam, response="recover",
                             quiet=True)
            m0 = load_manifest(cap)
            T = noise_free(sw, m0.light_dirs, m0.view_dirs)
            res = {}
            for mode in ("before", "after", "true"):
                st, cpu, meta = _merge(mg, load_manifest(cap), d / f"{cap.name}{mode}.zarr", mode, tf)
                o = open_store(st)
                obs, var = o.read_tile(0, o.shape[1], 0, o.shape[2])
                ok = np.isfinite(var) & (T > 1e-3)
                z = float(np.median(np.abs(obs[ok] - T[ok]) / np.sqrt(var[ok])))
                err = None
                if meta["response"] is not None and mode != "true":
                    zz = np.arange(10, 246)
                    r = np.asarray(meta["response"])[zz] / x_true[zz][:, None]
                    err = float(np.median(np.abs(r / np.median(r, axis=0) - 1)))
                res[mode] = (z, cpu, err)
            n_boot = bootstrap_count(min(size * size * min(48, len(m0.stacks)), ML_PIXELS))
            print(f"| {cam_name} | {size} x {size} | {len(m0.stacks)} | {seed} | {n_boot} | "
                  f"{res['before'][2]:.2%} / {res['after'][2]:.2%} | {res['before'][0]:.3f} | "
                  f"**{res['after'][0]:.3f}** | {res['true'][0]:.3f} | "
                  f"{res['before'][1]:.1f} / {res['after'][1]:.1f} |", flush=True)


def cost():
    """CPU time of the merge of one default material (takigi.scene.materials: cotton 16 x 16,
    the full OGM protocol), before (no curve term) and after, interleaved, best of 2."""
    from takigi.capture import merge as mg
    from takigi.capture.manifest import load_manifest
    from takigi.capture.protocol import ogm_protocol
    from takigi.scene.materials import PROTOCOL, WEAVES
    from takigi.sim.capture import simulate_capture

    d = Path(tempfile.mkdtemp())
    cap = simulate_capture(d / "cap", kind="cotton", size=WEAVES["cotton"]["size"], seed=0,
                           protocol=ogm_protocol(PROTOCOL["theta_step_deg"], PROTOCOL["phi_step_deg"],
                                                 PROTOCOL["theta_max_deg"]), quiet=True)
    best = {"before": np.inf, "after": np.inf}
    for rep in range(2):
        for mode in ("before", "after"):
            _, cpu, meta = _merge(mg, load_manifest(cap), d / f"{mode}{rep}.zarr", mode, None)
            best[mode] = min(best[mode], cpu)
            print(f"{mode} run {rep}: {cpu:.1f} s CPU", flush=True)
    n = WEAVES["cotton"]["size"]
    print(f"cotton {n} x {n}, {len(load_manifest(cap).stacks)} lights: "
          f"merge CPU best of 2 before {best['before']:.1f} s, after {best['after']:.1f} s "
          f"({best['after'] / best['before'] - 1:+.1%})")


def _plain_smoothing(ew, varw, s, rel):
    """The white's smoothing before merge.smooth_white: a Gaussian (mode "nearest") and its
    variance scaled by 1 / (4 pi s^2) throughout."""
    from scipy.ndimage import gaussian_filter
    e = np.stack([gaussian_filter(ew[..., c], s, mode="nearest") for c in range(3)], -1)
    rvw = rel * e * e
    return e, np.where(np.isfinite(varw), (varw - rvw) / (4 * np.pi * s * s) + rvw, np.inf).astype(np.float32)


def white():
    """The white references of a log-camera capture (kinran, 72 lights), merged with the true
    curve and smoothed at 3 px, against the simulator's truth (lamp fall-off x vignetting):
    the mean relative error over lights (the smoothing's bias) and its spread over lights against
    the rms relative sd each method returns, at the centre, an edge's middle and a corner; then the CPU time of
    smoothing one 3888 x 2529 frame (best of 3)."""
    from takigi.capture import merge as mg
    from takigi.capture.manifest import load_manifest
    from takigi.capture.protocol import ogm_protocol
    from takigi.sim import simulate_swatch
    from takigi.sim.capture import simulate_capture

    cam, x_true = _cameras()["log"]
    s = 3.0
    methods = {"plain Gaussian": _plain_smoothing, "smooth_white": mg.smooth_white}
    print("| size | smoothing | where | mean error | sd over lights | sd / sd returned |")
    print("|---|---|---|---|---|---|")
    for size in (16, 32):
        cap = Path(tempfile.mkdtemp()) / "cap"
        sw = simulate_swatch("kinran", size, seed=3)
        simulate_capture(cap, swatch=sw, protocol=ogm_protocol(15, 30), camera=cam, response="recover", quiet=True)
        m = load_manifest(cap)
        sensor = mg._sensor(m, np.repeat(x_true[:, None], 3, 1))
        res = {k: ([], []) for k in methods}
        for st in m.stacks:
            wc = mg._read_checked(st.white, None, m.camera)
            ew, varw, _, _ = mg.merge_frames([wc], [st.white.exposure_s], sensor)
            truth = (m.white_reference["reflectance"] * st.light_dir[2] * cam.white_rate_e_per_s
                     * cam.falloff(st.light_dir, size, size, sw.size_m)[..., None] * np.ones((1, 1, 3)))
            for k, f in methods.items():
                e, v = f(ew, varw, s, 0.0)
                res[k][0].append(e / truth - 1)
                res[k][1].append(v / truth ** 2)
        for k, (rel, rv) in res.items():
            rel, rv = np.asarray(rel), np.asarray(rv)
            for name, (i, j) in {"centre": (size // 2, size // 2), "edge middle": (0, size // 2),
                                 "corner": (0, 0)}.items():
                print(f"| {size} x {size} | {k} | {name} | {rel[:, i, j].mean():+.3%} | {rel[:, i, j].std():.3%} | "
                      f"{rel[:, i, j].std() / np.sqrt(rv[:, i, j].mean()):.2f} |", flush=True)
    rng = np.random.default_rng(0)
    ew = (1e5 * (1 + 0.01 * rng.standard_normal((2529, 3888, 3)))).astype(np.float32)
    varw = np.full(ew.shape, 1e6, np.float32)
    for k, f in methods.items():
        best = np.inf
        for _ in range(3):
            t = time.process_time()
            f(ew, varw, s, 1e-5)
            best = min(best, time.process_time() - t)
        print(f"{k}: one 3888 x 2529 white, CPU {best:.2f} s (best of 3)", flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--cost", action="store_true", help="CPU time of one default material's merge instead")
    ap.add_argument("--small", action="store_true", help="only the rows with bootstrap refits (24 x 24, 16 x 16)")
    ap.add_argument("--white", action="store_true", help="the white reference's smoothing alone, and its cost")
    ap.add_argument("--only", nargs="+", default=None, metavar="CAMERA:SIZE:SEED", help="only these rows")
    a = ap.parse_args()
    if a.only:
        want = [(c, int(n), int(sd)) for c, n, sd in (o.split(":") for o in a.only)]
        ROWS[:] = [(c, n, p, tuple(sd for sd in seeds if (c, n, sd) in want)) for c, n, p, seeds in ROWS]
        ROWS[:] = [r for r in ROWS if r[3]]
    if a.small:
        ROWS[:] = [r for r in ROWS if r[1] < 32]
    t0 = time.perf_counter()
    cost() if a.cost else white() if a.white else table()
    print(f"\n{time.perf_counter() - t0:.0f} s wall")
