"""Refine a coarse level's lobes against the footprint's reflectance (issue 21, item 2).

The hierarchical EM of takigi.btf.reduce matches slope-space *moments*. On the bundle's
kinran that loses the footprint's sharp part at the coarse levels: the merged primary
lobe of a level-3 texel is broad (sigma ~0.7 x 0.4) and carries ~80 % of the mass, while
the level-0 texels under it hold lobes of sigma ~0.27 x 0.12 at many tilts, and the
per-lobe (l, v) factor (Smith G, 1/cos) and the Toksvig diffuse term are taken as common
to the merged lobes (takigi.btf.lobes, "Where it breaks"). Measured against the
box-averaged level 0 (bench/bench_btf_levels.py) that is 23-50 % error at levels 1-4.

This module keeps the representation (K lobes of the model plus a Toksvig diffuse term
per texel, docs/formats/btf.md, so the viewer is unchanged) and fits its parameters to
the quantity the level must reproduce: the mean of the level-0 texels' reflectances over
the texel's footprint, on a training set of light/view pairs,

    min_p  sum_{pairs, channels} ( R(l, v; p) - mean_{footprint} R_0(l, v) )^2 ,

by Levenberg-Marquardt (Levenberg 1944, Marquardt 1963) started from the EM result and
accepted per texel only where it lowers that cost. Fitting the lobes of a filtered texel
to the filtered reflectance by nonlinear least squares is the approach of Fournier
("Normal distribution functions and multiple surfaces", Graphics Interface 1992, Phong
peaks fitted to the filtered distribution) and of the BRDF fit itself (takigi.fit).

Parameters per texel: the diffuse normal's slope and log t (rho_d stays the footprint's
mean colour), and per filled slot the lobe normal's slope, log sigma_x, log sigma_y, psi
and log rho_s (RGB). Empty slots stay empty. The Jacobian is by forward differences,
all texels of a chunk at once (numpy), so the cost grows with texels x pairs: the build
refines only levels whose level-0 footprint truth fits `max_samples` (texels x pairs),
i.e. the swatch-sized materials the bundle ships (40 x 40), not a 1024 x 1024 capture.
"""

from __future__ import annotations

import numpy as np

from takigi.btf import lobes as lb
from takigi.models.geometry import dot3

LOG_FLOOR = 1e-8
SIGMA_RANGE = (0.005, 2.0)
SLOPE_MAX = 4.0


def training_pairs(n_lights: int = 80, n_views: int = 10, theta_max_deg: float = 85.0,
                   view_max_deg: float = 75.0):
    """(light (P, 3), view (P, 3)): every pair of a Fibonacci light set and a Fibonacci view
    set (different from the bench's sets, so the bench is held-out)."""
    def fib(n, tmax, off):
        i = np.arange(n) + off
        cmin = np.cos(np.deg2rad(tmax))
        z = 1.0 - (1.0 - cmin) * i / n
        ph = np.pi * (3.0 - 5 ** 0.5) * i
        r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
        return np.stack([r * np.cos(ph), r * np.sin(ph), z], -1)
    lights = fib(n_lights, theta_max_deg, 0.5)
    views = fib(n_views, view_max_deg, 0.25)
    L = np.repeat(lights[None], len(views), 0).reshape(-1, 3)
    V = np.repeat(views[:, None], len(lights), 1).reshape(-1, 3)
    return L, V


