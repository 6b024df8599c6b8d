"""Robust initialisation of the per-texel fit (issue 3), vectorised over a tile (numpy).

1. Normal and diffuse albedo: Lambertian photometric stereo (Woodham 1980) on the luminance
   Y = mean(R, G, B), using only lights that are neither shadowed nor specular: among valid
   lights with theta_l <= 75 deg, those whose apparent albedo Y / l_z lies between the
   10th and 50th percentile of the texel's own values (shadowed lights fall below,
   specular ones above), then one re-fit on the inliers |Y - g.l| < 3 MAD.
2. Specular lobe: the residual s = Y - rho_d,Y max(l.N, 0) (clipped at 0) is turned into
   samples of the slope-space lobe density at the half vectors' slopes
   (h_x/h_z, h_y/h_z), with each light's area in slope space,
   Omega_l / (4 (l.h) h_z^3) (Omega_l the light's solid angle: kernel density estimate
   over the light set). Over the lights where the density exceeds exp(-TRUNC) of its
   peak: the first moment is the lobe axis (the half vector at the specular peak, to
   sub-sample precision: it gives N where a lobe is present), the second moments give
   sigma_x, sigma_y, psi: for a Gaussian exp(-rho^2) truncated at rho^2 < a the second
   moment along an axis is (k(a)/2) sigma^2, k(a) = (1 - (1+a) e^-a) / (1 - e^-a).
   Approximations: macro cosines (l_z, v_z) in the density conversion, G = 1, the sample
   frame's slope plane instead of the (unknown) lobe frame's.
3. Where no lobe stands out of the noise (peak residual < 5 robust sigma of the
   photometric residual, or < 2 % of the diffuse level), N is the photometric normal and
   the lobe starts isotropic at sigma = 0.3.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from takigi.models import geometry as geo

TRUNC = 2.0
_K = (1.0 - (1.0 + TRUNC) * np.exp(-TRUNC)) / (1.0 - np.exp(-TRUNC))
SIGMA_INIT_MIN = 0.02
SIGMA_INIT_MAX = 1.0
SIGMA_DEFAULT = 0.3


def light_solid_angles(light_dirs: np.ndarray) -> np.ndarray:
    """Solid angle (sr) represented by each light: 1 / (kernel density of the light set).

    A Gaussian kernel of width ~1.5 x the mean spacing, normalised over the sphere;
    repeated directions (the OGM's 72 lights at theta = 0) share one cell."""
    l = np.ascontiguousarray(light_dirs, dtype=np.float64)
    n = len(l)
    bw = 1.5 * np.sqrt(2.0 * np.pi / max(n, 1))
    out = np.empty(n)
    with numba.parallel_chunksize(8):     # dynamic: robust to a busy core
        _kde(l, bw, out)
    return 1.0 / out


@njit(parallel=True, cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _kde(l, bw, out):
    inv = 1.0 / (2.0 * bw * bw)
    lx = np.ascontiguousarray(l[:, 0])
    ly = np.ascontiguousarray(l[:, 1])
    lz = np.ascontiguousarray(l[:, 2])
    for i in prange(l.shape[0]):
        s = 0.0
        for j in range(l.shape[0]):    # vectorised: geo.exp_neg instead of np.exp
            c = min(max(lx[i] * lx[j] + ly[i] * ly[j] + lz[i] * lz[j], -1.0), 1.0)
            e = 2.0 * (1.0 - c) * inv      # chord^2 ~ angle^2 for small angles
            # exp_neg is exact to 2e-15 up to EXP_NEG_MAX; beyond, the kernel is < 2e-19: 0
            s += geo.exp_neg(e) if e <= geo.EXP_NEG_MAX else 0.0
        out[i] = s * inv / np.pi


def initialise(y, valid, light_dirs, view_dirs, omega, model_name: str):
    """Initial geometry theta (P, 5) = (a, b, psi, log sx, log sy) for a tile.

    y (P, L, 3) observations; valid (P, L) bool (all channels usable); light_dirs,
    view_dirs (L, 3); omega (L,) light solid angles. Also returns has_lobe (P,) bool."""
    P, L, _ = y.shape
    ld = np.asarray(light_dirs, dtype=np.float64)
    vd = np.asarray(view_dirs, dtype=np.float64)
    Y = np.where(valid, y.mean(axis=2), np.nan).astype(np.float64)
    lz = ld[:, 2]
    cand = valid & (lz >= np.cos(np.deg2rad(75.0)))[None, :]
    q = np.where(cand, Y / np.maximum(lz, 1e-6)[None, :], np.nan)
    lo, hi = _row_quantiles(q, (0.10, 0.50))
    sel = cand & (q >= lo[:, None]) & (q <= hi[:, None])
    g = _lstsq_normal(Y, sel, ld)
    with np.errstate(all="ignore"):
        pred = g @ ld.T
        res = Y - np.maximum(pred, 0.0)
        mad = _row_quantiles(np.abs(np.where(sel, res, np.nan)), (0.5,))[0] * 1.4826
    mad = np.where(np.isfinite(mad), mad, 0.0)
    inl = cand & (np.abs(res) <= 3 * mad[:, None] + 1e-12) & (pred > 0)
    enough = inl.sum(axis=1) >= 6
    g2 = _lstsq_normal(Y, inl, ld)
    g = np.where(enough[:, None], g2, g)
    albedo = np.linalg.norm(g, axis=1)
    n_ps = np.where((g[:, 2] > 1e-9)[:, None], g / np.maximum(albedo, 1e-300)[:, None], [0.0, 0.0, 1.0])
    albedo = np.where(g[:, 2] > 1e-9, albedo, 0.0)
    # noise of the diffuse fit, re-estimated on the final inliers
    with np.errstate(all="ignore"):
        pred = np.maximum((n_ps * albedo[:, None]) @ ld.T, 0.0)
        res = Y - pred
        noise = _row_quantiles(np.abs(np.where(cand, res, np.nan)), (0.5,))[0] * 1.4826
    noise = np.where(np.isfinite(noise), noise, 0.0)

    # specular lobe moments in slope space
    h = ld + vd
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    sx_h, sy_h = h[:, 0] / h[:, 2], h[:, 1] / h[:, 2]
    area = omega / (4.0 * np.sum(ld * h, axis=1) * h[:, 2] ** 3)
    if model_name == "paper":
        conv = lz * vd[:, 2]                          # D = s cos_i cos_r / rho_s
    else:
        conv = vd[:, 2] * h[:, 2] ** 4                # P22 = s cos_r hz^4 * 4 / (pi rho_s G)
    spec = np.where(valid, np.maximum(np.nan_to_num(res), 0.0), 0.0)
    dens = spec * conv[None, :]
    peak = dens.max(axis=1)
    spec_peak = spec.max(axis=1)
    has_lobe = (spec_peak > 5 * noise) & (spec_peak > 0.02 * albedo) & (peak > 0)
    top = dens >= np.exp(-TRUNC) * peak[:, None]
    u = np.where(top & has_lobe[:, None], dens * area[None, :], 0.0)
    usum = np.maximum(u.sum(axis=1), 1e-300)
    mx = (u * sx_h).sum(axis=1) / usum
    my = (u * sy_h).sum(axis=1) / usum
    dx = sx_h[None, :] - mx[:, None]
    dy = sy_h[None, :] - my[:, None]
    cxx = (u * dx * dx).sum(axis=1) / usum
    cyy = (u * dy * dy).sum(axis=1) / usum
    cxy = (u * dx * dy).sum(axis=1) / usum
    tr = cxx + cyy
    disc = np.sqrt(np.maximum((cxx - cyy) ** 2 / 4 + cxy ** 2, 0.0))
    lam1 = tr / 2 + disc
    lam2 = np.maximum(tr / 2 - disc, 0.0)
    psi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    s1 = np.clip(np.sqrt(2 * lam1 / _K), SIGMA_INIT_MIN, SIGMA_INIT_MAX)
    s2 = np.clip(np.sqrt(2 * lam2 / _K), SIGMA_INIT_MIN, SIGMA_INIT_MAX)

    theta = np.empty((P, 5))
    a_ps, b_ps = n_ps[:, 0] / n_ps[:, 2], n_ps[:, 1] / n_ps[:, 2]
    theta[:, 0] = np.where(has_lobe, mx, a_ps)
    theta[:, 1] = np.where(has_lobe, my, b_ps)
    theta[:, 2] = np.where(has_lobe, np.mod(psi, np.pi), 0.0)
    theta[:, 3] = np.log(np.where(has_lobe, s1, SIGMA_DEFAULT))
    theta[:, 4] = np.log(np.where(has_lobe, s2, SIGMA_DEFAULT))
    theta[:, :2] = np.clip(np.nan_to_num(theta[:, :2]), -3.0, 3.0)
    return theta, has_lobe


def _row_quantiles(x, qs):
    """Per-row quantiles ignoring NaN: the order statistic at floor(q (n - 1)) of the n
    finite values of each row (NaN for a row without any). Parallel numba sort per row."""
    qs = np.asarray(qs, dtype=np.float64)
    out = np.empty((len(qs), x.shape[0]))
    _quantiles_kernel(np.ascontiguousarray(x, dtype=np.float64), qs, out)
    return list(out)


@njit(parallel=True, cache=True)
def _quantiles_kernel(x, qs, out):
    for p in prange(x.shape[0]):
        row = x[p]
        vals = np.empty(row.shape[0])
        n = 0
        for i in range(row.shape[0]):
            if np.isfinite(row[i]):
                vals[n] = row[i]
                n += 1
        if n == 0:
            for j in range(qs.shape[0]):
                out[j, p] = np.nan
            continue
        for j in range(qs.shape[0]):
            k = int(np.floor(qs[j] * (n - 1)))
            out[j, p] = np.partition(vals[:n], k)[k]      # O(n) selection, not a sort


def _lstsq_normal(Y, mask, ld):
    """g (P, 3) minimising sum_mask (Y - g.l)^2, batched 3x3 normal equations."""
    m = mask.astype(np.float64)
    Yz = np.where(mask, Y, 0.0)
    A = (m @ (ld[:, :, None] * ld[:, None, :]).reshape(-1, 9)).reshape(-1, 3, 3)   # BLAS, not einsum
    b = Yz @ ld
    A += np.eye(3)[None] * (1e-9 * np.trace(A, axis1=1, axis2=2)[:, None, None] + 1e-300)
    return np.linalg.solve(A, b[..., None])[..., 0]


def initialise_fast(y, valid, light_dirs, view_dirs, omega, model_name: str):
    """Compiled form of `initialise` (same steps, same order statistics; one texel per
    thread). `initialise` is the reference; tests/fit hold the two together."""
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
    _init_kernel(np.ascontiguousarray(y), np.ascontiguousarray(valid), ld, sxh, syh, area, conv,
                 float(np.cos(np.deg2rad(75.0))), theta, has_lobe)
    return theta, has_lobe


@njit(cache=True, error_model="numpy")
def _select(a, n, k):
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
def _lambert_mad(Y, ld, scale, n0, n1, n2, mask, pred, res, buf):
    """Robust sigma (1.4826 MAD, 0 if undefined) of the Lambertian residuals
    res = Y - max(pred, 0), pred = scale (n . l), over the lights in mask; fills pred, res."""
    nm = 0
    for i in range(Y.shape[0]):
        pred[i] = scale * (n0 * ld[i, 0] + n1 * ld[i, 1] + n2 * ld[i, 2])
        res[i] = Y[i] - max(pred[i], 0.0)
        if mask[i]:
            buf[nm] = abs(res[i])
            nm += 1
    mad = _median_abs(buf, nm) * 1.4826
    return mad if np.isfinite(mad) else 0.0


@njit(cache=True)
def _median_abs(vals, n):
    if n == 0:
        return np.nan
    return _select(vals, n, int(np.floor(0.5 * (n - 1))))


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _solve3(Y, use, ld, g):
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


INIT_BLOCK = 8      # texels per parallel work item of _init_kernel (scratch allocated once per item)


@njit(parallel=True, cache=True)
def _init_kernel(y, valid, ld, sxh, syh, area, conv, cos75, theta, has_lobe):
    L = ld.shape[0]
    P = y.shape[0]
    for blk in prange((P + INIT_BLOCK - 1) // INIT_BLOCK):
        Y = np.empty(L)
        cand = np.zeros(L, dtype=np.bool_)
        q = np.empty(L)
        buf = np.empty(L)
        sel = np.zeros(L, dtype=np.bool_)
        res = np.empty(L)
        pred = np.empty(L)
        inl = np.zeros(L, dtype=np.bool_)
        g = np.zeros(3)
        for p in range(blk * INIT_BLOCK, min(P, (blk + 1) * INIT_BLOCK)):
            _init_texel(p, y, valid, ld, sxh, syh, area, conv, cos75, theta, has_lobe, Y, cand, q, buf, sel, res,
                        pred, inl, g)


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _init_texel(p, y, valid, ld, sxh, syh, area, conv, cos75, theta, has_lobe, Y, cand, q, buf, sel, res, pred, inl,
                g):
    """One texel of _init_kernel (scratch arrays of length L passed in)."""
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
        hi = _select(buf, nq, k50)
        lo = _select(buf, k50 + 1, int(np.floor(0.1 * (nq - 1))))
    else:
        lo = np.nan
        hi = np.nan
    for i in range(L):
        sel[i] = cand[i] and q[i] >= lo and q[i] <= hi
    g[0] = g[1] = g[2] = 0.0
    _solve3(Y, sel, ld, g)
    mad = _lambert_mad(Y, ld, 1.0, g[0], g[1], g[2], sel, pred, res, buf)
    ninl = 0
    for i in range(L):
        inl[i] = cand[i] and abs(res[i]) <= 3.0 * mad + 1e-12 and pred[i] > 0.0
        if inl[i]:
            ninl += 1
    if ninl >= 6:
        _solve3(Y, inl, ld, g)
    alb = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    if g[2] > 1e-9:
        n0, n1, n2 = g[0] / alb, g[1] / alb, g[2] / alb
    else:
        n0, n1, n2 = 0.0, 0.0, 1.0
        alb = 0.0
    noise = _lambert_mad(Y, ld, alb, n0, n1, n2, cand, pred, res, buf)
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
