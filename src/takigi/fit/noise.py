"""The noise level of each texel's observations, estimated from the data themselves.

Why: the fit's decisions (the multi-start, the extra lobes: reduced chi^2 > 3, the BIC
test) read the cost in units of the observations' variance. Arrays given without a
variance get unit variance (reduced chi^2 ~1e-4 on reflectance factors, so no decision
ever fires), and a variance that is wrong by a constant factor (an uncalibrated merge)
moves every decision the same way. So before the LM, each texel's noise scale s^2 (the
factor by which its given variance, unit variance without one, must be multiplied to
describe its scatter) is measured without any reflectance model, and where the given
variance is inconsistent with it, the weights become 1 / (s^2 var + f^2) (f the error
floor, docs/fit.md "Weights").

How (`scale_tile`): pseudo-residuals (Gasser, Sroka and Jennen-Steinmetz, "Residual
variance and residual pattern in nonlinear regression", Biometrika 73, 1986; Rice 1984
for the one-dimensional difference form): for a centre light i, the observation minus the
value a local quadratic in the light direction, fitted to its `NEIGHBOURS` nearest other
lights, predicts there, r_i = y_i - sum_j c_ij y_j. Reflectance is smooth in the light
direction away from specular peaks and shadow terminators, so there r_i is noise with
variance s^2 (v_i + sum_j c_ij^2 v_j) (v the given variance). z_i = r_i^2 / that is then
s^2 chi^2_1, and s^2 = median(z) / 0.4549 (the median of chi^2_1): the median ignores the
minority of lights where the quadratic cannot follow the signal (a lobe narrower than the
light spacing, a terminator). `CENTRES` centre lights spread over the fitted lights, all
three channels: ~190 values per texel, ~17 % relative standard error of s^2 (its cost: ~5 us
per texel of 2,160 lights, unloaded, against ~75 us for the whole single-lobe fit).

A given variance is judged per tile (`calibrate_tile`: the median s^2 of TILE_SAMPLE
texels), arrays without one per texel. Where the given variance is consistent (s^2 within
[1 / BAND, BAND]) the weights are not touched, so a fit of a correctly weighted capture is bit-identical to one that trusts its
variance; outside it, and always for arrays without variance (unit variance is no claim
about the noise), the weights are recalibrated (`apply_scale`). The estimate is floored at
S2_MIN so that noise-free data keep finite weights; the error floor then sets the scale.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from takigi.fit.init import _select
from takigi.fit.memo import per_light_set

NEIGHBOURS = 12          # lights of each local quadratic (6 coefficients)
CENTRES = 128            # centre lights per texel, of which the dimmer half are used (x 3 channels)
MIN_VALUES = 32          # fewer usable pseudo-residuals: no estimate (s^2 = 1, weights kept)
QUANTILE = 0.5           # of the pseudo-residuals z, scaled by chi^2_1's same quantile (the median)
CHI2_1_QUANTILE = 0.454936423119572   # scipy.stats.chi2(1).ppf(0.5)
BAND = 3.0               # a given variance within a factor BAND of the estimate is kept
GAIN_MAX = 4.0           # centres whose prediction amplifies noise more (sum c^2 > 4) are not used
CENTRE_MIN_Z = 0.2588190451   # cos 75 deg: centre lights no more grazing (as the initialisation's, init)
TILE_SAMPLE = 64         # texels per tile whose median scale judges a given variance (calibrate_tile)
S2_MIN = 1e-14           # floor of the estimate (variance units; unit-variance arrays: R^2)
S2_MAX = 1e12


def _local_coefficients(l, i, nb):
    """Weights c (k,) with sum_j c_j y_j the value at light i of the least-squares quadratic
    in the tangent-plane coordinates of l[i] through the lights nb; None if ill-posed."""
    n = l[i]
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    d = l[nb] - n
    u, v = d @ e1, d @ e2
    s = max(np.sqrt(np.mean(u * u + v * v)), 1e-12)
    u, v = u / s, v / s
    for X in (np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], 1), np.stack([np.ones_like(u), u, v], 1)):
        G = X.T @ X
        if np.linalg.cond(G) > 1e8:
            continue
        c = X @ np.linalg.solve(G, np.eye(X.shape[1])[0])
        if np.sum(c * c) <= GAIN_MAX:
            return c
    return None


@per_light_set
def pseudo_residual_filter(l):
    """For fitted light directions l (Lu, 3) in the fit's order: (M, 1 + NEIGHBOURS) int64
    indices (the centre, then its neighbours) and (M, 1 + NEIGHBOURS) float64 coefficients
    (1, then -c_j), so that r = sum coef * y[idx]. Centres: up to CENTRES lights evenly
    spaced in the fit's order (by falling z), those with a well-posed local quadratic."""
    from scipy.spatial import cKDTree
    l = np.asarray(l, np.float64)
    L = len(l)
    k = NEIGHBOURS
    if L < k + 1:
        return np.zeros((0, k + 1), np.int64), np.zeros((0, k + 1))
    _, nbrs = cKDTree(l).query(l, k=k + 1)
    # centres away from grazing light, where shadowing, sheen and Fresnel change fastest
    inner = np.flatnonzero(l[:, 2] >= CENTRE_MIN_Z)
    if len(inner) < k + 1:
        inner = np.arange(L)
    centres = inner[np.unique(np.linspace(0, len(inner) - 1, min(CENTRES, len(inner))).round().astype(np.int64))]
    idx, coef = [], []
    for i in centres:
        nb = np.array([j for j in nbrs[i] if j != i][:k], np.int64)
        c = _local_coefficients(l, i, nb)
        if c is None:
            continue
        idx.append(np.concatenate([[i], nb]))
        coef.append(np.concatenate([[1.0], -c]))
    if not idx:
        return np.zeros((0, k + 1), np.int64), np.zeros((0, k + 1))
    out = np.ascontiguousarray(np.array(idx, np.int64)), np.ascontiguousarray(np.array(coef, np.float64))
    for a in out:
        a.setflags(write=False)
    return out


