"""Fit throughput: takigi's batched LM against scipy.optimize.least_squares per texel.

Both solve the same problem on the same texels (full OGM protocol, 2,160 lights x 3
channels): the single-lobe `beckmann` model (Smith G on, F = 1; takigi's fit with
lobes=1), the same initialisation (takigi.fit.init, colour from the linear solve at the
initial geometry), the same compiled model and analytic Jacobian
(takigi.fit.kernel.model_values for the residuals, kernel.full_model_jacobian for the
Jacobian: the vectorised rows takigi's own LM uses; scipy gets all 11 parameters with
rho >= 0 as bounds, x_scale "jac", default tolerances; both bounded methods, "trf" and
"dogbox", are run and the faster is the baseline), residuals weighted
by 1 / (variance + error_floor^2), fit()'s default. takigi's LM computes its steps' rows and
normal equations in float32 (the same formulas; kernel.lm_texel_mixed) and judges its last
step in float64; scipy works in float64 throughout. Both final costs are evaluated by the
same float64 function (`objective`) at each solver's final parameters (takigi's from its
material's maps).
takigi is timed over its whole `fit()` (tile preparation, initialisation,
LM, multi-start); scipy over its LM alone. scipy runs on a
subset (--scipy-texels) of the takigi texels; its throughput is texels / its own time
(per-texel cost does not depend on how many texels, so this extrapolates linearly).
The three (takigi, scipy trf, scipy dogbox) take turns, --repeat rounds, best of each.
Costs are 1/2 sum w r^2 per texel, medians over the common subset.

    python bench/bench_fit.py                 # 32 x 32 texels, scipy on 48 of them, best of 9 (taking turns)
    python bench/bench_fit.py --size 64 --scipy-texels 64
    python bench/bench_fit.py --profile       # also: where takigi's time goes, per texel, one thread
    python bench/bench_fit.py --store OBS.zarr   # the texels of a capture (its top-left --size square)
    python bench/bench_fit.py --store OBS.zarr --one-start   # the same work on both sides: one LM run per texel

By default the texels are synthetic: random single-lobe parameters rendered with noise
(takigi.fit.synthetic), which the LM fits in a median of 2 iterations. --store takes them
from an observation store instead (`takigi capture merge`; e.g. a simulated kinran, whose
sub-texel facets make harder texels: a median of ~10 iterations, and takigi's fit() refits
the poorly fitted ones from three more starts, which scipy is not asked to do).
--one-start turns fit()'s multi-start refits off (core._multistart; a measurement only, it
is not an option of fit(), whose results need the refits: docs/fit.md), so that both
solvers run one LM per texel from the same start.

Prints a table with texels/s for both, the speed ratio, both median costs, and the peak
resident memory (RSS) above the baseline during each solver's run (sampled in a separate,
untimed run of each solver before the timed rounds).
"""

from __future__ import annotations

import argparse
import inspect
import os
import threading
import time

# BLAS single-threaded (before numpy loads): OpenBLAS threads make scipy's many small SVDs
# slower, not faster (measured 61-74 -> 136 texels/s on the 2-core machine), so this is
# the stronger baseline. takigi's kernels do not use BLAS.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import psutil  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from takigi.capture.observations import from_arrays  # noqa: E402
from takigi.capture.store import open_store  # noqa: E402
from takigi.fit import core, fit, kernel  # noqa: E402
from takigi.fit.bundles import Lights, Observations, PreparedTile, TexelFits, model_config  # noqa: E402
from takigi.fit.init import initialise_fast as initialise, light_solid_angles  # noqa: E402
from takigi.fit.fitlights import FitLights  # noqa: E402
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render  # noqa: E402
from takigi.models import get_model  # noqa: E402


class PeakRSS:
    """Peak RSS above the starting RSS, sampled every 5 ms in a thread."""

    def __enter__(self):
        self.proc = psutil.Process()
        self.base = self.proc.memory_info().rss
        self.peak = self.base
        self.stop = False
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()
        return self

    def _run(self):
        while not self.stop:
            self.peak = max(self.peak, self.proc.memory_info().rss)
            time.sleep(0.005)

    def __exit__(self, *exc):
        self.stop = True
        self.t.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)

    @property
    def mib(self):
        return (self.peak - self.base) / 2 ** 20


