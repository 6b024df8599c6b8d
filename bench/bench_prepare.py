"""Tile preparation speed: takigi.fit.core._prepare_tile_rows against its previous version.

The baseline is a frozen copy (below) of `_prepare_tile_rows` / `_prep_block` as they were
at commit 5c51cd4 (the elementwise rules on every value, two float64 divisions each, a block
of 128 lights x 4 tile rows computed into float32 scratch, then a scalar transpose into
y / w). Both run on the same tile (synthetic OGM capture: takigi.fit.synthetic, 2,160
lights) in the same process, interleaved, one numba thread, best of --repeat; the outputs
are checked equal (y, w, yh, wh, flags, valid bit for bit; stats sums to rtol 1e-12).
The machine is shared: compare the two rows of one run, not runs with each other.

    python bench/bench_prepare.py                  # 32 x 32 tile, 2,160 lights, best of 7
    python bench/bench_prepare.py --holdout 5      # every 5th light held out
    python bench/bench_prepare.py --window         # the tile a window of a 32 x 40 capture

Prints us per texel for both and the ratio (old / new).
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from numba import njit, prange

from takigi.fit import core
from takigi.fit.bundles import PreparedTile
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render

OLD_ROWS = 4
OLD_LIGHTS = 128


@njit(cache=True, error_model="numpy")
def _old_block(obs, var, idx, j0, nj, r0, r1, unweighted, neg2, f2, tv, tw, tok, acc, with_stats):
    for j in range(nj):
        of = obs[idx[j0 + j], r0:r1].ravel()
        vf = var[idx[j0 + j], r0:r1].ravel()
        for e in range(of.shape[0]):
            o = np.float64(of[e])
            v = np.float64(vf[e])
            good_var = (v > 0.0) & (v < np.inf)
            fin = abs(o) < np.inf
            neg = fin & good_var & (o < 0.0) & (unweighted | (o * o > neg2 * v))
            ok = good_var & fin & ~neg
            vv = v if ok else 1.0
            val = o if ok else 0.0
            okf = 1.0 if ok else 0.0
            tv[j, e] = val
            tw[j, e] = 1.0 / (vv + f2) if ok else 0.0
            tok[j, e] = okf
            acc[4, e] += 1.0 if good_var & ~fin else 0.0
            acc[5, e] += 1.0 if neg else 0.0
            if with_stats:
                acc[0, e] += okf
                acc[1, e] += val * val
                acc[2, e] += val * val / vv
                acc[3, e] = val if val > acc[3, e] else acc[3, e]


@njit(parallel=True, cache=True, error_model="numpy")
def old_prepare_tile_rows(obs, var, use_idx, hold_idx, unweighted, y, w, yh, wh, flags, stats, valid, floor2=0.0):
    ht = obs.shape[1]
    wd = obs.shape[2]
    nu = use_idx.shape[0]
    nh = hold_idx.shape[0]
    neg2 = core.NEG_SIGMAS * core.NEG_SIGMAS
    f2 = 0.0 if unweighted else floor2
    n = OLD_ROWS * wd * 3
    for g in prange((ht + OLD_ROWS - 1) // OLD_ROWS):
        r0 = g * OLD_ROWS
        r1 = min(ht, r0 + OLD_ROWS)
        nt = (r1 - r0) * wd
        p0 = r0 * wd
        acc = np.zeros((6, n))
        nvalid = np.zeros(nt)
        tv = np.empty((OLD_LIGHTS, n), np.float32)
        tw = np.empty((OLD_LIGHTS, n), np.float32)
        tok = np.empty((OLD_LIGHTS, n), np.float32)
        for part in range(2):
            idx = use_idx if part == 0 else hold_idx
            m = nu if part == 0 else nh
            for j0 in range(0, m, OLD_LIGHTS):
                nj = min(OLD_LIGHTS, m - j0)
                _old_block(obs, var, idx, j0, nj, r0, r1, unweighted, neg2, f2, tv, tw, tok, acc, part == 0)
                for q in range(nt):
                    p = p0 + q
                    if part == 0:
                        cnt = 0.0
                        for j in range(nj):
                            for c in range(3):
                                y[p, j0 + j, c] = tv[j, 3 * q + c]
                                w[p, j0 + j, c] = tw[j, 3 * q + c]
                            valid[p, j0 + j] = (tw[j, 3 * q] > 0) & (tw[j, 3 * q + 1] > 0) & (tw[j, 3 * q + 2] > 0)
                            cnt += tok[j, 3 * q] * tok[j, 3 * q + 1] * tok[j, 3 * q + 2]
                        nvalid[q] += cnt
                    else:
                        for j in range(nj):
                            for c in range(3):
                                yh[p, j0 + j, c] = tv[j, 3 * q + c]
                                wh[p, j0 + j, c] = tw[j, 3 * q + c]
        for q in range(nt):
            p = p0 + q
            f = 0
            if acc[4, 3 * q] + acc[4, 3 * q + 1] + acc[4, 3 * q + 2] > 0.0:
                f |= core.FLAG_NAN
            if acc[5, 3 * q] + acc[5, 3 * q + 1] + acc[5, 3 * q + 2] > 0.0:
                f |= core.FLAG_NEGATIVE
            flags[p] = f
            stats[p, 0] = nvalid[q]
            stats[p, 1] = acc[0, 3 * q] + acc[0, 3 * q + 1] + acc[0, 3 * q + 2]
            stats[p, 2] = acc[1, 3 * q] + acc[1, 3 * q + 1] + acc[1, 3 * q + 2]
            stats[p, 3] = acc[2, 3 * q] + acc[2, 3 * q + 1] + acc[2, 3 * q + 2]
            stats[p, 4] = max(acc[3, 3 * q], max(acc[3, 3 * q + 1], acc[3, 3 * q + 2]))


def outputs(obs, ui, hi, planar=False):
    """Output arrays: the fitted lights' y, w (P, L, 3), or planar (P, 3, L) as core writes them."""
    P = obs.shape[1] * obs.shape[2]
    y = np.full((P, 3, len(ui)) if planar else (P, len(ui), 3), -7.0, np.float32)
    return (y, np.full_like(y, -7.0), np.full((P, len(hi), 3), -7.0, np.float32),
            np.full((P, len(hi), 3), -7.0, np.float32), np.zeros(P, np.uint16), np.full((P, 5), -7.0),
            np.zeros((P, len(ui)), bool))


