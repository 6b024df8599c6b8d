"""Speed of the K-lobe LM (takigi.fit.extra_lobes.lm_tile_k) against its earlier form.

Baseline: `lm_tile_k_ref` below, a frozen copy of lm_tile_k as it was before the fast path
(one texel per thread of extra_lobes.lm_texel_k: the models' AoS basis_lights per lobe, an
explicit (5K, 3L) Jacobian, O(params^2) dot products per normal-equation build). New: the
current lm_tile_k (extra_lobes.lm_texel_k_soa). Both run on the same inputs: the calls
add_lobes makes during `takigi fit --lobes 3` of a simulated kinran swatch (OGM protocol,
2,160 lights, --holdout 0.2 so 1,728 fitted; HDR-merge noise of bench_fit_accuracy),
recorded by wrapping lm_tile_k. Timing: interleaved best-of-N per call group (the machine
is shared), us per texel; the table also prints the cost agreement (relative difference
of the final costs, median and max) and the fraction of equal statuses.

    python bench/bench_extra_lobes.py               # 16 x 16 swatch, best of 3
    python bench/bench_extra_lobes.py --size 24 --repeat 5
    python bench/bench_extra_lobes.py --fit 48       # also: whole fit(lobes=3) of a 48 x 48 swatch
                                                     # with either lm_tile_k (and lobes=1 for scale)
    python bench/bench_extra_lobes.py --check --size 10   # no timing: the new form's results against
                                                     # the frozen one's, call by call (exit 1 if not)

`--check` holds the fast path to its frozen form on whole fits (it was a test of
tests/fit/test_extra_lobes_speed.py; ~40 s of CPU there, most of it compiling the frozen
copy, so it runs here; that file keeps the fast path's piece-by-piece equivalence with the
AoS forms): the median relative cost difference below 1e-6 per call, never 1e-4 worse where
both converged, the same status on 95 % of the texels (or all but one), the median texel's
geometry within 1e-5 and colour within 1e-6, its diagnostics within 1e-4.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

from takigi.fit import extra_lobes as el
from takigi.models import geometry as geo


@njit(parallel=True, cache=True, fastmath=geo.FASTMATH)
def lm_tile_k_ref(obs, lights, config, K, max_iter, log_smin, fits):
    """Frozen copy of lm_tile_k (same arguments) before the fast path: extra_lobes.lm_texel_k
    (the AoS reference) per texel, on the (L, 3) view of the planar (3, L) tile rows."""
    for p in prange(obs.y.shape[0]):
        _reference_texel_k(obs, lights, config, K, max_iter, log_smin, fits, p)


@njit(cache=True, fastmath=geo.FASTMATH)
def _reference_texel_k(obs, lights, config, K, max_iter, log_smin, fits, p):
    """One texel of lm_tile_k_ref (a function of its own: see kernel._reference_texel)."""
    c, it, st = el.lm_texel_k(obs.y[p].T, obs.w[p].T, lights, config, K, max_iter, log_smin, fits.theta[p],
                              fits.rho[p], fits.diag[p])
    fits.cost[p] = c
    fits.iterations[p] = it
    fits.status[p] = st


def record_calls(size=16, kind="kinran", seed=0, lobes=3):
    """The argument tuples of every lm_tile_k call of fit(..., lobes=lobes) on a simulated
    swatch (inputs copied before the call)."""
    from takigi.capture.observations import from_arrays
    from takigi.fit import fit
    from takigi.fit.accuracy import hdr_noise
    from takigi.fit.synthetic import ogm_light_dirs
    from takigi.sim import noise_free, simulate_swatch
    ld = ogm_light_dirs()
    sw = simulate_swatch(kind, size=size, seed=seed)
    obs, var = hdr_noise(noise_free(sw, ld), np.random.default_rng(seed))
    cap = from_arrays(obs, ld, variance=var)
    calls = []
    orig = el.lm_tile_k

    def rec(*a):
        calls.append(_copy(a))
        return orig(*a)
    el.lm_tile_k = rec
    try:
        fit(cap, "beckmann", holdout=0.2, quiet=True, lobes=lobes)
    finally:
        el.lm_tile_k = orig
    return calls


def _copy(x):
    """x with every array in it copied (arrays, and tuples and NamedTuples of them)."""
    if isinstance(x, np.ndarray):
        return x.copy()
    if isinstance(x, tuple):
        items = [_copy(e) for e in x]
        return type(x)(*items) if hasattr(x, "_fields") else tuple(items)
    return x


def run(fn, args):
    """Run an lm_tile_k-shaped function (obs, lights, config, K, max_iter, log_smin, fits)
    on fresh copies of one call's arguments; returns its fits (bundles.TexelFits: theta,
    rho, cost, iterations, status, diag)."""
    a = _copy(args)
    fn(*a)
    return a[6]


def check(calls) -> list[str]:
    """What differs between the frozen and the current lm_tile_k on each recorded call (the
    module docstring's criteria); empty when they agree."""
    from takigi.fit import kernel

    bad = []
    Ks = {c[3] for c in calls}
    if not {2, 3} <= Ks:
        bad.append(f"both extra-lobe rounds should run (K = 2 and 3), got K in {sorted(Ks)}")
    for i, c in enumerate(calls):
        th_o, rho_o, cost_o, _, st_o, d_o = run(lm_tile_k_ref, c)
        th_n, rho_n, cost_n, _, st_n, d_n = run(el.lm_tile_k, c)
        rel = (cost_n - cost_o) / cost_o
        both = (st_o == kernel.STATUS_CONVERGED) & (st_n == kernel.STATUS_CONVERGED)
        # where both converged (at the iteration cap the path is chaotic: rounding-level
        # differences grow), never worse than 1e-4 relative; the same stopping status on 95 %
        # of the texels or all but one (calls of ~10-15 texels whose inputs depend on the
        # upstream fit's rounding: docs/fit.md); the median texel's geometry, colour and
        # unweighted diagnostics (sum (R - y)^2, sum y^2) close
        for ok, what in ((np.median(np.abs(rel)) < 1e-6, f"median |relative cost difference| {np.median(np.abs(rel)):.2e}"),
                         (np.all(rel[both] < 1e-4), f"worse by {rel[both].max() if both.any() else 0:.2e} where both converged"),
                         (np.mean(st_n == st_o) >= 0.95 or np.sum(st_n != st_o) <= 1,
                          f"statuses differ on {np.sum(st_n != st_o)} of {len(st_n)} texels"),
                         (np.median(np.abs(th_n - th_o).max(axis=1)) < 1e-5, "median texel's geometry off by > 1e-5"),
                         (np.median(np.abs(rho_n - rho_o).max(axis=(1, 2))) < 1e-6, "median texel's colour off by > 1e-6"),
                         (np.all(np.median(np.abs(d_n / d_o - 1), axis=0) < 1e-4), "diagnostics off by > 1e-4")):
            if not ok:
                bad.append(f"call {i} (K = {c[3]}, {c[0].y.shape[0]} texels): {what}")
    return bad


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="no timing: check the current lm_tile_k against the frozen one call by call; exit 1 if not")
    ap.add_argument("--size", type=int, default=16)
    ap.add_argument("--kind", default="kinran")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fit", type=int, default=0, metavar="SIZE",
                    help="also time whole fits (lobes=3, holdout 0.2) of a SIZE x SIZE swatch with the old and "
                         "the new lm_tile_k (interleaved, best of --repeat), and lobes=1 for scale")
    args = ap.parse_args()
    t0 = time.perf_counter()
    calls = [c for c in record_calls(args.size, args.kind) if c[0].y.shape[0] > 0]
    print(f"recorded {len(calls)} lm_tile_k calls in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    if args.check:
        bad = check(calls)
        print("\n".join(bad) if bad else f"check passed: {len(calls)} calls agree with the frozen lm_tile_k")
        sys.exit(1 if bad else 0)
    for c in calls[:1]:                      # compile both outside the timing
        run(lm_tile_k_ref, c)
        run(el.lm_tile_k, c)
    groups = {}
    for c in calls:
        groups.setdefault(c[3], []).append(c)
    print(f"bench_extra_lobes: {args.kind} {args.size}x{args.size}, {calls[0][0].y.shape[2]} lights fitted, "
          f"best of {args.repeat} interleaved; baseline = frozen lm_tile_k (AoS, explicit Jacobian)")
    print(f"{'K':>2s} {'texels':>7s} {'old us/texel':>13s} {'new us/texel':>13s} {'speedup':>8s} "
          f"{'cost rel med':>13s} {'cost rel max':>13s} {'status eq':>10s} {'iters old/new':>14s}")
    tot_old = tot_new = 0.0
    for K in sorted(groups):
        cs = groups[K]
        n = sum(c[0].y.shape[0] for c in cs)
        best_old = best_new = np.inf
        for _ in range(args.repeat):
            t = time.perf_counter()
            outs_old = [run(lm_tile_k_ref, c) for c in cs]
            best_old = min(best_old, time.perf_counter() - t)
            t = time.perf_counter()
            outs_new = [run(el.lm_tile_k, c) for c in cs]
            best_new = min(best_new, time.perf_counter() - t)
        co = np.concatenate([o[2] for o in outs_old])
        cn = np.concatenate([o[2] for o in outs_new])
        rel = np.abs(cn - co) / np.maximum(np.abs(co), 1e-300)
        st = np.mean(np.concatenate([o[4] for o in outs_old]) == np.concatenate([o[4] for o in outs_new]))
        io = np.mean(np.concatenate([o[3] for o in outs_old]))
        inew = np.mean(np.concatenate([o[3] for o in outs_new]))
        tot_old += best_old
        tot_new += best_new
        print(f"{K:2d} {n:7d} {1e6 * best_old / n:13.0f} {1e6 * best_new / n:13.0f} {best_old / best_new:7.2f}x "
              f"{np.median(rel):13.2e} {rel.max():13.2e} {st:10.3f} {io:6.1f}/{inew:<6.1f}")
    print(f"all {'':7s} {'':13s} {'':13s} {tot_old / tot_new:7.2f}x  (total {tot_old:.2f} s -> {tot_new:.2f} s)")
    if args.fit:
        fit_times(args.fit, args.kind, args.repeat)


def fit_times(size, kind, repeat):
    """Wall time of fit(lobes=3) with the frozen and the current lm_tile_k (add_lobes and
    widen_needles look lm_tile_k up in the module at each call), and of fit(lobes=1)."""
    from takigi.capture.observations import from_arrays
    from takigi.fit import fit
    from takigi.fit.accuracy import hdr_noise
    from takigi.fit.synthetic import ogm_light_dirs
    from takigi.sim import noise_free, simulate_swatch
    ld = ogm_light_dirs()
    sw = simulate_swatch(kind, size=size, seed=0)
    obs, var = hdr_noise(noise_free(sw, ld), np.random.default_rng(0))
    cap = from_arrays(obs, ld, variance=var)
    new = el.lm_tile_k
    best = {"old": np.inf, "new": np.inf, "lobes1": np.inf}
    hold = {}
    for _ in range(repeat):
        for name in best:
            el.lm_tile_k = lm_tile_k_ref if name == "old" else new
            try:
                t = time.perf_counter()
                mat = fit(cap, "beckmann", holdout=0.2, quiet=True, lobes=1 if name == "lobes1" else 3)
                best[name] = min(best[name], time.perf_counter() - t)
            finally:
                el.lm_tile_k = new
            hold[name] = mat.metadata["summary"]["holdout"]["relative_rmse"]
    print(f"fit {kind} {size}x{size}, best of {repeat}: lobes=3 old lm_tile_k {best['old']:.2f} s "
          f"(held-out {hold['old']:.4f}), new {best['new']:.2f} s (held-out {hold['new']:.4f}), "
          f"ratio {best['old'] / best['new']:.2f}x; lobes=1 {best['lobes1']:.2f} s "
          f"(lobes=3 / lobes=1: old {best['old'] / best['lobes1']:.1f}x, new {best['new'] / best['lobes1']:.1f}x)")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