CONST_VIEW = True   # the OGM camera is fixed overhead: both solvers use the G1(v) shortcut


def objective(y, var, ld, vd, hd, model_id, opt_g, opt_f):
    """One texel's weighted residuals and their Jacobian (float64, the 11 parameters
    a, b, psi, log sx, log sy, rho_d RGB, rho_s RGB): what scipy minimises, and what both
    solvers' final costs are evaluated with."""
    # the fit's weights: 1 / (var + error_floor^2) (takigi.fit.core.ERROR_FLOOR, fit()'s default)
    sw = 1.0 / np.sqrt(var + core.ERROR_FLOOR ** 2)
    sw = np.where(np.isfinite(sw) & np.isfinite(y), sw, 0.0)
    y = np.where(sw > 0, y, 0.0)         # an unmeasured observation (NaN) counts nowhere
    L = len(ld)
    R = np.empty((L, 3))
    J = np.empty((L, 3, 11))
    lights, config = Lights(ld, vd, hd), model_config(model_id, opt_g, opt_f, CONST_VIEW)

    def fun(q):
        kernel.model_values(lights, config, q, R)
        return ((R - y) * sw).ravel()

    def jac(q):
        kernel.full_model_jacobian(lights, config, q, R, J)
        return (J * sw[..., None]).reshape(-1, 11)
    return fun, jac


def takigi_params(mat, p):
    """Texel p's fitted parameters as scipy's 11 (float64 of the material's maps)."""
    r, c = divmod(int(p), mat.shape[1])
    n = mat.normal[r, c].astype(np.float64)
    return np.concatenate([[n[0] / n[2], n[1] / n[2], mat.psi[r, c], np.log(mat.sigma_x[r, c]),
                            np.log(mat.sigma_y[r, c])], mat.rho_d[r, c], mat.rho_s[r, c]]).astype(np.float64)


def takigi_costs(mat, o, v, sel, ld, vd, hd, m):
    """takigi's final costs on the texels sel, evaluated as scipy's are (objective(), float64,
    at the material's parameters; takigi's own reported cost agrees to ~1e-6 relative)."""
    return np.array([0.5 * np.sum(objective(o[p], v[p], ld, vd, hd, m.MODEL_ID, 1.0, 0.0)[0](takigi_params(mat, p)) ** 2)
                     for p in sel])


def take_turns(runs, repeat):
    """Best wall time and last result of each of runs {name: f()}, the runs taking turns
    `repeat` rounds, so that each one's best-of-N samples the same stretches of a shared
    machine (its speed drifts by tens of per cent over seconds)."""
    best, out = {k: np.inf for k in runs}, {}
    for _ in range(repeat):
        for k, f in runs.items():
            t0 = time.perf_counter()
            out[k] = f()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best, out


