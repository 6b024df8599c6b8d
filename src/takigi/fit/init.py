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

from collections import namedtuple

import numba
import numpy as np
from numba import njit, prange

from takigi.fit.bundles import InitLights, InitStarts
from takigi.fit.memo import per_light_set
from takigi.models import geometry as geo

TRUNC = 2.0
_K = (1.0 - (1.0 + TRUNC) * np.exp(-TRUNC)) / (1.0 - np.exp(-TRUNC))
SIGMA_INIT_MIN = 0.02
SIGMA_INIT_MAX = 1.0
SIGMA_DEFAULT = 0.3
# A residual peak above ALT_NOISE x the noise, but not the 5 x of a lobe that stands out, still
# gives the lobe's moments as a second start (`theta_alt`): a broad lobe (sigma ~0.35) is
# partly absorbed into the photometric-stereo albedo, and its residual peak then sits at
# 2-5 x the diffuse fit's scatter; the LM starts from whichever start has the lower cost
# (kernel.lm_tile's theta_alt; docs/fit.md step 3). Pure noise reaches ~3.5 x (the largest of
# ~2,000 normal deviates), so that start is kept only where it fits better.
ALT_NOISE = 2.0
COS_GRAZING = float(np.cos(np.deg2rad(75.0)))   # step 1: lights with theta_l <= 75 deg


@per_light_set
def light_solid_angles(light_dirs: np.ndarray) -> np.ndarray:
    """Solid angle (sr) represented by each light: 1 / (kernel density of the light set).

    A Gaussian kernel of width ~1.5 x the mean spacing, normalised over the sphere;
    repeated directions (the OGM's 72 lights at theta = 0) share one cell. O(L^2): 8 ms for
    the OGM's 2,160 lights, so it is kept per light set (takigi.fit.memo; read-only)."""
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


def initialise(y, valid, light_dirs, view_dirs, omega, model_name: str, alt: bool = False):
    """Initial geometry theta (P, 5) = (a, b, psi, log sx, log sy) for a tile.

    y (P, L, 3) observations; valid (P, L) bool (all channels usable); light_dirs,
    view_dirs (L, 3); omega (L,) light solid angles. Also returns has_lobe (P,) bool, and
    with alt=True theta_alt (P, 5): the lobe moments where the residual peak is above
    ALT_NOISE x noise but no lobe stands out (NaN elsewhere; ALT_NOISE)."""
    P, L, _ = y.shape
    ld = np.asarray(light_dirs, dtype=np.float64)
    vd = np.asarray(view_dirs, dtype=np.float64)
    Y = np.where(valid, y.mean(axis=2), np.nan).astype(np.float64)
    lz = ld[:, 2]
    cand = valid & (lz >= COS_GRAZING)[None, :]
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
    weak = ~has_lobe & (spec_peak > ALT_NOISE * noise) & (spec_peak > 0.02 * albedo) & (peak > 0)
    top = dens >= np.exp(-TRUNC) * peak[:, None]
    u = np.where(top & (has_lobe | weak)[:, None], dens * area[None, :], 0.0)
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
    if not alt:
        return theta, has_lobe
    theta_alt = np.full((P, 5), np.nan)
    theta_alt[weak] = np.stack([np.clip(np.nan_to_num(mx), -3.0, 3.0), np.clip(np.nan_to_num(my), -3.0, 3.0),
                                np.mod(psi, np.pi), np.log(s1), np.log(s2)], axis=1)[weak]
    return theta, has_lobe, theta_alt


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