@njit(parallel=True, cache=True)
def _scale_kernel(y, w, sel, idx, coef, f2, s2, nused):
    M, k1 = idx.shape
    for t in prange(sel.shape[0]):
        p = sel[t]
        s2[p] = 1.0
        nused[p] = 0
        if M == 0:
            continue
        # the dimmer half of the centres by their neighbours' mean (channel mean): specular
        # lobes, where the local quadratic cannot follow the signal, are in the brighter half
        level = np.empty(M)
        for m in range(M):
            acc = 0.0
            for j in range(1, k1):
                q = idx[m, j]
                acc += y[p, 0, q] + y[p, 1, q] + y[p, 2, q]
            level[m] = acc
        cut = _select(level.copy(), M, (M - 1) // 2)
        z = np.empty(3 * M)
        n = 0
        for c in range(3):
            for m in range(M):
                if level[m] > cut:
                    continue
                r = 0.0
                vr = 0.0
                ok = True
                for j in range(k1):
                    q = idx[m, j]
                    wq = w[p, c, q]
                    if not wq > 0.0:
                        ok = False
                        break
                    vq = max(1.0 / wq - f2, 0.0)
                    cj = coef[m, j]
                    r += cj * y[p, c, q]
                    vr += cj * cj * vq
                if ok and vr > 0.0:
                    z[n] = r * r / vr
                    n += 1
        nused[p] = n
        if n > 0:
            s2[p] = _select(z, n, int(QUANTILE * (n - 1) + 0.5)) / CHI2_1_QUANTILE


def scale_tile(y, w, active, lights_l, floor2):
    """Noise scale s^2 (P,) of each texel of a prepared tile (module docstring): y, w (P, 3, L)
    float32 planar (core's preparation), active (P,) bool (or an int array of the texels to
    estimate), lights_l (L, 3) the fitted lights in the same order, floor2 the squared error
    floor the preparation added to the variance (0 for unit-variance arrays). Texels not
    estimated and those with fewer than MIN_VALUES usable pseudo-residuals get 1. Returns
    (s2, n_values)."""
    idx, coef = pseudo_residual_filter(np.asarray(lights_l, np.float64))
    P = y.shape[0]
    s2 = np.ones(P)
    nused = np.zeros(P, np.int64)
    sel = np.asarray(active)
    sel = np.flatnonzero(sel) if sel.dtype == np.bool_ else np.ascontiguousarray(sel, np.int64)
    _scale_kernel(y, w, sel, idx, coef, float(floor2), s2, nused)
    s2 = np.where(nused >= MIN_VALUES, np.clip(s2, S2_MIN, S2_MAX), 1.0)
    return s2, nused


def calibrate_tile(y, w, active, lights_l, floor2_prep, floor2, unweighted):
    """Estimate and apply the noise scale of a prepared tile in place (core.fit_tile); returns
    s2 (P,): the factor the weights' variance was multiplied by (1: kept; NaN: inactive).

    Unit-variance arrays: every texel its own s^2 (the noise level in reflectance units,
    which differs between bright and dark texels). A given variance: its scale is a property
    of the capture chain, not of the texel, so it is estimated on up to TILE_SAMPLE texels
    spread over the tile and judged by their median (precise, and ~1/16 of the per-texel
    cost for a 32 x 32 tile); where that is outside [1 / BAND, BAND] every active texel's
    variance is multiplied by it."""
    active = np.asarray(active, np.bool_)
    P = len(active)
    out = np.full(P, np.nan)
    act = np.flatnonzero(active)
    if act.size == 0:
        return out
    if unweighted:
        s2, _ = scale_tile(y, w, act, lights_l, floor2_prep)
        apply_scale(w, act, s2, floor2_prep, floor2)
        out[act] = s2[act]
        return out
    sample = act[np.unique(np.linspace(0, act.size - 1, min(TILE_SAMPLE, act.size)).round().astype(np.int64))]
    s2, n = scale_tile(y, w, sample, lights_l, floor2_prep)
    good = sample[n[sample] >= MIN_VALUES]
    scale = float(np.median(s2[good])) if good.size else 1.0
    if (1.0 / BAND) <= scale <= BAND:
        out[act] = 1.0
        return out
    apply_scale(w, act, np.full(P, scale), floor2_prep, floor2)
    out[act] = scale
    return out


def needs_scale(s2, unweighted):
    """(P,) bool: texels whose weights `apply_scale` recalibrates: every texel of unit-variance
    arrays, else those whose estimate is outside [1 / BAND, BAND] of the given variance."""
    s2 = np.asarray(s2)
    if unweighted:
        return np.ones(s2.shape, np.bool_)
    return (s2 > BAND) | (s2 < 1.0 / BAND)


@njit(parallel=True, cache=True)
def _apply_kernel(w, sel, s2, f2_prep, f2_new):
    for t in prange(sel.shape[0]):
        p = sel[t]
        s = s2[p]
        for c in range(3):
            for i in range(w.shape[2]):
                wi = w[p, c, i]
                if wi > 0.0:
                    v = max(1.0 / np.float64(wi) - f2_prep, 0.0)
                    w[p, c, i] = np.float32(1.0 / (s * v + f2_new))


def apply_scale(w, sel, s2, floor2_prep, floor2):
    """In place: w = 1 / (s2 v + floor2) for the texels sel (int array), v = 1 / w - floor2_prep
    the variance the preparation weighted by (excluded observations, w = 0, stay excluded).
    floor2_prep: the squared floor the preparation used (0 for unit-variance arrays), floor2:
    the fit's squared error floor. s2 is floored at S2_MIN, so the weights stay finite."""
    sel = np.ascontiguousarray(sel, np.int64)
    if sel.size:
        _apply_kernel(w, sel, np.asarray(s2, np.float64), float(floor2_prep), float(floor2))