def scipy_fit_texel(y, var, ld, vd, hd, q0, model_id, opt_g, opt_f, method="trf", x_scale="jac", converged=False):
    fun, jac = objective(y, var, ld, vd, hd, model_id, opt_g, opt_f)

    lo = np.array([-kernel.SLOPE_MAX, -kernel.SLOPE_MAX, -np.inf, kernel.LOG_SIGMA_MIN, kernel.LOG_SIGMA_MIN]
                  + [0.0] * 6)
    hi = np.array([kernel.SLOPE_MAX, kernel.SLOPE_MAX, np.inf, kernel.LOG_SIGMA_MAX, kernel.LOG_SIGMA_MAX]
                  + [np.inf] * 6)
    # strictly inside the bounds, as trf requires (a colour at its bound 0 starts at 1e-9)
    q0 = np.minimum(np.maximum(q0, lo + 1e-9), hi - 1e-9)
    res = least_squares(fun, q0, jac=jac, bounds=(lo, hi), method=method, x_scale=x_scale)
    if converged:     # status 0: max_nfev reached (as takigi's STATUS_MAXITER); -1 never (bounded methods)
        return res.cost, res.nfev, res.status > 0
    return res.cost, res.nfev


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=32, help="texels per side (takigi fits size^2)")
    ap.add_argument("--scipy-texels", type=int, default=48)
    ap.add_argument("--seed", type=int, default=0)
    # 9 rounds: on the shared 2-core machine the ratio of repeated runs scattered over 75-116x
    # with 5 and 90-116x with 9, its quartiles 97-107x (docs/fit.md, session 6)
    ap.add_argument("--repeat", type=int, default=9,
                    help="best of N timings for each solver, the solvers taking turns (the machine is shared and noisy)")
    ap.add_argument("--threads", type=int, default=0,
                    help="numba threads for takigi (0: all cores); 1 compares per-core efficiency")
    ap.add_argument("--store", help="fit the top-left --size square of this observation store (a .zarr from "
                                    "`takigi capture merge`) instead of synthetic texels")
    ap.add_argument("--one-start", action="store_true",
                    help="takigi's fit() without its multi-start refits (the work scipy does: one LM run per texel)")
    ap.add_argument("--scipy-multistart", action="store_true",
                    help="give scipy fit()'s multi-start too (the same retry rule and starts), for trf and dogbox "
                         "with x_scale jac and 1.0, and compare with the fastest that reaches takigi's summed cost")
    ap.add_argument("--profile", action="store_true",
                    help="also time fit_tile's pieces per texel on one thread (preparation, initialisation, LM)")
    args = ap.parse_args()
    if args.one_start and args.scipy_multistart:
        raise SystemExit("--one-start and --scipy-multistart ask for opposite comparisons: choose one")
    if args.one_start:
        core._multistart = lambda *a, **k: None
    if args.threads:
        import numba
        numba.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    if args.store:
        store = open_store(args.store)
        if min(store.shape[1:3]) < args.size:
            raise SystemExit(f"{args.store}: {store.shape[1]} x {store.shape[2]} texels, fewer than --size {args.size}")
        ld = np.asarray(store.light_dirs, dtype=np.float64)
        o_w, v_w = store.read_tile(0, args.size, 0, args.size)
        cap = from_arrays(o_w, ld, store.view_dirs, v_w)
    else:
        ld = ogm_light_dirs()
        gt = random_parameters((args.size, args.size), rng)
        cap = render(gt, ld, rng=rng)
    m = get_model("beckmann")
    # the single-lobe fit (the model scipy solves), where fit() offers more lobes
    single = {"lobes": 1} if "lobes" in inspect.signature(fit).parameters else {}
    # compile (numba caches to disk; this only loads or compiles once)
    fit(render(random_parameters((2, 2), rng), ld, rng=rng), tile=2, quiet=True, **single)

    n = args.size ** 2
    # same texels, same initialisation for scipy
    sel = rng.choice(n, size=min(args.scipy_texels, n), replace=False)
    obs, var = cap.read_tile(0, args.size, 0, args.size)
    P = n
    o = np.moveaxis(obs, 0, 2).reshape(P, len(ld), 3).astype(np.float64)
    v = np.moveaxis(var, 0, 2).reshape(P, len(ld), 3).astype(np.float64)
    vd = cap.view_dirs
    hd = (ld + vd) / np.linalg.norm(ld + vd, axis=1, keepdims=True)
    omega = light_solid_angles(ld)
    # the fit's planar (P, 3, L) float32 tile layout for takigi's kernels
    ys, ws = core.to_planar(o[sel]).astype(np.float32), core.to_planar(1 / (v[sel] + core.ERROR_FLOOR ** 2)).astype(
        np.float32)
    th0, _, alt0 = initialise(ys, np.all(np.isfinite(v[sel]), axis=2), ld, vd, omega, "beckmann", alt=True)
    on = np.ones(len(sel), bool)
    # the start fit_tile's LM takes (0 LM iterations: its choice between the two starts, the
    # lobe moments where no lobe stood out but they fit better, and the colour's linear solve there)
    lights, config = Lights(ld, vd, hd), model_config(m.MODEL_ID, 1.0, 0.0, True)
    start = TexelFits.zeros(len(sel), th0)
    rho0, c0 = start.rho, start.cost
    kernel.lm_tile(Observations(ys, ws), lights, config, 0, on, start, True, None, alt0)

    def run_takigi():
        return fit(cap, "beckmann", tile=32, quiet=True, **single)

    if args.scipy_multistart:
        multistart_comparison(args, run_takigi, o, v, ld, vd, hd, sel, ys, ws, th0, rho0, m, n)
        return

    def run_scipy(method):
        cs, nf_s = [], []
        for j, p in enumerate(sel):
            c, nf = scipy_fit_texel(o[p], v[p], ld, vd, hd, np.concatenate([th0[j], rho0[j]]), m.MODEL_ID,
                                    1.0, 0.0, method)
            cs.append(c)
            nf_s.append(nf)
        return np.array(cs), nf_s

    # the solvers take turns (take_turns); scipy's two bounded methods both run, the faster
    # one is the baseline
    solvers = {"takigi": run_takigi, "trf": lambda: run_scipy("trf"), "dogbox": lambda: run_scipy("dogbox")}
    # peak memory first, in an untimed run of each (the 5 ms RSS sampler thread takes CPU
    # time from a solver that uses every core: measured ~1-3 % of takigi's two-thread fit);
    # takigi's per-thread tile scratch is released before, so that its run allocates it as
    # a first fit does
    mib = {}
    for k, f in solvers.items():
        core.free_tile_buffers()
        with PeakRSS() as mem:
            f()
        mib[k] = mem.mib
    best_t, out = take_turns(solvers, args.repeat)
    t_takigi, mat, mem_t = best_t["takigi"], out["takigi"], mib["takigi"]
    cost_t = np.full(n, np.nan)
    cost_t[sel] = takigi_costs(mat, o, v, sel, ld, vd, hd, m)
    runs = {k: (best_t[k], out[k][0], out[k][1], mib[k]) for k in ("trf", "dogbox")}
    base = min(runs, key=lambda k: runs[k][0])
    t_scipy, costs_s, nfev, _ = runs[base]
    rate_t = n / t_takigi
    rate_s = len(sel) / t_scipy
    import numba
    print(f"bench_fit: beckmann, {len(ld)} lights x 3 channels, {os.cpu_count()} cores, takigi on "
          f"{numba.get_num_threads()} threads "
          f"(load average {os.getloadavg()[0]:.1f}), best of {args.repeat}, median init cost {np.median(c0):.4g}, "
          f"texels: {args.store or 'synthetic'}" + (", takigi without its multi-start refits" if args.one_start else ""))
    print(f"{'solver':48s} {'texels':>7s} {'seconds':>9s} {'texels/s':>10s} {'median cost (subset)':>21s} {'peak RSS MiB':>13s}")
    print(f"{'takigi batched varpro LM (numba)':48s} {n:7d} {t_takigi:9.2f} {rate_t:10.1f} "
          f"{np.median(cost_t[sel]):21.2f} {mem_t:13.1f}")
    for method, (t_s, cs, _, mib) in runs.items():
        name = f"scipy least_squares {method} per texel" + (" (baseline)" if method == base else "")
        print(f"{name:48s} {len(sel):7d} {t_s:9.2f} {len(sel) / t_s:10.2f} {np.median(cs):21.2f} {mib:13.1f}")
    print(f"speed ratio takigi / scipy {base}: {rate_t / rate_s:.1f}x   "
          f"median cost ratio takigi / scipy: {np.median(cost_t[sel]) / np.median(costs_s):.6f}   "
          f"texels where takigi cost <= scipy cost (1e-6 rel): {np.mean(cost_t[sel] <= costs_s * (1 + 1e-6)):.2f}   "
          f"scipy median nfev {np.median(nfev):.0f}, takigi median iterations "
          f"{np.median(mat.metadata['_maps']['iterations'].ravel()[sel]):.0f}")
    if args.profile:
        profile(cap, ld, m)