def new_prepare_tile_rows(obs, var, use_idx, hold_idx, unweighted, y, w, yh, wh, flags, stats, valid, floor2):
    """core._prepare_tile_rows called with the frozen copy's arguments."""
    out = PreparedTile(y, w, yh, wh, valid, flags, stats)
    return core._prepare_tile_rows(obs, var, use_idx, hold_idx, unweighted, out, floor2)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=32, help="tile side in texels (default 32)")
    ap.add_argument("--repeat", type=int, default=7, help="timed calls per version, interleaved (default 7)")
    ap.add_argument("--holdout", type=int, default=0, help="hold out every N-th light (0: none, the default)")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (default 1)")
    ap.add_argument("--window", action="store_true",
                    help="the tile as a window of a wider capture (non-contiguous, as fit() reads tiles of "
                         "in-memory captures larger than one tile)")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    ld = ogm_light_dirs()
    wide = args.size + (8 if args.window else 0)
    cap = render(random_parameters((args.size, wide), rng), ld, rng=rng)
    obs, var = cap.read_tile(0, args.size, 0, args.size)
    L = obs.shape[0]
    use = ~core.holdout_mask(L, 1.0 / args.holdout) if args.holdout > 0 else np.ones(L, bool)
    ui, hi = np.flatnonzero(use), np.flatnonzero(~use)
    unw = core._is_unweighted(var)
    f2 = core.ERROR_FLOOR ** 2
    P = args.size * args.size
    fns = {"old (5c51cd4)": old_prepare_tile_rows, "new (core)": new_prepare_tile_rows}
    outs = {k: outputs(obs, ui, hi, planar=fn is new_prepare_tile_rows) for k, fn in fns.items()}
    times = {k: np.inf for k in fns}
    for k, fn in fns.items():           # compile / warm up
        fn(obs, var, ui, hi, unw, *outs[k][:6], outs[k][6], f2)
    for _ in range(args.repeat):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn(obs, var, ui, hi, unw, *outs[k][:6], outs[k][6], f2)
            times[k] = min(times[k], time.perf_counter() - t)
    a, b = outs.values()
    a = (core.to_planar(a[0]), core.to_planar(a[1])) + tuple(a[2:])     # the old layout as the new
    for i in (0, 1, 2, 3, 4, 6):
        np.testing.assert_array_equal(a[i], b[i])
    np.testing.assert_array_equal(a[5][:, :2], b[5][:, :2])
    np.testing.assert_allclose(a[5][:, 2:], b[5][:, 2:], rtol=1e-12)
    print(f"tile preparation, {args.size}x{args.size} texels, {len(ui)} fitted + {len(hi)} held-out lights x 3, "
          f"{args.threads} numba thread(s), best of {args.repeat} (outputs equal)"
          + (", non-contiguous tile" if not obs.flags.c_contiguous else ""))
    print(f"{'version':<16}{'us/texel':>10}{'ns/value':>10}")
    nval = (len(ui) + len(hi)) * 3
    for k, t in times.items():
        print(f"{k:<16}{t / P * 1e6:>10.2f}{t / P / nval * 1e9:>10.2f}")
    told, tnew = times.values()
    print(f"speed-up (old / new): {told / tnew:.2f}x")


if __name__ == "__main__":
    main()
