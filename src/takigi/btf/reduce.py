"""Reduce a Gaussian mixture in slope space to K components (issue 4, item 2).

The coarser level of the pyramid keeps K lobes per texel out of the up to 4K lobes of its
2 x 2 children. Each lobe is a 2-D Gaussian in texel-frame slope space (takigi.btf.lobes)
with an RGB mass; its scalar weight is the mass's Rec.709 luminance.

Algorithm (after Goldberger and Roweis, "Hierarchical clustering of a mixture model",
NIPS 2005, the hard-assignment form of Vasconcelos and Lippman's hierarchical EM):

1. Initialise by greedy Runnalls merging (Runnalls, "Kullback-Leibler approach to Gaussian
   mixture reduction", IEEE TAES 2007): repeatedly merge the pair (i, j) of least cost

       B(i, j) = 1/2 [ (w_i + w_j) ln det Sigma_ij - w_i ln det Sigma_i - w_j ln det Sigma_j ]

   (Sigma_ij the moment-matched covariance of the pair) until K remain.
2. Iterate (at most `iterations` times, stopping when no assignment changes):
   E-step: assign each input lobe f_i to the output g_j of least closed-form KL(f_i || g_j),

       KL = 1/2 [ tr(Sg^-1 Sf) + d^T Sg^-1 d - 2 + ln(det Sg / det Sf) ],  d = mu_g - mu_f;

   M-step: each output is the moment-matched merge of its inputs (weights w_i):

       mu = sum w_i mu_i / W,  Sigma = sum w_i (Sigma_i + (mu_i - mu)(mu_i - mu)^T) / W,

   and its RGB mass is the sum of its inputs' masses. The objective sum_i w_i KL(f_i||g_pi(i))
   never increases (Goldberger and Roweis, section 3).

With K = 1 both steps give the moment-matched single Gaussian of all inputs: exactly
LEAN mapping's first and second slope moments (Olano and Baker, "LEAN mapping", I3D 2010),
weighted by lobe mass. Moment matching is associative, so K = 1 at level l equals the
moment match of every level-0 lobe under the texel's footprint.

Weights. The RGB mass of every output is the sum of its inputs' masses (energy is
conserved). The weights of the moments, of the Runnalls cost and of the EM objective are
either the inputs' mass luminance (`peak=False`: the literal hierarchical EM; K = 1 is then
exactly LEAN) or their *peak height* mass / sqrt(det Sigma) (`peak=True`, the default of
takigi.btf.build_pyramid for K >= 2). Reflectance error is dominated by the brightest,
sharpest lobes (a lobe's L2 energy per unit mass is proportional to 1/sqrt(det Sigma));
mass-weighted moments smear a sharp gold glint over the broad silk lobes beside it, peak-
weighted moments keep its shape and only add the others' mass (docs/btf.md measures both).

APPROXIMATION: the shape of a merged lobe is fitted to the luminance-weighted mixture, so
lobes of different colour share one shape; each output keeps the summed RGB mass.

`reduce_level` (numba, parallel over rows of coarse texels) is the fast kernel;
`reduce_mixture_reference` is the plain reference the tests hold it to.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

L_R, L_G, L_B = 0.2126, 0.7152, 0.0722
EMPTY_VAR = 0.5        # placeholder covariance diagonal of an empty slot (sigma = 1)


# ----------------------------------------------------------------------------- kernel
@njit(cache=True, inline="always")
def _det(c):
    return c[0] * c[2] - c[1] * c[1]


@njit(cache=True)
def _merge_into(wa, ma, ca, wb, mb, cb, out_m, out_c):
    """Moment-matched merge of (wa, ma, ca) and (wb, mb, cb); returns the total weight."""
    w = wa + wb
    fa = wa / w
    fb = wb / w
    mx = fa * ma[0] + fb * mb[0]
    my = fa * ma[1] + fb * mb[1]
    dax, day = ma[0] - mx, ma[1] - my
    dbx, dby = mb[0] - mx, mb[1] - my
    out_c[0] = fa * (ca[0] + dax * dax) + fb * (cb[0] + dbx * dbx)
    out_c[1] = fa * (ca[1] + dax * day) + fb * (cb[1] + dbx * dby)
    out_c[2] = fa * (ca[2] + day * day) + fb * (cb[2] + dby * dby)
    out_m[0] = mx
    out_m[1] = my
    return w


@njit(cache=True)
def _kl(mf, cf, mg, cg):
    """KL(f || g) between 2-D Gaussians given as mean (2) and packed covariance (xx, xy, yy)."""
    dg = _det(cg)
    df = _det(cf)
    i0 = cg[2] / dg
    i1 = -cg[1] / dg
    i2 = cg[0] / dg
    tr = i0 * cf[0] + 2.0 * i1 * cf[1] + i2 * cf[2]
    dx = mg[0] - mf[0]
    dy = mg[1] - mf[1]
    maha = i0 * dx * dx + 2.0 * i1 * dx * dy + i2 * dy * dy
    return 0.5 * (tr + maha - 2.0 + np.log(dg / df))


@njit(cache=True)
def _reduce_texel(n, iw, im, ic, ims, K, iterations, om, oc, oms, ow,
                  cw, cm, cc, cms, lab, alive, tm, tc):
    """Reduce n input lobes (iw, im, ic, ims) to at most K outputs (om, oc, oms, ow), sorted
    by weight, empty slots with weight 0. cw..tc are scratch arrays."""
    for j in range(K):
        ow[j] = 0.0
        om[j, 0] = 0.0
        om[j, 1] = 0.0
        oc[j, 0] = EMPTY_VAR
        oc[j, 1] = 0.0
        oc[j, 2] = EMPTY_VAR
        for c in range(3):
            oms[j, c] = 0.0
    if n == 0:
        return
    # working copy of the components; lab[i] = index of the component input i belongs to
    for i in range(n):
        cw[i] = iw[i]
        cm[i, 0] = im[i, 0]
        cm[i, 1] = im[i, 1]
        for c in range(3):
            cc[i, c] = ic[i, c]
            cms[i, c] = ims[i, c]
        lab[i] = i
        alive[i] = True
    count = n
    # 1. greedy Runnalls merge down to K components
    while count > K:
        best = np.inf
        bi = -1
        bj = -1
        for i in range(n):
            if not alive[i]:
                continue
            for j in range(i + 1, n):
                if not alive[j]:
                    continue
                w = _merge_into(cw[i], cm[i], cc[i], cw[j], cm[j], cc[j], tm, tc)
                cost = 0.5 * (w * np.log(_det(tc)) - cw[i] * np.log(_det(cc[i]))
                              - cw[j] * np.log(_det(cc[j])))
                if cost < best:
                    best = cost
                    bi = i
                    bj = j
        w = _merge_into(cw[bi], cm[bi], cc[bi], cw[bj], cm[bj], cc[bj], tm, tc)
        cw[bi] = w
        cm[bi, 0] = tm[0]
        cm[bi, 1] = tm[1]
        for c in range(3):
            cc[bi, c] = tc[c]
            cms[bi, c] += cms[bj, c]
        alive[bj] = False
        for i in range(n):
            if lab[i] == bj:
                lab[i] = bi
        count -= 1
    # compact the survivors into slots 0..count-1 and relabel
    slot = np.empty(n, dtype=np.int64)
    s = 0
    for i in range(n):
        if alive[i]:
            slot[i] = s
            ow[s] = cw[i]
            om[s, 0] = cm[i, 0]
            om[s, 1] = cm[i, 1]
            for c in range(3):
                oc[s, c] = cc[i, c]
                oms[s, c] = cms[i, c]
            s += 1
    for i in range(n):
        lab[i] = slot[lab[i]]
    # 2. hard-assignment hierarchical EM
    if count > 1:
        for _ in range(iterations):
            changed = False
            for i in range(n):            # E-step: least KL(f_i || g_j)
                best = np.inf
                bj = lab[i]
                for j in range(count):
                    if ow[j] <= 0.0:
                        continue
                    d = _kl(im[i], ic[i], om[j], oc[j])
                    if d < best:
                        best = d
                        bj = j
                if bj != lab[i]:
                    changed = True
                    lab[i] = bj
            if not changed:
                break
            for j in range(count):        # M-step: moment matching of each group
                w = 0.0
                mx = 0.0
                my = 0.0
                for c in range(3):
                    oms[j, c] = 0.0
                for i in range(n):
                    if lab[i] == j:
                        w += iw[i]
                        mx += iw[i] * im[i, 0]
                        my += iw[i] * im[i, 1]
                        for c in range(3):
                            oms[j, c] += ims[i, c]
                ow[j] = w
                if w <= 0.0:
                    om[j, 0] = 0.0
                    om[j, 1] = 0.0
                    oc[j, 0] = EMPTY_VAR
                    oc[j, 1] = 0.0
                    oc[j, 2] = EMPTY_VAR
                    continue
                mx /= w
                my /= w
                c0 = 0.0
                c1 = 0.0
                c2 = 0.0
                for i in range(n):
                    if lab[i] == j:
                        dx = im[i, 0] - mx
                        dy = im[i, 1] - my
                        c0 += iw[i] * (ic[i, 0] + dx * dx)
                        c1 += iw[i] * (ic[i, 1] + dx * dy)
                        c2 += iw[i] * (ic[i, 2] + dy * dy)
                om[j, 0] = mx
                om[j, 1] = my
                oc[j, 0] = c0 / w
                oc[j, 1] = c1 / w
                oc[j, 2] = c2 / w
    # output weight = luminance of the output's mass; sort slots by it (insertion sort, K <= 4)
    for j in range(K):
        if ow[j] > 0.0:
            ow[j] = L_R * oms[j, 0] + L_G * oms[j, 1] + L_B * oms[j, 2]
    for a in range(1, K):
        b = a
        while b > 0 and ow[b] > ow[b - 1]:
            ow[b], ow[b - 1] = ow[b - 1], ow[b]
            for c in range(2):
                om[b, c], om[b - 1, c] = om[b - 1, c], om[b, c]
            for c in range(3):
                oc[b, c], oc[b - 1, c] = oc[b - 1, c], oc[b, c]
                oms[b, c], oms[b - 1, c] = oms[b - 1, c], oms[b, c]
            b -= 1


@njit(cache=True, parallel=True)
def reduce_level(mean, cov, mass, K, iterations, out_mean, out_cov, out_mass, out_weight, peak=False):
    """One pyramid step: texel (y, x) of the output gathers the lobes of its children
    (2y + dy) mod H, (2x + dx) mod W (wrap-around: the swatch tiles), dy, dx in {0, 1},
    each with a quarter of its mass (reflectance averages over area).

    mean (H, W, Kin, 2), cov (H, W, Kin, 3) packed (xx, xy, yy), mass (H, W, Kin, 3);
    outputs (H2, W2, K, ...) and out_weight (H2, W2, K) luminance of each output's mass.
    peak: weight each input by its peak height (mass / sqrt(det Sigma)) instead of its mass
    (module docstring, "Weights")."""
    H, W, Kin = mean.shape[0], mean.shape[1], mean.shape[2]
    H2, W2 = out_mean.shape[0], out_mean.shape[1]
    nmax = 4 * Kin
    for py in prange(H2):
        iw = np.empty(nmax)
        im = np.empty((nmax, 2))
        ic = np.empty((nmax, 3))
        ims = np.empty((nmax, 3))
        cw = np.empty(nmax)
        cm = np.empty((nmax, 2))
        cc = np.empty((nmax, 3))
        cms = np.empty((nmax, 3))
        lab = np.empty(nmax, dtype=np.int64)
        alive = np.empty(nmax, dtype=np.bool_)
        tm = np.empty(2)
        tc = np.empty(3)
        for px in range(W2):
            n = 0
            for dy in range(2):
                y = (2 * py + dy) % H
                for dx in range(2):
                    x = (2 * px + dx) % W
                    for k in range(Kin):
                        # each child covers a quarter of the parent's area: its mass counts 1/4
                        w = 0.25 * (L_R * mass[y, x, k, 0] + L_G * mass[y, x, k, 1] + L_B * mass[y, x, k, 2])
                        if w > 0.0:
                            if peak:   # weight by the lobe's peak height, mass / sqrt(det Sigma)
                                w = w / np.sqrt(cov[y, x, k, 0] * cov[y, x, k, 2] - cov[y, x, k, 1] ** 2)
                            iw[n] = w
                            im[n, 0] = mean[y, x, k, 0]
                            im[n, 1] = mean[y, x, k, 1]
                            for c in range(3):
                                ic[n, c] = cov[y, x, k, c]
                                ims[n, c] = 0.25 * mass[y, x, k, c]
                            n += 1
            _reduce_texel(n, iw, im, ic, ims, K, iterations, out_mean[py, px], out_cov[py, px],
                          out_mass[py, px], out_weight[py, px], cw, cm, cc, cms, lab, alive, tm, tc)


# -------------------------------------------------------------------------- reference
def reduce_mixture_reference(weights, means, covs, masses, K, iterations=20):
    """Plain-numpy reference of `_reduce_texel` for one texel.

    weights (n,) (the clustering / moment weights: mass luminance, or peak height), means
    (n, 2), covs (n, 2, 2), masses (n, 3). Returns (w (K,) = luminance of each output's
    mass, mean (K, 2), cov (K, 2, 2), mass (K, 3)) sorted by w, empty slots with w = 0.
    """
    w = [float(x) for x in weights]
    comps = [(w[i], np.array(means[i], float), np.array(covs[i], float), np.array(masses[i], float), [i])
             for i in range(len(w)) if w[i] > 0]
    src = [(w[i], np.array(means[i], float), np.array(covs[i], float), np.array(masses[i], float))
           for i in range(len(w)) if w[i] > 0]

    def merge(group):
        W = sum(g[0] for g in group)
        mu = sum(g[0] * g[1] for g in group) / W
        S = sum(g[0] * (g[2] + np.outer(g[1] - mu, g[1] - mu)) for g in group) / W
        return W, mu, S

    while len(comps) > K:
        best = None
        for a in range(len(comps)):
            for b in range(a + 1, len(comps)):
                Wab, _, Sab = merge([comps[a], comps[b]])
                cost = 0.5 * (Wab * np.log(np.linalg.det(Sab)) - comps[a][0] * np.log(np.linalg.det(comps[a][2]))
                              - comps[b][0] * np.log(np.linalg.det(comps[b][2])))
                if best is None or cost < best[0]:
                    best = (cost, a, b)
        _, a, b = best
        Wab, mu, Sab = merge([comps[a], comps[b]])
        comps[a] = (Wab, mu, Sab, comps[a][3] + comps[b][3], comps[a][4] + comps[b][4])
        del comps[b]
    labels = np.empty(len(src), dtype=int)
    for j, c in enumerate(comps):
        labels[c[4]] = j
    out = [(c[0], c[1], c[2], c[3]) for c in comps]

    def kl(f, g):
        Sg_inv = np.linalg.inv(g[2])
        d = g[1] - f[1]
        return 0.5 * (np.trace(Sg_inv @ f[2]) + d @ Sg_inv @ d - 2.0
                      + np.log(np.linalg.det(g[2]) / np.linalg.det(f[2])))

    if len(out) > 1:
        for _ in range(iterations):
            new = np.array([min((j for j in range(len(out)) if out[j][0] > 0),
                                key=lambda j: (kl(f, out[j]), j)) for f in src])
            if np.array_equal(new, labels):
                break
            labels = new
            nxt = []
            for j in range(len(out)):
                group = [src[i] for i in range(len(src)) if labels[i] == j]
                if not group:
                    nxt.append((0.0, np.zeros(2), np.eye(2) * EMPTY_VAR, np.zeros(3)))
                    continue
                Wj, mu, S = merge(group)
                nxt.append((Wj, mu, S, sum(g[3] for g in group)))
            out = nxt
    lum = np.array([L_R, L_G, L_B])
    out = [(float(o[3] @ lum) if o[0] > 0 else 0.0, o[1], o[2], o[3]) for o in out]
    order = sorted(range(len(out)), key=lambda j: -out[j][0])
    rw = np.zeros(K)
    rm = np.zeros((K, 2))
    rc = np.tile(np.eye(2) * EMPTY_VAR, (K, 1, 1))
    rms = np.zeros((K, 3))
    for s, j in enumerate(order):
        rw[s], rm[s], rc[s], rms[s] = out[j]
    return rw, rm, rc, rms


@njit(cache=True, parallel=True)
def reduce_texel_lobes(mean, cov, mass, K, iterations, out_mean, out_cov, out_mass, out_weight, peak=False):
    """Reduce each texel's own lobes to K (level 0 of a multi-lobe material, takigi.btf.pyramid):
    the same Runnalls start + hierarchical EM as `reduce_level` (`_reduce_texel`), applied to
    the n lobes of one texel instead of the 4 Kin lobes of a 2 x 2 group, at full mass (no
    area factor: the lobes share one texel's footprint).

    mean (N, n, 2), cov (N, n, 3) packed (xx, xy, yy), mass (N, n, 3): N texels of n lobe
    slots each, mass 0 = empty slot; outputs (N, K, ...) and out_weight (N, K) as
    `reduce_level`'s, sorted by weight. peak: weight by peak height (module docstring)."""
    N, n = mean.shape[0], mean.shape[1]
    for p in prange(N):
        iw = np.empty(n)
        im = np.empty((n, 2))
        ic = np.empty((n, 3))
        ims = np.empty((n, 3))
        cw = np.empty(n)
        cm = np.empty((n, 2))
        cc = np.empty((n, 3))
        cms = np.empty((n, 3))
        lab = np.empty(n, dtype=np.int64)
        alive = np.empty(n, dtype=np.bool_)
        tm = np.empty(2)
        tc = np.empty(3)
        c = 0
        for k in range(n):
            w = L_R * mass[p, k, 0] + L_G * mass[p, k, 1] + L_B * mass[p, k, 2]
            if w > 0.0:
                if peak:
                    w = w / np.sqrt(cov[p, k, 0] * cov[p, k, 2] - cov[p, k, 1] ** 2)
                iw[c] = w
                im[c, 0] = mean[p, k, 0]
                im[c, 1] = mean[p, k, 1]
                for q in range(3):
                    ic[c, q] = cov[p, k, q]
                    ims[c, q] = mass[p, k, q]
                c += 1
        _reduce_texel(c, iw, im, ic, ims, K, iterations, out_mean[p], out_cov[p], out_mass[p], out_weight[p],
                      cw, cm, cc, cms, lab, alive, tm, tc)