def multistart_comparison(args, run_takigi, o, v, ld, vd, hd, sel, ys, ws, th0, rho0, m, n):
    """takigi's fit() (with its multi-start) against scipy given the same multi-start: the
    first fit from the same start as the default bench, then, for the texels whose reduced
    chi^2 exceeds core.CHI2_RETRY after scipy's own first fit (core.retry_texels), a refit
    from each of core.retry_starts (the same three geometries, from the data alone; colour
    from the linear solve there), keeping the lowest cost among the converged refits, as
    core._multistart keeps. scipy runs in four configurations, trf and dogbox with x_scale
    "jac" (the default bench's) and 1.0: with "jac", trf's refits mostly stop after ~3
    evaluations (xtol) far above the minimum. The baseline is the fastest configuration
    whose summed cost over the subset is within 1 % of takigi's (or lower), the one that
    reaches takigi's result; the table shows every configuration."""
    ns = len(sel)
    on = np.ones(ns, bool)
    valid = np.all(np.isfinite(v[sel]), axis=2)
    nobs = np.array([np.sum(np.isfinite(o[p]) & np.isfinite(v[p])) for p in sel])
    q_retry = []
    for t in core.retry_starts(ys, valid, hd):
        start = TexelFits.zeros(ns, t.copy())
        kernel.lm_tile(Observations(ys, ws), Lights(ld, vd, hd), model_config(m.MODEL_ID, 1.0, 0.0, True), 0, on,
                       start)
        q_retry.append(np.concatenate([t, start.rho], axis=1))
    q_first = np.concatenate([th0, rho0], axis=1)

    def run_scipy(method, x_scale):
        def one(j, q):
            return scipy_fit_texel(o[sel[j]], v[sel[j]], ld, vd, hd, q, m.MODEL_ID, 1.0, 0.0, method, x_scale, True)
        first = [one(j, q_first[j]) for j in range(ns)]
        cost = np.array([f[0] for f in first])
        nfev = np.array([f[1] for f in first])
        redo = core.retry_texels(cost, nobs, on)
        for j in redo:
            for q in q_retry:
                c, nf, ok = one(j, q[j])
                nfev[j] += nf
                if ok and c < cost[j]:
                    cost[j] = c
        return cost, nfev, len(redo)

    configs = [(mth, xs) for mth in ("trf", "dogbox") for xs in ("jac", 1.0)]
    runs = {"takigi": run_takigi}
    runs.update({k: (lambda k=k: run_scipy(*k)) for k in configs})
    best, out = take_turns(runs, args.repeat)
    ct = takigi_costs(out["takigi"], o, v, sel, ld, vd, hd, m)
    rate_t = n / best["takigi"]
    reach = [k for k in configs if out[k][0].sum() <= 1.01 * ct.sum()]
    base = min(reach, key=lambda k: best[k]) if reach else None
    import numba
    print(f"bench_fit --scipy-multistart: beckmann, {len(ld)} lights x 3 channels, {os.cpu_count()} cores, takigi on "
          f"{numba.get_num_threads()} threads (load average {os.getloadavg()[0]:.1f}), best of {args.repeat}, "
          f"texels: {args.store or 'synthetic'}; both with fit()'s multi-start")
    print(f"{'solver':44s} {'texels':>7s} {'texels/s':>10s} {'ratio':>7s} {'refitted':>9s} {'median cost':>12s} "
          f"{'summed cost / takigi':>21s} {'median nfev':>12s}")
    print(f"{'takigi fit() (numba)':44s} {n:7d} {rate_t:10.1f} {'':>7s} {'':>9s} {np.median(ct):12.2f} {1.0:21.4f}")
    for k in configs:
        cs, nf, nr = out[k]
        name = f"scipy {k[0]} x_scale={k[1]} per texel" + (" (baseline)" if k == base else "")
        print(f"{name:44s} {ns:7d} {ns / best[k]:10.2f} {rate_t / (ns / best[k]):6.1f}x {nr:9d} {np.median(cs):12.2f} "
              f"{cs.sum() / ct.sum():21.4f} {np.median(nf):12.0f}")
    if base is None:
        print("no scipy configuration reached takigi's summed cost within 1 %: no baseline")
        return
    cs = out[base][0]
    print(f"speed ratio takigi / scipy {base[0]} x_scale={base[1]} (the fastest reaching takigi's summed cost "
          f"within 1 %): {rate_t / (ns / best[base]):.1f}x   median cost ratio takigi / scipy: "
          f"{np.median(ct) / np.median(cs):.6f}   texels where takigi cost <= scipy cost (1e-6 rel): "
          f"{np.mean(ct <= cs * (1 + 1e-6)):.2f}")