def init_light_constants(light_dirs, view_dirs, omega, model_name: str):
    """The per-light inputs of `initialise_fast`'s kernel, which depend on the light set
    alone (a fit computes them once, takigi.fit.fitlights), as a bundles.InitLights: the
    light directions as three contiguous columns (3, L) (the per-light passes vectorise),
    the half vectors' slopes sxh, syh (L,), the slope-space area of each light's cell (L,)
    and the model's half-vector conversion factor (L,), as in `initialise`; float32, as the
    kernel's passes (_init_texel) run."""
    ld = np.ascontiguousarray(light_dirs, dtype=np.float64)
    vd = np.ascontiguousarray(view_dirs, dtype=np.float64)
    h = ld + vd
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    sxh, syh = h[:, 0] / h[:, 2], h[:, 1] / h[:, 2]
    area = omega / (4.0 * np.sum(ld * h, axis=1) * h[:, 2] ** 3)
    conv = ld[:, 2] * vd[:, 2] if model_name == "paper" else vd[:, 2] * h[:, 2] ** 4
    consts = [np.ascontiguousarray(a, dtype=np.float32) for a in (ld.T, sxh, syh, area, conv)]
    for a in consts:         # read-only, as a fit keeps them: one compiled form of the kernel for every caller
        a.setflags(write=False)
    return InitLights(*consts)


def initialise_fast(y, valid, light_dirs, view_dirs, omega, model_name: str, alt: bool = False):
    """Compiled form of `initialise` (same steps, same order statistics, same alt; one
    texel per thread) on the fit's planar tile: y (P, 3, L), as core's tile preparation
    writes it (`initialise` takes (P, L, 3)). `initialise` is the reference; tests/fit hold the two together. y must be
    finite where valid (core's tile preparation guarantees it); a non-finite value counts
    nowhere (NaN as in `initialise`; there +inf would become a specular peak)."""
    return initialise_with(y, valid, init_light_constants(light_dirs, view_dirs, omega, model_name), alt)


def initialise_with(y, valid, consts, alt: bool = False):
    """`initialise_fast` with its lights given as their `init_light_constants` (a fit
    computes those once for all its tiles: takigi.fit.fitlights)."""
    P = y.shape[0]
    starts = InitStarts(np.empty((P, 5)), np.zeros(P, dtype=np.bool_), np.empty((P, 5)))
    _init_kernel(np.ascontiguousarray(y), np.ascontiguousarray(valid), InitLights(*consts), COS_GRAZING, starts)
    return tuple(starts) if alt else (starts.theta, starts.has_lobe)