def _normal(slope):
    n = np.concatenate([slope, np.ones(slope.shape[:-1] + (1,))], -1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _diffuse_term(rho_d, nslope, logt, L, V):
    n = _normal(nslope)[:, None, :]
    ci = dot3(L[None], n)
    co = dot3(V[None], n)
    return (np.exp(logt)[:, None, None] * rho_d[:, None, :]) * np.where((ci > 0) & (co > 0), ci, 0.0)[..., None]


def _lobe_term(model, opts, p, on, L, V):
    """One slot's term (N, P, 3); p (N, 8) = slope (2), log sigma (2), psi, log rho_s (3)."""
    nk = _normal(p[:, 0:2])[:, None, :]
    rs = np.where(on[:, None], np.exp(p[:, 5:8]), 0.0)[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        s = model.reflectance(L[None], V[None], nk, p[:, 4:5], np.exp(p[:, 2:3]), np.exp(p[:, 3:4]),
                              np.zeros(3), rs, **opts)
    return np.nan_to_num(s, nan=0.0, posinf=0.0, neginf=0.0)


def texel_reflectance(model, opts, rho_d, nslope, logt, lobes, filled, L, V):
    """R (N, P, 3) of N texels: Toksvig diffuse (rho_d, normal from slope, t = e^logt) plus the
    filled lobes; lobes (N, K, 8) = slope (2), log sigma (2), psi, log rho_s (3)."""
    R = _diffuse_term(rho_d, nslope, logt, L, V)
    for k in range(lobes.shape[1]):
        R = R + _lobe_term(model, opts, lobes[:, k], filled[:, k], L, V)
    return R


def _clip(x, K):
    x = x.copy()
    x[:, 0:2] = np.clip(x[:, 0:2], -SLOPE_MAX, SLOPE_MAX)
    x[:, 2] = np.minimum(x[:, 2], np.log(4.0))
    for k in range(K):
        o = 3 + 8 * k
        x[:, o:o + 2] = np.clip(x[:, o:o + 2], -SLOPE_MAX, SLOPE_MAX)
        x[:, o + 2:o + 4] = np.clip(x[:, o + 2:o + 4], *np.log(SIGMA_RANGE))
        x[:, o + 5:o + 8] = np.clip(x[:, o + 5:o + 8], np.log(LOG_FLOOR), np.log(1e4))
    return x


def refine_texels(model, opts, rho_d, normal, t, slope, sigma, psi, rho_s, filled, target, L, V,
                  iterations: int = 10, step: float = 1e-4):
    """LM refinement of N texels toward `target` (N, P, 3). Inputs are one level's arrays
    flattened to N texels (K slots); returns refined (normal, t, slope, sigma, psi, rho_s)
    and the cost (N,) before and after."""
    N, K = filled.shape
    x = np.zeros((N, 3 + 8 * K))
    nz = np.maximum(normal[:, 2], 1e-3)
    x[:, 0:2] = normal[:, :2] / nz[:, None]
    x[:, 2] = np.log(np.maximum(t, 1e-3))
    for k in range(K):
        o = 3 + 8 * k
        x[:, o:o + 2] = slope[:, k]
        x[:, o + 2:o + 4] = np.log(np.clip(sigma[:, k], *SIGMA_RANGE))
        x[:, o + 4] = psi[:, k]
        x[:, o + 5:o + 8] = np.log(np.maximum(rho_s[:, k], LOG_FLOOR))
    free = np.ones_like(x, bool)
    for k in range(K):
        free[:, 3 + 8 * k:3 + 8 * (k + 1)] = filled[:, k, None]

    def term(xx, g):
        if g == 0:
            return _diffuse_term(rho_d, xx[:, 0:2], xx[:, 2], L, V)
        o = 3 + 8 * (g - 1)
        return _lobe_term(model, opts, xx[:, o:o + 8], filled[:, g - 1], L, V)

    def terms(xx):
        return [term(xx, g) for g in range(K + 1)]

    def total(ts):
        return (sum(ts) - target).reshape(N, -1)

    ts = terms(x)
    r = total(ts)
    cost0 = np.sum(r * r, -1)
    cost = cost0.copy()
    lam = np.full(N, 1e-2)
    nparam = x.shape[1]
    group = [0, 0, 0] + [1 + (j - 3) // 8 for j in range(3, nparam)]
    for _ in range(iterations):
        J = np.empty(r.shape + (nparam,))
        for j in range(nparam):
            g = group[j]
            if not free[:, j].any():
                J[..., j] = 0.0
                continue
            xp = x.copy()
            xp[:, j] += step
            J[..., j] = np.where(free[:, j, None], (term(xp, g) - ts[g]).reshape(N, -1) / step, 0.0)
        JtJ = np.matmul(J.transpose(0, 2, 1), J)          # batched BLAS; einsum here was 1/3 of the level
        g_ = np.einsum("npi,np->ni", J, r)
        diag = np.einsum("nii->ni", JtJ)
        A = JtJ + (lam[:, None] * (diag + 1e-9))[:, :, None] * np.eye(nparam)[None]
        A = A + np.eye(nparam)[None] * (~free)[:, :, None]        # fixed parameters: identity rows
        dx = -np.linalg.solve(A, g_[..., None])[..., 0]
        dx = np.where(free, dx, 0.0)
        xn = _clip(x + dx, K)
        tn = terms(xn)
        rn = total(tn)
        cn = np.sum(rn * rn, -1)
        ok = cn < cost
        x = np.where(ok[:, None], xn, x)
        r = np.where(ok[:, None], rn, r)
        ts = [np.where(ok[:, None, None], b, a) for a, b in zip(ts, tn)]
        cost = np.where(ok, cn, cost)
        lam = np.where(ok, lam * 0.3, lam * 10.0)
    lob = x[:, 3:].reshape(N, K, 8)
    nrm = _normal(x[:, 0:2])
    return (nrm, np.exp(x[:, 2]), lob[..., 0:2], np.exp(lob[..., 2:4]), np.mod(lob[..., 4], np.pi),
            np.where(filled[..., None], np.exp(lob[..., 5:8]), 0.0)), cost0, cost


def refine_level(model, opts, level, target, L, V, chunk: int = 64, iterations: int = 10):
    """A refined copy of BTFLevel `level` (H, W) against `target` (H, W, P, 3), the footprint
    mean of level 0's reflectance for pairs (L, V). Slots are re-sorted by mass and their
    weights recomputed as mass shares. Returns (level, cost before (H, W), cost after)."""
    from takigi.btf.pyramid import BTFLevel
    H, W = level.shape
    K = level.lobes
    N = H * W
    f = lambda a: np.asarray(a, np.float64).reshape((N,) + a.shape[2:])  # noqa: E731
    rho_d, nrm, t = f(level.rho_d), f(level.diffuse_normal), f(level.diffuse_length)
    slope, sigma, psi, rho_s = f(level.slope_mean), f(level.sigma), f(level.psi), f(level.rho_s)
    filled = f(level.weight) > 0
    tgt = np.asarray(target, np.float64).reshape(N, -1, 3)
    out = [np.empty_like(a) for a in (nrm, t, slope, sigma, psi, rho_s)]
    c0 = np.empty(N)
    c1 = np.empty(N)
    for a in range(0, N, chunk):
        s = slice(a, min(N, a + chunk))
        res, c0[s], c1[s] = refine_texels(model, opts, rho_d[s], nrm[s], t[s], slope[s], sigma[s], psi[s],
                                          rho_s[s], filled[s], tgt[s], L, V, iterations=iterations)
        for o, v in zip(out, res):
            o[s] = v
    nrm, t, slope, sigma, psi, rho_s = out
    # weights: mass shares (luminance of the slope-space mass), slots sorted by them
    mass = np.where(filled, lb.luminance(lb.slope_mass(model, _normal(slope), sigma[..., 0], sigma[..., 1], rho_s)),
                    0.0)
    order = np.argsort(-mass, axis=-1, kind="stable")
    tk = lambda a: np.take_along_axis(a, order.reshape(order.shape + (1,) * (a.ndim - 2)), axis=1)  # noqa: E731
    mass, slope, sigma, psi, rho_s, filled = tk(mass), tk(slope), tk(sigma), tk(psi), tk(rho_s), tk(filled)
    tot = mass.sum(-1, keepdims=True)
    weight = np.where(filled, mass / np.where(tot > 0, tot, 1.0), 0.0)
    weight = np.where(filled & (weight <= 0), 1e-12, weight)
    g = lambda a, shp: a.reshape((H, W) + shp).astype(np.float32)  # noqa: E731
    lv = BTFLevel(rho_d=level.rho_d.copy(), diffuse_normal=g(nrm, (3,)), diffuse_length=g(t, ()),
                  weight=g(weight, (K,)), slope_mean=g(np.where(filled[..., None], slope, 0.0), (K, 2)),
                  sigma=g(np.where(filled[..., None], sigma, 1.0), (K, 2)), psi=g(np.where(filled, psi, 0.0), (K,)),
                  rho_s=g(rho_s, (K, 3)))
    return lv, c0.reshape(H, W), c1.reshape(H, W)


def refine_pyramid(btf, max_samples: float = 4e6, iterations: int = 10, pairs=None):
    """Refine every coarse level of `btf` in place against the footprint mean of its level 0
    (module docstring) when level-0 texels x pairs <= max_samples; `iterations` LM steps at
    level 1, twice as many at the (4x smaller) levels above.
    Returns {level: (rms before, rms after)} of the training cost, or {} if skipped."""
    from takigi.btf.pyramid import box_reduce
    from takigi.models import get_model
    model = get_model(btf.model)
    opts = dict(btf.model_options)
    L, V = pairs if pairs is not None else training_pairs()
    lv0 = btf.levels[0]
    H, W = lv0.shape
    if H * W * len(L) > max_samples or len(btf.levels) < 2:
        return {}
    n0 = lv0.lobes
    z = np.zeros((H * W, n0, 8))
    slope = lv0.slope_mean.reshape(H * W, n0, 2).astype(np.float64)
    z[..., 0:2] = slope
    z[..., 2:4] = np.log(np.maximum(lv0.sigma.reshape(H * W, n0, 2), 1e-6))
    z[..., 4] = lv0.psi.reshape(H * W, n0)
    z[..., 5:8] = np.log(np.maximum(lv0.rho_s.reshape(H * W, n0, 3), 1e-30))
    nd = lv0.diffuse_normal.reshape(-1, 3).astype(np.float64)
    T = texel_reflectance(model, opts, lv0.rho_d.reshape(-1, 3).astype(np.float64), nd[:, :2] / nd[:, 2:3],
                          np.log(np.maximum(lv0.diffuse_length.reshape(-1).astype(np.float64), 1e-30)), z,
                          lv0.weight.reshape(H * W, n0) > 0, L, V).reshape(H, W, len(L), 3)
    report = {}
    for i in range(1, len(btf.levels)):
        T = box_reduce(T)
        # level 1 holds 3/4 of the coarse texels; the smaller levels get twice the iterations
        lv, c0, c1 = refine_level(model, opts, btf.levels[i], T, L, V, iterations=iterations * (1 if i == 1 else 2))
        btf.levels[i] = lv
        den = float(np.sum(T * T))
        report[i] = (float(np.sqrt(c0.sum() / den)), float(np.sqrt(c1.sum() / den)))
    return report
