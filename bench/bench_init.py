"""Initialisation speed: init.initialise_fast (the fit's compiled robust initialisation)
against a frozen copy of the kernel it replaced (the baseline, below in this file), per
texel on ONE numba thread, on a 32 x 32 tile (2,160 OGM lights x 3 channels) prepared the
way core.fit_tile prepares it (core._prepare_tile_rows, then the initialisation).

    python bench/bench_init.py                 # 32 x 32 texels, best of 7, interleaved
    python bench/bench_init.py --size 48 --repeat 11 --kind gold

Old and new run interleaved (old, new, old, new, ...) and the best of N of each is kept:
the machine is shared and noisy. Prints microseconds per texel for both, the speed ratio,
and how far the new results are from the baseline's and from the numpy reference
`initialise` (has_lobe agreement, max |theta difference|).
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np
from numba import njit, prange

from takigi.fit import core
from takigi.fit.bundles import PreparedTile
from takigi.fit.init import (SIGMA_DEFAULT, SIGMA_INIT_MAX, SIGMA_INIT_MIN, TRUNC, _K, initialise,
                             initialise_fast, light_solid_angles)
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.models import geometry as geo


def old_initialise_fast(y, valid, light_dirs, view_dirs, omega, model_name):
    """The baseline: init.initialise_fast as it was at commit 5c51cd4 (kernel copied below)."""
    ld = np.ascontiguousarray(light_dirs, dtype=np.float64)
    vd = np.ascontiguousarray(view_dirs, dtype=np.float64)
    h = ld + vd
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    sxh, syh = h[:, 0] / h[:, 2], h[:, 1] / h[:, 2]
    area = omega / (4.0 * np.sum(ld * h, axis=1) * h[:, 2] ** 3)
    conv = ld[:, 2] * vd[:, 2] if model_name == "paper" else vd[:, 2] * h[:, 2] ** 4
    P = y.shape[0]
    theta = np.empty((P, 5))
    has_lobe = np.zeros(P, dtype=np.bool_)
    _old_init_kernel(np.ascontiguousarray(y), np.ascontiguousarray(valid), ld, sxh, syh, area, conv,
                     float(np.cos(np.deg2rad(75.0))), theta, has_lobe)
    return theta, has_lobe


def prepared_tile(size, kind, model, seed):
    """(y, valid, ld, vd, omega) of a synthetic size x size tile, as core.fit_tile prepares it."""
    rng = np.random.default_rng(seed)
    ld = ogm_light_dirs()
    gt = random_parameters((size, size), rng, kind=kind)
    cap = render(gt, ld, model=model, rng=rng)
    obs, var = cap.read_tile(0, size, 0, size)
    vd = np.asarray(cap.view_dirs, dtype=np.float64)
    P, L = size * size, len(ld)
    y, w = core.aligned_empty((P, 3, L), np.float32), core.aligned_empty((P, 3, L), np.float32)   # planar, as fit_tile
    yh, wh = np.empty((P, 0, 3), np.float32), np.empty((P, 0, 3), np.float32)
    fl, st, valid = np.empty(P, np.uint16), np.empty((P, 5)), np.empty((P, L), bool)
    core._prepare_tile_rows(obs, var, np.arange(L), np.arange(0), False,
                            PreparedTile(y, w, yh, wh, valid, fl, st), core.ERROR_FLOOR ** 2)
    return y, valid, ld, vd, light_solid_angles(ld)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=32, help="texels per side")
    ap.add_argument("--repeat", type=int, default=7, help="best of N (interleaved old / new)")
    ap.add_argument("--kind", default="mixed", help="synthetic material kind (takigi.fit.synthetic)")
    ap.add_argument("--model", default="beckmann")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    numba.set_num_threads(1)
    y, valid, ld, vd, omega = prepared_tile(args.size, args.kind, args.model, args.seed)
    P = y.shape[0]
    y_old = core.to_planar(y)           # (P, 3, L) -> (P, L, 3): the baseline's and the reference's layout
    fns = {"old": old_initialise_fast, "new": initialise_fast}
    inputs = {"old": y_old, "new": y}
    out = {k: f(inputs[k], valid, ld, vd, omega, args.model) for k, f in fns.items()}     # compile / load
    best = {k: np.inf for k in fns}
    for _ in range(args.repeat):
        for k, f in fns.items():
            t0 = time.perf_counter()
            out[k] = f(inputs[k], valid, ld, vd, omega, args.model)
            best[k] = min(best[k], time.perf_counter() - t0)
    ref = initialise(y_old, valid, ld, vd, omega, args.model)
    print(f"bench_init: {args.model} / {args.kind}, {P} texels x {len(ld)} lights x 3 channels, one numba thread, "
          f"best of {args.repeat} interleaved (load average {os.getloadavg()[0]:.1f})")
    print(f"{'initialisation':44s} {'us/texel':>9s} {'has_lobe = ref':>15s} {'max |dtheta| vs ref':>20s}")
    for k, name in (("old", "baseline: kernel at 5c51cd4 (this file)"), ("new", "init.initialise_fast")):
        th, hl = out[k]
        agree = np.mean(hl == ref[1])
        same = hl == ref[1]
        d = np.max(np.abs(th[same] - ref[0][same])) if same.any() else np.nan
        print(f"{name:44s} {best[k] / P * 1e6:9.2f} {agree:15.4f} {d:20.2e}")
    same = out["old"][1] == out["new"][1]
    print(f"speed ratio new / old: {best['old'] / best['new']:.2f}x   has_lobe new = old: {np.mean(same):.4f}   "
          f"max |theta new - old|: {np.max(np.abs(out['new'][0][same] - out['old'][0][same])):.2e}")


# ---- the baseline kernel: init.py's compiled initialisation at commit 5c51cd4, verbatim ----

@njit(cache=True, error_model="numpy")
def _old_select(a, n, k):
    """The k-th smallest (0-based) of a[:n] (finite values), reordering a[:n] in place so
    that a[:k] <= a[k] <= a[k+1:n]; no allocation, unlike np.partition, which copies. The
    same order statistic np.partition gives (tests/fit/test_speed_select.py).

    Quickselect (Hoare 1961) with a median-of-three pivot and a branch-free Lomuto
    partition: each element is swapped unconditionally and the boundary advances by the
    comparison's 0/1 (the branchy Hoare scheme mispredicts about every other comparison on
    these data; measured ~2x slower). Values equal to the pivot are gathered by a second
    branch-free pass when k lies right of it, so many equal values stay O(n)."""
    lo = 0
    hi = n - 1
    while hi > lo:
        mid = (lo + hi) >> 1
        if a[mid] < a[lo]:
            a[mid], a[lo] = a[lo], a[mid]
        if a[hi] < a[lo]:
            a[hi], a[lo] = a[lo], a[hi]
        if a[mid] < a[hi]:
            a[hi], a[mid] = a[mid], a[hi]
        # a[hi] is now the median of the three: the pivot
        pivot = a[hi]
        j = lo
        for i in range(lo, hi):
            t = a[i]
            a[i] = a[j]
            a[j] = t
            j += 1 if t < pivot else 0
        a[hi] = a[j]
        a[j] = pivot                     # a[lo:j] < pivot = a[j] <= a[j+1:hi+1]
        if k == j:
            return pivot
        if k < j:
            hi = j - 1
            continue
        m = j + 1
        for i in range(j + 1, hi + 1):   # gather the values equal to the pivot at a[j+1:m]
            t = a[i]
            a[i] = a[m]
            a[m] = t
            m += 1 if t == pivot else 0
        if k < m:
            return pivot
        lo = m
    return a[k]


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _old_lambert_mad(Y, ld, scale, n0, n1, n2, mask, pred, res, buf):
    """Robust sigma (1.4826 MAD, 0 if undefined) of the Lambertian residuals
    res = Y - max(pred, 0), pred = scale (n . l), over the lights in mask; fills pred, res."""
    nm = 0
    for i in range(Y.shape[0]):
        pred[i] = scale * (n0 * ld[i, 0] + n1 * ld[i, 1] + n2 * ld[i, 2])
        res[i] = Y[i] - max(pred[i], 0.0)
        if mask[i]:
            buf[nm] = abs(res[i])
            nm += 1
    mad = _old_median_abs(buf, nm) * 1.4826
    return mad if np.isfinite(mad) else 0.0


@njit(cache=True)
def _old_median_abs(vals, n):
    if n == 0:
        return np.nan
    return _old_select(vals, n, int(np.floor(0.5 * (n - 1))))


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _old_solve3(Y, use, ld, g):
    """g minimising sum_use (Y - g.l)^2 (3 x 3 normal equations, ridge 1e-9 trace)."""
    a00 = a01 = a02 = a11 = a12 = a22 = b0 = b1 = b2 = 0.0
    for i in range(Y.shape[0]):     # branch-free: a light not in use adds exact zeros
        m = 1.0 if use[i] else 0.0
        x0, x1, x2 = ld[i, 0], ld[i, 1], ld[i, 2]
        my = m * Y[i]
        b0 += my * x0
        b1 += my * x1
        b2 += my * x2
        a00 += m * x0 * x0
        a01 += m * x0 * x1
        a02 += m * x0 * x2
        a11 += m * x1 * x1
        a12 += m * x1 * x2
        a22 += m * x2 * x2
    A = np.empty((3, 3))
    A[0, 0], A[0, 1], A[0, 2] = a00, a01, a02
    A[1, 0], A[1, 1], A[1, 2] = a01, a11, a12
    A[2, 0], A[2, 1], A[2, 2] = a02, a12, a22
    b = np.empty(3)
    b[0], b[1], b[2] = b0, b1, b2
    tr = A[0, 0] + A[1, 1] + A[2, 2]
    for r in range(3):
        A[r, r] += 1e-9 * tr + 1e-300
    # Cramer's rule (3 x 3, symmetric positive definite after the ridge): no LAPACK call
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if not det > 0.0:
        x = np.linalg.solve(A, b)
        g[0], g[1], g[2] = x[0], x[1], x[2]
        return
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    c12 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    c10 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    c20 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c21 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    g[0] = (c00 * b[0] + c10 * b[1] + c20 * b[2]) / det
    g[1] = (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det
    g[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det


_oldINIT_BLOCK = 8      # texels per parallel work item of _old_init_kernel (scratch allocated once per item)


@njit(parallel=True, cache=True)
def _old_init_kernel(y, valid, ld, sxh, syh, area, conv, cos75, theta, has_lobe):
    L = ld.shape[0]
    P = y.shape[0]
    for blk in prange((P + _oldINIT_BLOCK - 1) // _oldINIT_BLOCK):
        Y = np.empty(L)
        cand = np.zeros(L, dtype=np.bool_)
        q = np.empty(L)
        buf = np.empty(L)
        sel = np.zeros(L, dtype=np.bool_)
        res = np.empty(L)
        pred = np.empty(L)
        inl = np.zeros(L, dtype=np.bool_)
        g = np.zeros(3)
        for p in range(blk * _oldINIT_BLOCK, min(P, (blk + 1) * _oldINIT_BLOCK)):
            _old_init_texel(p, y, valid, ld, sxh, syh, area, conv, cos75, theta, has_lobe, Y, cand, q, buf, sel, res,
                        pred, inl, g)


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _old_init_texel(p, y, valid, ld, sxh, syh, area, conv, cos75, theta, has_lobe, Y, cand, q, buf, sel, res, pred, inl,
                g):
    """One texel of _old_init_kernel (scratch arrays of length L passed in)."""
    L = ld.shape[0]
    nq = 0
    for i in range(L):
        Y[i] = (y[p, i, 0] + y[p, i, 1] + y[p, i, 2]) / 3.0
        cand[i] = valid[p, i] and ld[i, 2] >= cos75
        if cand[i]:
            q[i] = Y[i] / max(ld[i, 2], 1e-6)
            buf[nq] = q[i]
            nq += 1
    if nq > 0:
        # the 50th percentile first; then the 10th among the values at or below it
        k50 = int(np.floor(0.5 * (nq - 1)))
        hi = _old_select(buf, nq, k50)
        lo = _old_select(buf, k50 + 1, int(np.floor(0.1 * (nq - 1))))
    else:
        lo = np.nan
        hi = np.nan
    for i in range(L):
        sel[i] = cand[i] and q[i] >= lo and q[i] <= hi
    g[0] = g[1] = g[2] = 0.0
    _old_solve3(Y, sel, ld, g)
    mad = _old_lambert_mad(Y, ld, 1.0, g[0], g[1], g[2], sel, pred, res, buf)
    ninl = 0
    for i in range(L):
        inl[i] = cand[i] and abs(res[i]) <= 3.0 * mad + 1e-12 and pred[i] > 0.0
        if inl[i]:
            ninl += 1
    if ninl >= 6:
        _old_solve3(Y, inl, ld, g)
    alb = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    if g[2] > 1e-9:
        n0, n1, n2 = g[0] / alb, g[1] / alb, g[2] / alb
    else:
        n0, n1, n2 = 0.0, 0.0, 1.0
        alb = 0.0
    noise = _old_lambert_mad(Y, ld, alb, n0, n1, n2, cand, pred, res, buf)
    peak = 0.0
    spec_peak = 0.0
    dens = pred  # reuse
    for i in range(L):
        s = max(res[i], 0.0) if valid[p, i] and np.isfinite(res[i]) else 0.0
        dens[i] = s * conv[i]
        peak = max(peak, dens[i])
        spec_peak = max(spec_peak, s)
    lobe = spec_peak > 5.0 * noise and spec_peak > 0.02 * alb and peak > 0.0
    has_lobe[p] = lobe
    if lobe:
        thr = np.exp(-TRUNC) * peak
        us = 0.0
        mx = 0.0
        my = 0.0
        for i in range(L):
            u = dens[i] * area[i] if dens[i] >= thr else 0.0
            us += u
            mx += u * sxh[i]
            my += u * syh[i]
        us = max(us, 1e-300)
        mx /= us
        my /= us
        cxx = 0.0
        cyy = 0.0
        cxy = 0.0
        for i in range(L):
            u = dens[i] * area[i] if dens[i] >= thr else 0.0
            dx = sxh[i] - mx
            dy = syh[i] - my
            cxx += u * dx * dx
            cyy += u * dy * dy
            cxy += u * dx * dy
        cxx /= us
        cyy /= us
        cxy /= us
        tr = cxx + cyy
        disc = np.sqrt(max((cxx - cyy) ** 2 / 4 + cxy * cxy, 0.0))
        lam1 = tr / 2 + disc
        lam2 = max(tr / 2 - disc, 0.0)
        psi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
        s1 = min(max(np.sqrt(2 * lam1 / _K), SIGMA_INIT_MIN), SIGMA_INIT_MAX)
        s2 = min(max(np.sqrt(2 * lam2 / _K), SIGMA_INIT_MIN), SIGMA_INIT_MAX)
        theta[p, 0] = mx
        theta[p, 1] = my
        theta[p, 2] = psi % np.pi
        theta[p, 3] = np.log(s1)
        theta[p, 4] = np.log(s2)
    else:
        theta[p, 0] = n0 / n2
        theta[p, 1] = n1 / n2
        theta[p, 2] = 0.0
        theta[p, 3] = np.log(SIGMA_DEFAULT)
        theta[p, 4] = np.log(SIGMA_DEFAULT)
    for k in range(2):
        t = theta[p, k]
        if not np.isfinite(t):
            t = 0.0
        theta[p, k] = min(max(t, -3.0), 3.0)


if __name__ == "__main__":
    main()