def profile(cap, ld, m):
    """Per-texel time of fit_tile's pieces on one numba thread (best of 3, process CPU time
    is not used: wall time of each call, so run it on a quiet machine)."""
    import numba
    from takigi.fit import core
    numba.set_num_threads(1)
    H = cap.shape[1]
    obs, var = cap.read_tile(0, H, 0, H)
    vd = np.asarray(cap.view_dirs, dtype=np.float64)
    hd = (ld + vd) / np.linalg.norm(ld + vd, axis=1, keepdims=True)
    use = np.ones(len(ld), bool)
    omega = light_solid_angles(ld)
    P = H * H
    L = len(ld)

    def best(f):
        t = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            r = f()
            t = min(t, time.perf_counter() - t0)
        return t / P * 1e6, r
    y, w = core.aligned_empty((P, 3, L), np.float32), core.aligned_empty((P, 3, L), np.float32)   # as fit_tile
    yh, wh = np.empty((P, 0, 3), np.float32), np.empty((P, 0, 3), np.float32)
    fl, st, valid = np.empty(P, np.uint16), np.empty((P, 5)), np.empty((P, L), bool)
    prep = PreparedTile(y, w, yh, wh, valid, fl, st)
    t_prep, _ = best(lambda: core._prepare_tile_rows(obs, var, np.arange(L), np.arange(0), False, prep,
                                                      core.ERROR_FLOOR ** 2))   # fit()'s default weights
    t_init, (th0, _, alt0) = best(lambda: initialise(y, valid, ld, vd, omega, "beckmann", alt=True))

    def lm(mixed=True, start=th0, max_iter=100, alt=alt0):
        fits = TexelFits.zeros(P, start.copy())
        with numba.parallel_chunksize(1):
            kernel.lm_tile(Observations(y, w), Lights(ld, vd, hd), model_config(m.MODEL_ID, 1.0, 0.0, True), max_iter,
                           np.ones(P, bool), fits, mixed, None, alt)
        return fits[1:] + (fits.theta,)
    t_lm, out = best(lm)
    t_lm64, out64 = best(lambda: lm(False))
    # both end points' costs in float64 (0 iterations from the mixed end point: its colour solve)
    rel = lm(False, out[5], 0, None)[1] / out64[1] - 1.0
    lights = FitLights.build(ld, vd, use, m.NAME)
    t_all, _ = best(lambda: core.fit_tile(obs, var, lights, m, 1.0, 0.0, 100))
    print(f"profile, one thread, microseconds per texel (best of 3, {P} texels): tile preparation {t_prep:.1f}, "
          f"initialisation {t_init:.1f}, LM {t_lm:.1f} (mean {out[2].mean():.2f} iterations), "
          f"whole fit_tile {t_all:.1f} (incl. multi-start)")
    print(f"LM precision, same starts: float64 path (mixed=False) {t_lm64:.1f} us, mixed {t_lm:.1f} us "
          f"({t_lm64 / t_lm:.2f}x); float64 cost, mixed / float64 - 1: median {np.median(rel):.2e}, "
          f"max {rel.max():.2e}, min {rel.min():.2e}")


if __name__ == "__main__":
    main()