@njit(cache=True, error_model="numpy")
def _select(a, n, k):
    """The k-th smallest (0-based) of a[:n] (finite values), reordering a[:n] in place so
    that a[:k] <= a[k] <= a[k+1:n]; no allocation, unlike np.partition, which copies. The
    same order statistic np.partition gives (tests/fit/test_speed_select.py).

    Quickselect (Hoare 1961) with a median-of-three pivot and a branch-free Lomuto
    partition: each element is swapped unconditionally and the boundary advances by the
    comparison's 0/1 (the branchy Hoare scheme mispredicts about every other comparison on
    these data). Values equal to the pivot are gathered by a second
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


N_BUCKETS = 1024    # histogram buckets of _select_pair (measured: the target bucket holds ~1 % of the values)
_INF_KEY = 0x7F800000    # the order key of float32 +inf


@njit(cache=True, error_model="numpy")
def _rank_bucket(cnt, k, j, c):
    """(t, c_t): the bucket t holding rank k and the number of values below it, scanning
    cnt from bucket j (c values below j): whole groups of 32 buckets first (each a
    vectorised sum), then bucket by bucket (a plain scan of 1,024 buckets: ~0.5 us)."""
    while j + 32 <= N_BUCKETS:
        gs = 0
        for i in range(j, j + 32):
            gs += cnt[i]
        if c + gs > k:
            break
        c += gs
        j += 32
    while c + cnt[j] <= k and j < N_BUCKETS - 1:
        c += cnt[j]
        j += 1
    return j, c


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _select_pair(v, n, k1, k2, s):
    """(k1-th, k2-th) smallest (0-based, k1 <= k2 < the number of finite values) of v[:n],
    v free of NaN (+inf allowed: entries left out, above every rank asked); v is not
    changed. The same order statistics as _select / np.partition (exact: the histogram
    only narrows where to look; tests/fit/test_speed_select.py).

    A histogram select (radix-select style, cf. Alabi et al. 2012, "Fast k-selection
    algorithms for graphics processing units"): each value's order key is the bit
    pattern of float32(v) made monotone as a signed integer (rounding to float32 is
    monotone, so x <= x' gives key(x) <= key(x'); the keys are log-spaced like the
    floats); N_BUCKETS buckets of equal key width span the finite keys; one counting
    pass finds the bucket of each rank; the values of those (about 1 % each) are copied
    out and _select runs on them alone. Four branch-free passes (three vectorise), a
    grouped bucket scan and one rarely-taken gather instead of quickselect's ~3.4 n
    data-dependent swaps, ~3x faster for the two ranks of ~2,000 values. (-0.0 keys below +0.0: they compare
    equal, so only a zero's sign can differ.) s: scratch (_Scratch)."""
    key = s.key
    for i in range(n):
        b = np.float32(v[i]).view(np.int32)      # rounding to float32 is monotone
        key[i] = b ^ ((b >> 31) & 0x7FFFFFFF)    # float order -> signed integer order
    kmin = np.int32(0x7FFFFFFF)
    kmax = np.int32(-0x7FFFFFFF)
    for i in range(n):      # separate from the loop above: then both vectorise
        k = key[i]
        kmin = min(kmin, k)
        kmax = max(kmax, k if k < _INF_KEY else np.int32(-0x7FFFFFFF))      # +inf: not in the range
    shift = 0
    while (np.int64(kmax) - np.int64(kmin)) >> shift >= N_BUCKETS:
        shift += 1
    for i in range(n):
        k = key[i]
        d = np.int32(np.uint32(k - kmin) >> shift)
        # +inf (left out): spread over 8 extra counters, never read; one shared counter
        # would make its increments a serial chain
        # (a finite value beyond float32's range has the +inf key: the last bucket)
        d = d if d < N_BUCKETS else np.int32(N_BUCKETS - 1)
        key[i] = d if v[i] < np.inf else np.int32(N_BUCKETS + (i & 7))
    cnt = s.cnt
    for j in range(N_BUCKETS + 8):
        cnt[j] = 0
    for i in range(n):
        cnt[np.uint32(key[i])] += 1
    t1, c1 = _rank_bucket(cnt, k1, 0, 0)
    t2, c2 = _rank_bucket(cnt, k2, t1, c1)
    b1 = s.b1
    b2 = s.b2
    m1 = 0
    m2 = 0
    for i in range(n):
        b = key[i]
        if (b == t1) | (b == t2):       # rare (two buckets' share of the values): predicted
            if b == t1:
                b1[m1] = v[i]
                m1 += 1
            if b == t2:
                b2[m2] = v[i]
                m2 += 1
    return _select(b1, m1, k1 - c1), _select(b2, m2, k2 - c2)


@njit(cache=True, error_model="numpy")      # no fast-math: `initialise`'s roundings, exactly
def _above_noise(v, n, nfin, spec_peak):
    """spec_peak > 5 noise, noise = 1.4826 median of the nfin finite values of v[:n] (the
    rest +inf; noise 0 where nfin = 0), as `initialise` decides it, without the median:
    m -> 5 (1.4826 m) is monotone, so the k-th smallest value m_k passes the test iff at
    least k + 1 values pass it (k = floor((nfin - 1) / 2)). One counting pass, which
    vectorises, instead of a selection."""
    if nfin == 0:
        return spec_peak > 0.0
    c = 0
    for i in range(n):
        c += 1 if 5.0 * (v[i] * 1.4826) < spec_peak else 0     # +inf never passes
    return c >= int(np.floor(0.5 * (nfin - 1))) + 1


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _solve3(a00, a01, a02, a11, a12, a22, b0, b1, b2, g):
    """g = A^-1 b for the symmetric normal equations A (upper triangle a..) of a 3-parameter
    linear least-squares fit, with the ridge 1e-9 trace(A) (Cramer's rule; LAPACK where
    A is not positive definite after the ridge)."""
    rid = 1e-9 * (a00 + a11 + a22) + 1e-300
    a00 += rid
    a11 += rid
    a22 += rid
    c00 = a11 * a22 - a12 * a12
    c01 = a12 * a02 - a01 * a22
    c02 = a01 * a12 - a11 * a02
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not det > 0.0:
        A = np.empty((3, 3))
        A[0, 0], A[0, 1], A[0, 2] = a00, a01, a02
        A[1, 0], A[1, 1], A[1, 2] = a01, a11, a12
        A[2, 0], A[2, 1], A[2, 2] = a02, a12, a22
        b = np.empty(3)
        b[0], b[1], b[2] = b0, b1, b2
        x = np.linalg.solve(A, b)
        g[0], g[1], g[2] = x[0], x[1], x[2]
        return
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    g[0] = (c00 * b0 + c01 * b1 + c02 * b2) / det
    g[1] = (c01 * b0 + c11 * b1 + c12 * b2) / det
    g[2] = (c02 * b0 + c12 * b1 + c22 * b2) / det


INIT_BLOCK = 8      # texels per parallel work item of _init_kernel (scratch allocated once per item)


# per-work-item scratch of _init_kernel (arrays of length L, float32 for the passes, float64
# for _select_pair's gathered values; cnt of N_BUCKETS + 8, g of 3)
_Scratch = namedtuple("_Scratch", "Y q v dens key cnt b1 b2 g")


@njit(cache=True)
def _scratch(L):
    return _Scratch(np.empty(L, np.float32), np.empty(L, np.float32), np.empty(L, np.float32),
                    np.empty(L, np.float32), np.empty(L, np.int32), np.empty(N_BUCKETS + 8, np.int32),
                    np.empty(L), np.empty(L), np.zeros(3))


@njit(parallel=True, cache=True)
def _init_kernel(y, valid, lights, cos75, starts):
    """`initialise` on every texel of y (P, 3, L) float32 planar with valid (P, L): lights
    (bundles.InitLights), cos75 the cosine of the grazing cut-off (COS_GRAZING); results into
    starts (bundles.InitStarts), written by _init_texel."""
    P = y.shape[0]
    for blk in prange((P + INIT_BLOCK - 1) // INIT_BLOCK):
        s = _scratch(lights.lcols.shape[1])
        for p in range(blk * INIT_BLOCK, min(P, (blk + 1) * INIT_BLOCK)):
            _init_texel(p, y, valid, lights, cos75, starts, s)


@njit(cache=True, error_model="numpy", fastmath=geo.FASTMATH)
def _init_texel(p, y, valid, lights, cos75, starts, s):
    """One texel of _init_kernel: `initialise`'s steps in six passes over the lights (the
    observations read once; two normal-equation sums; the two residual passes; the lobe
    moments), each branch-free (selects, 0/1 weights, counts kept as floats) so that it
    vectorises, plus two histogram selections (_select_pair: the 10th / 50th percentiles,
    the MAD) and one count (_above_noise, in place of the noise median). A light outside a
    step's set carries +inf in that step's value array (q, v), so no pass compacts.
    The passes run in float32 (the observations are float32; 16 lights per AVX-512 vector
    instead of 8), the 3 x 3 solves and the lobe's moments after their sums in float64:
    the starts differ from `initialise`'s (float64 throughout) by float32 rounding, ~1e-6 to
    2e-5 in theta on the tests' texels, with the same lobe decisions there. Speed:
    `python bench/bench_init.py`."""
    lcols, sxh, syh, area, conv = lights
    theta, has_lobe, theta_alt = starts
    L = lcols.shape[1]
    lx = lcols[0]
    ly = lcols[1]
    lz = lcols[2]
    Y, q, v, dens = s.Y, s.q, s.v, s.dens
    # float32 constants throughout the passes: a float64 literal would promote the loop
    zero = np.float32(0.0)
    one = np.float32(1.0)
    inf = np.float32(np.inf)
    c75 = np.float32(cos75)
    # 1-D views (planar y: one contiguous run per channel): 2-D indexing and bool loads keep
    # this loop scalar
    y0, y1, y2 = y[p, 0], y[p, 1], y[p, 2]
    vp = valid[p].view(np.uint8)
    nq = zero
    for i in range(L):
        yi = (y0[i] + y1[i] + y2[i]) / np.float32(3.0)
        fin = abs(yi) < inf
        yi = yi if fin else zero        # a non-finite value counts nowhere (as in `initialise`)
        ok = vp[i] != 0
        c = ok & (lz[i] >= c75) & fin
        Y[i] = yi
        q[i] = yi / max(lz[i], np.float32(1e-6)) if c else inf   # candidates (finite: valid observations)
        nq += one if c else zero
    if nq > 0:
        n = int(nq)
        # the 10th and 50th percentiles of the candidates' apparent albedo
        lo64, hi64 = _select_pair(q, L, int(np.floor(0.1 * (n - 1))), int(np.floor(0.5 * (n - 1))), s)
    else:
        lo64 = np.nan
        hi64 = np.nan
    lo = np.float32(lo64)     # exact: order statistics of float32 values
    hi = np.float32(hi64)
    # 1. Lambertian fit on the lights between the two percentiles
    a00 = a01 = a02 = a11 = a12 = a22 = b0 = b1 = b2 = zero
    for i in range(L):
        mf = one if (q[i] >= lo) & (q[i] <= hi) else zero
        x0, x1, x2 = lx[i], ly[i], lz[i]
        yw = mf * Y[i]
        b0 += yw * x0
        b1 += yw * x1
        b2 += yw * x2
        a00 += mf * x0 * x0
        a01 += mf * x0 * x1
        a02 += mf * x0 * x2
        a11 += mf * x1 * x1
        a12 += mf * x1 * x2
        a22 += mf * x2 * x2
    g = s.g
    g[0] = g[1] = g[2] = 0.0
    _solve3(np.float64(a00), np.float64(a01), np.float64(a02), np.float64(a11), np.float64(a12),
            np.float64(a22), np.float64(b0), np.float64(b1), np.float64(b2), g)
    g0, g1, g2 = np.float32(g[0]), np.float32(g[1]), np.float32(g[2])
    # robust sigma of its residuals over the same lights
    nm = zero
    for i in range(L):
        pr = g0 * lx[i] + g1 * ly[i] + g2 * lz[i]
        ar = abs(Y[i] - max(pr, zero))
        m = (q[i] >= lo) & (q[i] <= hi) & (ar < inf)
        v[i] = ar if m else inf
        nm += one if m else zero
    mad = 0.0
    if nm > 0:
        k = int(np.floor(0.5 * (int(nm) - 1)))
        mad = _select_pair(v, L, k, k, s)[0] * 1.4826
        if not np.isfinite(mad):
            mad = 0.0
    # 2. re-fit on the inliers
    thr = np.float32(3.0 * mad + 1e-12)
    a00 = a01 = a02 = a11 = a12 = a22 = b0 = b1 = b2 = zero
    ninl = zero
    for i in range(L):
        pr = g0 * lx[i] + g1 * ly[i] + g2 * lz[i]      # recomputed: cheaper than a store and a load
        mf = one if (q[i] < inf) & (abs(Y[i] - max(pr, zero)) <= thr) & (pr > zero) else zero
        x0, x1, x2 = lx[i], ly[i], lz[i]
        yw = mf * Y[i]
        b0 += yw * x0
        b1 += yw * x1
        b2 += yw * x2
        a00 += mf * x0 * x0
        a01 += mf * x0 * x1
        a02 += mf * x0 * x2
        a11 += mf * x1 * x1
        a12 += mf * x1 * x2
        a22 += mf * x2 * x2
        ninl += mf
    if ninl >= 6:
        _solve3(np.float64(a00), np.float64(a01), np.float64(a02), np.float64(a11), np.float64(a12),
                np.float64(a22), np.float64(b0), np.float64(b1), np.float64(b2), g)
    alb = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    if g[2] > 1e-9:
        n0, n1, n2 = g[0] / alb, g[1] / alb, g[2] / alb
    else:
        n0, n1, n2 = 0.0, 0.0, 1.0
        alb = 0.0
    a0, a1, a2 = np.float32(alb * n0), np.float32(alb * n1), np.float32(alb * n2)
    # 3. noise of the diffuse fit over the candidates, and the specular residual density
    nm = zero
    # the two peaks as integer maxima of the values' bit patterns (non-negative floats
    # order as their int32 patterns): integer max-reductions vectorise, float ones do not
    # without no-NaN fast-math
    pk = np.int32(0)
    pks = np.int32(0)
    for i in range(L):
        pr = a0 * lx[i] + a1 * ly[i] + a2 * lz[i]
        r = Y[i] - max(pr, zero)
        ar = abs(r)
        fin = ar < inf
        m = (q[i] < inf) & fin
        v[i] = ar if m else inf
        nm += one if m else zero
        sp = max(r, zero) if (vp[i] != 0) & fin else zero
        d = sp * conv[i]
        dens[i] = d
        pk = max(pk, np.float32(max(d, zero)).view(np.int32))      # max(0, .): `initialise` tests peak > 0 only
        pks = max(pks, np.float32(sp).view(np.int32))
    peak = np.float64(np.int32(pk).view(np.float32))
    spec_peak = np.float64(np.int32(pks).view(np.float32))
    # the noise (1.4826 x the median of v) enters only as spec_peak > 5 noise: decided by
    # counting, without selecting the median (_above_noise)
    lobe = _above_noise(v, L, int(nm), spec_peak) and spec_peak > 0.02 * alb and peak > 0.0
    # ALT_NOISE x noise < spec_peak  <=>  5 x noise < (5 / ALT_NOISE) x spec_peak
    weak = (not lobe) and spec_peak > 0.02 * alb and peak > 0.0 and _above_noise(v, L, int(nm),
                                                                                 (5.0 / ALT_NOISE) * spec_peak)
    has_lobe[p] = lobe
    for k in range(5):
        theta_alt[p, k] = np.nan
    if lobe or weak:
        thr = np.float32(np.exp(-TRUNC) * peak)
        # first and second moments in one pass; the second about the photometric normal's
        # slopes (c0, c1), near the lobe's axis, so that taking the mean out
        # (cxx = E[dx^2] - (mx - c0)^2) loses no precision
        c0 = np.float32(min(max(n0 / n2, -3.0), 3.0))
        c1 = np.float32(min(max(n1 / n2, -3.0), 3.0))
        # float32 sums (named apart from the float64 moments below: numba types a name once)
        wu = wx = wy = wxx = wyy = wxy = zero
        for i in range(L):
            u = dens[i] * area[i] if dens[i] >= thr else zero
            wu += u
            wx += u * sxh[i]
            wy += u * syh[i]
            dx = sxh[i] - c0
            dy = syh[i] - c1
            wxx += u * dx * dx
            wyy += u * dy * dy
            wxy += u * dx * dy
        us = max(np.float64(wu), 1e-300)
        mx = np.float64(wx) / us
        my = np.float64(wy) / us
        ex = mx - np.float64(c0)
        ey = my - np.float64(c1)
        cxx = np.float64(wxx) / us - ex * ex
        cyy = np.float64(wyy) / us - ey * ey
        cxy = np.float64(wxy) / us - ex * ey
        tr = cxx + cyy
        disc = np.sqrt(max((cxx - cyy) ** 2 / 4 + cxy * cxy, 0.0))
        lam1 = tr / 2 + disc
        lam2 = max(tr / 2 - disc, 0.0)
        psi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
        s1 = min(max(np.sqrt(2 * lam1 / _K), SIGMA_INIT_MIN), SIGMA_INIT_MAX)
        s2 = min(max(np.sqrt(2 * lam2 / _K), SIGMA_INIT_MIN), SIGMA_INIT_MAX)
        out = theta if lobe else theta_alt
        out[p, 0] = min(max(mx, -3.0), 3.0) if np.isfinite(mx) else 0.0
        out[p, 1] = min(max(my, -3.0), 3.0) if np.isfinite(my) else 0.0
        out[p, 2] = psi % np.pi
        out[p, 3] = np.log(s1)
        out[p, 4] = np.log(s2)
    if not lobe:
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
