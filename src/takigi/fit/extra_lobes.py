"""Multi-lobe level-0 fit: up to K specular lobes per texel, added greedily where the data demand it.

Why: the simulator (and a real gold strip's edge) renders a texel as the mean of several
sub-facets; where their normals differ, one lobe sharing one normal cannot represent the
texel (docs/fit.md, "Multi-lobe texels"). The model of one texel with K lobes is the
contract of takigi.material (``ExtraLobes``):

    R_c = rho_d,c A_1 + sum_k (rho_s,k,c B_k + C_k)                       (k = 1..K)

with A, B, C the model's basis at lobe k's geometry theta_k = (a_k, b_k, psi_k,
log sigma_x,k, log sigma_y,k) (takigi.models, ``basis_lights`` through ``kernel._basis``;
C is the colour-independent part of Schlick's Fresnel, 0 without it). Lobe 1's normal is
also the diffuse normal; the other lobes only add specular terms.

Fit of one texel (`lm_texel_k`): variable projection (Golub and Pereyra 1973) as in
takigi.fit.kernel, with 5 K geometry parameters by Levenberg-Marquardt and, per channel,
the K + 1 colour parameters (rho_d, rho_s,1..K) by exact weighted non-negative least
squares: every subset of the K + 1 columns is solved by Cholesky and the feasible
(all >= 0) solution of least cost is kept; for K + 1 <= 4 that is at most 15 small solves
and it is exactly the NNLS optimum (the optimum is the unconstrained solution on its own
positive set). LM uses Kaufman's projected Jacobian (Kaufman, BIT 15, 1975):
J_K^T J_K = J^T J - M_F^T G_FF^-1 M_F over the free colour columns F. Marquardt damping
and acceptance as kernel.lm_texel; it stops at a relative cost decrease < FTOL_EXTRA or
after MAX_ITER_EXTRA iterations. lm_tile_k runs the same fit on the models' SoA rows
(`lm_texel_k_soa`, channel-combined normal equations; comment above it), which the tests
hold to lm_texel_k (tests/fit/test_extra_lobes_speed.py; bench/bench_extra_lobes.py).

Every extra lobe of a K-lobe fit is at least `sigma_floor` wide (SPACING_FACTOR x the
median half-vector spacing of the fitted lights): narrower lobes can sit between the
lights. Lobe 1 may not get narrower than the smaller of that floor and its own start
(the fewer-lobe fit), so a narrow primary lobe the data supported stays representable.

Greedy addition (`add_lobes`, called once from core.fit_tile after the multi-start): for
texels whose reduced chi^2 is above CHI2_EXTRA, lobe k+1 starts on the half vector of the
largest positive residual of the k-lobe fit (sigma SIGMA_STARTS[0]; SIGMA_STARTS[1] only
where the first start is not kept), the other lobes at their fitted values, and all lobes
are refitted jointly -- on the fitted lights less a validation quarter (`validation_lights`),
on which the candidate is then judged. The extra lobe is kept only if (all):
- every lobe has rho_s > 0 in some channel (a lobe NNLS switched off is not a lobe);
- the Bayesian information criterion prefers it: chi^2 drop 2 (c_k - c_k+1) > 8 ln n_obs
  (5 geometry + 3 colour parameters more; Schwarz 1978), the costs in units of the
  texel's noise (the weights are recalibrated to the data's noise level, takigi.fit.noise,
  so this holds without a variance or with a wrong one);
- and it predicts: the validation lights' unweighted squared error (the held-out metric's)
  falls by MIN_VALIDATION_DROP, or the cost on the lights it was fitted to falls by
  MIN_FIT_DROP (a lobe narrower than the light spacing can be undetermined on a
  validation quarter of a coarse protocol and still halve the misfit). Cross-validation
  (Stone 1974) rejects what an information criterion cannot: lobes that fit terms outside
  the model (shadowing, sheen, inter-reflection) or the noise at some lights and predict
  the others worse.
A kept candidate is refitted on all fitted lights from its validated fit. Otherwise the
texel keeps the fewer-lobe fit unchanged, so the result is never worse and texels without
an extra lobe are bit-identical to the single-lobe fit. Everything is deterministic (no
random starts), so a resumed fit stays bit-identical.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange

from takigi.fit import kernel
from takigi.fit.bundles import LightRows, Observations, TexelFits, kernel_lights
from takigi.fit.memo import per_light_set
from takigi.models import geometry as geo

MAX_LOBES = 3            # K <= 3: the colour enumeration covers 2^(K+1) - 1 <= 15 subsets
CHI2_EXTRA = 3.0         # reduced chi^2 above which a texel is offered one more lobe
MIN_VALIDATION_DROP = 0.05  # an extra lobe must lower the validation lights' squared error by 5 %,
MIN_FIT_DROP = 0.5          # or the cost on the lights it was fitted to by half (`_demanded`)
VALIDATION_FRACTION = 0.25  # share of the fitted lights the candidates are judged on (`validation_lights`)
SIGMA_STARTS = (0.05, 0.15)
MAX_ITER_EXTRA = 40      # LM iteration cap per start of the K-lobe refit
FTOL_EXTRA = 1e-7        # relative cost decrease that ends the K-lobe LM (kernel.FTOL is 1e-9:
                         # the last digits of a lobe the criterion then weighs do not matter)
PARAMS_PER_LOBE = 8      # 5 geometry + 3 colour (chi^2 degrees of freedom, BIC)
N_PARAMS_1 = 11          # one lobe: 5 geometry + 6 colour (core.N_PARAMS)
# In a K >= 2 lobe fit every extra lobe is at least SPACING_FACTOR x the median angular spacing
# of the fitted lights' half vectors wide (slope units ~ radians; `sigma_floor`): a narrower
# lobe can sit between the lights, where the data do not determine it (unbounded, a joint
# refit made lobe 1 a needle of sigma 0.005 fitting one light that predicted 4e7 on a
# held-out one; lobe 1: the smaller of this and its start). Full OGM protocol with
# --holdout 0.2: spacing 0.026 -> floor 0.033.
SPACING_FACTOR = 1.25
NEEDLE_FRACTION = 0.5    # widen_needles: single-lobe fits narrower than this x the floor (and their start)
SIGMA_EMPTY = 0.3        # nominal geometry of an empty slot (takigi.material.EMPTY_LOBE)


def n_params(lobes):
    """Fitted parameters per texel with `lobes` lobes: 11 + 8 (lobes - 1)."""
    return N_PARAMS_1 + PARAMS_PER_LOBE * (np.asarray(lobes) - 1)


class ColourK(NamedTuple):
    """The K-lobe colour solve at one point: rho (3, K+1) per channel (rho_d, rho_s,1..K),
    gram (3, K+1, K+1) the full Gram matrix per channel, free (3, K+1) 1 where the
    parameter is > 0."""

    rho: np.ndarray
    gram: np.ndarray
    free: np.ndarray


class NNLSWork(NamedTuple):
    """Scratch of the positive-set enumeration (`_nnls_k`): sub (n, n), rhs (n,), x (n,)
    with n = K + 1."""

    sub: np.ndarray
    rhs: np.ndarray
    x: np.ndarray


class JacobianK(NamedTuple):
    """The reference's explicit K-lobe problem (`_normal_equations_k`): M (K+1, 5K) = Phi^T J
    of one channel, Jc (5K, 3L) the Jacobian column-major, Pc (K+1, 3L) the weighted colour
    columns, Rv (3L,) the weighted residuals."""

    M: np.ndarray
    Jc: np.ndarray
    Pc: np.ndarray
    Rv: np.ndarray


class ColumnsK(NamedTuple):
    """The fast path's colour columns at one point (`_columns_k`): X (K+1, L) = A of lobe 1,
    B_k = (1 - fw) S_k; Ct (L,) = fw sum_k S_k, the colour-independent term."""

    X: np.ndarray
    Ct: np.ndarray


class ColourSumsK(NamedTuple):
    """Scratch of the fast colour solve (`_colour_sums_k`): R (3, L) = w (y - Ct), b (3, K+1)
    right-hand sides, syy (3,) = sum w (y - Ct)^2."""

    R: np.ndarray
    b: np.ndarray
    syy: np.ndarray


class NormalEquationsK(NamedTuple):
    """The fast K-lobe normal equations J^T J (5K, 5K), J^T r (5K,) and their scratch
    (`_normal_equations_k_soa`): per-light weights E (3K, L), Wt, U (`_ne_weights_k`), Wx
    (3, L), ones (L,) all 1, M (3, K+1, 5K) = Phi^T J per channel, acc (10,)."""

    JtJ: np.ndarray
    Jtr: np.ndarray
    E: np.ndarray
    Wt: np.ndarray
    U: np.ndarray
    Wx: np.ndarray
    ones: np.ndarray
    M: np.ndarray
    acc: np.ndarray


@njit(cache=True)
def _new_nnls(n):
    return NNLSWork(np.empty((n, n)), np.empty(n), np.empty(n))


@njit(cache=True, fastmath=geo.FASTMATH)
def _bases(lights, config, theta, K, fr, work, basis):
    """basis[k] (L, 18) = the model's basis and derivatives at lobe k's geometry
    theta[5k:5k+5] (kernel._basis; scratch fr (12, 3), work (32,))."""
    for k in range(K):
        kernel._basis(lights, config, theta[5 * k:5 * k + 5], fr, work, basis[k])


@njit(cache=True, fastmath=geo.FASTMATH)
def _col(basis, k, i):
    """Colour column k of observation i: A of lobe 1 (k = 0), else B of lobe k."""
    return basis[0, i, 0] if k == 0 else basis[k - 1, i, 1]


@njit(cache=True, fastmath=geo.FASTMATH)
def _solve_colour_k(y, w, basis, K, colour, nnls):
    """Exact weighted NNLS per channel for (rho_d, rho_s,1..K) by enumerating the positive
    set, into colour (ColourK); y, w (L, 3). Returns cost 1/2 sum w r^2."""
    rho, gram, free = colour
    n = K + 1
    total = 0.0
    G = np.empty((n, n))
    b = np.empty(n)
    for c in range(3):
        for p in range(n):
            b[p] = 0.0
            for q in range(n):
                G[p, q] = 0.0
        syy = 0.0
        for i in range(y.shape[0]):
            wi = w[i, c]
            if wi <= 0.0:
                continue
            r = np.float64(y[i, c])
            for k in range(K):
                r -= basis[k, i, 2]
            syy += wi * r * r
            for p in range(n):
                cp = _col(basis, p, i)
                if cp == 0.0:
                    continue
                b[p] += wi * cp * r
                for q in range(p, n):
                    G[p, q] += wi * cp * _col(basis, q, i)
        for p in range(n):
            for q in range(p):
                G[p, q] = G[q, p]
            for q in range(n):
                gram[c, p, q] = G[p, q]
        total += _nnls_k(G, b, syy, n, rho[c], free[c], nnls)
    return 0.5 * total


@njit(cache=True, fastmath=geo.FASTMATH)
def _dot(X, p, Y, q, t0, t1):
    """sum_t X[p, t] Y[q, t] over t0 <= t < t1 (contiguous rows: vectorised by LLVM)."""
    s = 0.0
    for t in range(t0, t1):
        s += X[p, t] * Y[q, t]
    return s


@njit(cache=True, fastmath=geo.FASTMATH)
def _normal_equations_k(y, w, basis, K, colour, JtJ, Jtr, jac, nnls):
    """Kaufman-projected J^T J (5K, 5K) and J^T r (5K,) of the reduced K-lobe problem at
    the colour solve `colour` (ColourK); y, w (L, 3).

    The Jacobian is built column-major, jac.Jc (5K, 3L) (row p = parameter p, column c L + i =
    observation i of channel c; 0 where unusable), with the weighted colour columns
    jac.Pc (K+1, 3L) and weighted residuals jac.Rv (3L,); J^T J, J^T r and M = Phi^T J per
    channel are then contiguous dot products."""
    rho, gram, free = colour
    M, Jc, Pc, Rv = jac
    sub, rhs, x = nnls
    L = y.shape[0]
    n = K + 1
    ng = 5 * K
    for c in range(3):
        rd = rho[c, 0]
        off = c * L
        for i in range(L):
            col = off + i
            wi = w[i, c]
            if wi <= 0.0:
                for p in range(ng):
                    Jc[p, col] = 0.0
                for p in range(n):
                    Pc[p, col] = 0.0
                Rv[col] = 0.0
                continue
            sw = np.sqrt(wi)
            r = np.float64(y[i, c]) - rd * basis[0, i, 0]
            for k in range(K):
                r -= rho[c, k + 1] * basis[k, i, 1] + basis[k, i, 2]
            Rv[col] = sw * r
            Pc[0, col] = sw * basis[0, i, 0]
            for k in range(K):
                Pc[k + 1, col] = sw * basis[k, i, 1]
                rs = rho[c, k + 1]
                for m in range(5):
                    jv = rs * basis[k, i, 8 + m] + basis[k, i, 13 + m]
                    if k == 0:
                        jv += rd * basis[0, i, 3 + m]
                    Jc[5 * k + m, col] = -sw * jv
    T = 3 * L
    for p in range(ng):
        Jtr[p] = _dot(Jc, p, Rv.reshape((1, T)), 0, 0, T)
        for q in range(p, ng):
            JtJ[p, q] = _dot(Jc, p, Jc, q, 0, T)
    for c in range(3):
        off = c * L
        for p in range(n):
            if free[c, p] > 0.0:
                for q in range(ng):
                    M[p, q] = _dot(Pc, p, Jc, q, off, off + L)
        # projection onto the complement of the free colour columns: JtJ -= M_F^T G_FF^-1 M_F
        nf = 0
        for p in range(n):
            if free[c, p] > 0.0:
                nf += 1
        if nf == 0:
            continue
        for q in range(ng):
            ii = 0
            for p in range(n):
                if free[c, p] > 0.0:
                    jj = 0
                    for p2 in range(n):
                        if free[c, p2] > 0.0:
                            sub[ii, jj] = gram[c, p, p2]
                            jj += 1
                    rhs[ii] = M[p, q]
                    ii += 1
            if not kernel._cholesky_solve(sub[:nf, :nf], rhs[:nf], x[:nf]):
                continue
            # column q of G_FF^-1 M_F in x; subtract M_F[:, pp]^T x for pp <= q (upper triangle)
            for pp in range(q + 1):
                s = 0.0
                ii = 0
                for p in range(n):
                    if free[c, p] > 0.0:
                        s += M[p, pp] * x[ii]
                        ii += 1
                JtJ[pp, q] -= s
    for p in range(ng):
        for q in range(p):
            JtJ[p, q] = JtJ[q, p]


@njit(cache=True, fastmath=geo.FASTMATH)
def _clamp_k(theta, K, log_smin, log_smin1):
    """kernel._clamp's box on every lobe, and log sigma >= log_smin on lobes 2..K,
    >= log_smin1 on lobe 1."""
    for k in range(K):
        kernel._clamp(theta[5 * k:5 * k + 5])
        f = log_smin1 if k == 0 else log_smin
        theta[5 * k + 3] = max(theta[5 * k + 3], f)
        theta[5 * k + 4] = max(theta[5 * k + 4], f)


@njit(cache=True, fastmath=geo.FASTMATH)
def lm_texel_k(y, w, lights, config, K, max_iter, log_smin, theta, rho_out, diag_out):
    """Fit one texel with K lobes in place (log sigma >= log_smin on lobes 2..K, on lobe 1
    >= the smaller of log_smin and its start): y, w (L, 3); lights (bundles.Lights), config
    (bundles.ModelConfig); theta (5K,) in: start, out: final; rho_out (3, K+1) the colour
    (rho_d, rho_s,1..K per channel); diag_out (2,) = (sum (R - y)^2, sum y^2) over usable
    observations. Returns (cost, iterations, status) as kernel.lm_texel."""
    L = y.shape[0]
    n = K + 1
    ng = 5 * K
    basis = np.empty((2, K, L, 18))
    fr = np.empty((12, 3))
    work = np.empty(32)
    rho = np.empty((2, 3, n))
    gram = np.empty((2, 3, n, n))
    free = np.empty((2, 3, n))
    nnls = _new_nnls(n)
    JtJ = np.empty((ng, ng))
    Aw = np.empty((ng, ng))
    Jtr = np.empty(ng)
    step = np.empty(ng)
    trial = np.empty(ng)
    jac = JacobianK(np.empty((n, ng)), np.empty((ng, 3 * L)), np.empty((n, 3 * L)), np.empty(3 * L))
    # lobe 1 may stay as narrow as the fewer-lobe fit made it, but not become narrower
    log_smin1 = min(log_smin, min(theta[3], theta[4]))
    _clamp_k(theta, K, log_smin, log_smin1)
    cur = 0
    _bases(lights, config, theta, K, fr, work, basis[cur])
    cost = _solve_colour_k(y, w, basis[cur], K, ColourK(rho[cur], gram[cur], free[cur]), nnls)
    lam = 1e-3
    status = kernel.STATUS_MAXITER
    it = 0
    need_ne = True
    while it < max_iter:
        it += 1
        if need_ne:
            _normal_equations_k(y, w, basis[cur], K, ColourK(rho[cur], gram[cur], free[cur]), JtJ, Jtr, jac, nnls)
            need_ne = False
        step_norm = kernel._damped_step(JtJ, Jtr, lam, theta, Aw, step, trial)
        if step_norm == -1.0:
            status = kernel.STATUS_NOSIGNAL
            break
        if step_norm == -2.0:
            _, cost, lam, done = kernel._judge_trial(np.inf, cost, lam, np.inf, FTOL_EXTRA)
            if done:
                status = kernel.STATUS_CONVERGED
                break
            continue
        _clamp_k(trial, K, log_smin, log_smin1)
        nxt = 1 - cur
        _bases(lights, config, trial, K, fr, work, basis[nxt])
        c_new = _solve_colour_k(y, w, basis[nxt], K, ColourK(rho[nxt], gram[nxt], free[nxt]), nnls)
        accepted, cost, lam, done = kernel._judge_trial(c_new, cost, lam, step_norm, FTOL_EXTRA)
        if accepted:
            for p in range(ng):
                theta[p] = trial[p]
            cur = nxt
            need_ne = True
        if done:
            status = kernel.STATUS_CONVERGED
            break
    for c in range(3):
        for p in range(n):
            rho_out[c, p] = rho[cur, c, p]
    sse = 0.0
    sso = 0.0
    for i in range(L):
        for c in range(3):
            if w[i, c] > 0.0:
                r = rho[cur, c, 0] * basis[cur, 0, i, 0] - y[i, c]
                for k in range(K):
                    r += rho[cur, c, k + 1] * basis[cur, k, i, 1] + basis[cur, k, i, 2]
                sse += r * r
                sso += np.float64(y[i, c]) * y[i, c]
    diag_out[0] = sse
    diag_out[1] = sso
    return cost, it, status


# --- the fast path: structure of arrays, channel-combined normal equations ---------------
#
# Same problem, same NNLS enumeration, Kaufman projection, step control and stopping rule
# as lm_texel_k above (kept as the reference the tests hold this path to); what differs is
# how the sums over lights are formed (as kernel.lm_texel_soa does for one lobe):
# - each lobe's rows (geo.RW_*: A, S and derivatives over lights) come from the models'
#   `spec_rows` through kernel._rows_at (branch-free, vectorised), the colour columns are
#   A of lobe 1 and B_k = (1 - fw) S_k, the colour-independent term sum_k C_k = fw sum_k S_k
#   with the per-light Schlick weight fw (kernel.light_rows; 0 without Fresnel);
# - the colour Gram matrices and right-hand sides are contiguous weighted dot products
#   over lights, all three channels per pass;
# - the normal equations are sums over lights of products of derivative rows with
#   per-light weights that combine the three channels first (exact, as kernel._ne_combined):
#   with e_c,k = rs_c,k (1 - fw) + fw the lobe's colour factor, u_c = w_c (y_c - R_c),
#       J^T J[(k,m), (k',m')] = sum_i W_kk' dS_k,m dS_k',m' + Wd_k' dS_k,m dA_m' [k' = 1]
#                                       + Wd_k dA_m dS_k',m' [k = 1] + Wdd dA_m dA_m' [k = k' = 1]
#       W_kk' = sum_c w_c e_c,k e_c,k',  Wd_k = sum_c w_c rd_c e_c,k,  Wdd = sum_c w_c rd_c^2,
#   J^T r and the per-channel M = Phi^T J likewise, instead of an explicit (5K, 3L) Jacobian;
# - every trial is evaluated with derivatives, so an accepted one gives the next normal
#   equations without another model pass (nearly every trial is accepted).


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _columns_k(rows, K, fw, cols):
    """Colour columns cols.X (K+1, L): A of lobe 1, B_k = (1 - fw) S_k of lobe k; and the
    colour-independent term cols.Ct (L,) = fw sum_k S_k (rows (K, ROWS_GRAD, L))."""
    X, Ct = cols
    rA = rows[0, geo.RW_A]
    x0 = X[0]
    for i in range(fw.shape[0]):
        x0[i] = rA[i]
        Ct[i] = 0.0
    for k in range(K):
        rS = rows[k, geo.RW_S]
        xk = X[k + 1]
        for i in range(fw.shape[0]):
            s = rS[i]
            c = fw[i] * s
            xk[i] = s - c
            Ct[i] += c


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _colour_sums_k(ys, ws, cols, n, G, sums):
    """Per channel the Gram matrix G (3, n, n) = sum w X_p X_q and, into sums (ColourSumsK),
    b (3, n) = sum w X_p (y - Ct) and syy (3,) = sum w (y - Ct)^2 over lights; R (3, L)
    scratch out: w (y - Ct). cols: ColumnsK."""
    X, Ct = cols
    R, b, syy = sums
    w0, w1, w2 = ws[0], ws[1], ws[2]
    for c in range(3):
        yc, wc, rc = ys[c], ws[c], R[c]
        s = 0.0
        for i in range(Ct.shape[0]):
            r = yc[i] - Ct[i]
            wr = wc[i] * r
            rc[i] = wr
            s += wr * r
        syy[c] = s
    r0, r1, r2 = R[0], R[1], R[2]
    for p in range(n):
        xp = X[p]
        s0 = s1 = s2 = 0.0
        for i in range(Ct.shape[0]):
            x = xp[i]
            s0 += x * r0[i]
            s1 += x * r1[i]
            s2 += x * r2[i]
        b[0, p], b[1, p], b[2, p] = s0, s1, s2
        for q in range(p, n):
            xq = X[q]
            s0 = s1 = s2 = 0.0
            for i in range(Ct.shape[0]):
                x = xp[i] * xq[i]
                s0 += w0[i] * x
                s1 += w1[i] * x
                s2 += w2[i] * x
            G[0, p, q], G[1, p, q], G[2, p, q] = s0, s1, s2
            G[0, q, p], G[1, q, p], G[2, q, p] = s0, s1, s2


@njit(cache=True, fastmath=geo.FASTMATH)
def _nnls_k(G, b, syy, n, rho, free, nnls):
    """_solve_colour_k's exact NNLS of one channel from its sums: G (n, n), b (n,), syy;
    rho, free (n,) out; nnls: NNLSWork. Returns the channel's sum w r^2 at the optimum (>= 0)."""
    sub, rhs, x = nnls
    best = syy
    best_mask = 0
    for p in range(n):
        rho[p] = 0.0
    for mask in range(1, 1 << n):
        m = 0
        okd = True
        for p in range(n):
            if mask & (1 << p):
                if G[p, p] <= 0.0:
                    okd = False
                m += 1
        if not okd:
            continue
        ii = 0
        for p in range(n):
            if mask & (1 << p):
                jj = 0
                for q in range(n):
                    if mask & (1 << q):
                        sub[ii, jj] = G[p, q]
                        jj += 1
                rhs[ii] = b[p]
                ii += 1
        if not kernel._cholesky_solve(sub[:m, :m], rhs[:m], x[:m]):
            continue
        feas = True
        for p in range(m):
            if not (x[p] > 0.0):
                feas = False
        if not feas:
            continue
        # cost at x computed directly (robust to ill-conditioned sub-systems)
        q2 = syy
        ii = 0
        for p in range(n):
            if mask & (1 << p):
                q2 -= 2.0 * x[ii] * b[p]
                jj = 0
                for q in range(n):
                    if mask & (1 << q):
                        q2 += x[ii] * G[p, q] * x[jj]
                        jj += 1
                ii += 1
        if q2 < best:
            best = q2
            best_mask = mask
            ii = 0
            for p in range(n):
                if mask & (1 << p):
                    rho[p] = x[ii]
                    ii += 1
                else:
                    rho[p] = 0.0
    for p in range(n):
        free[p] = 1.0 if best_mask & (1 << p) else 0.0
        if not best_mask & (1 << p):
            rho[p] = 0.0
    return max(best, 0.0)


@njit(cache=True, fastmath=geo.FASTMATH)
def _colour_k_soa(ys, ws, fw, rows, K, cols, colour, sums, nnls):
    """The K-lobe colour solve (_solve_colour_k) from the SoA rows (K, ROWS_GRAD, L) into
    colour (ColourK); cols (ColumnsK) filled; sums (ColourSumsK), nnls (NNLSWork) scratch.
    Returns the cost."""
    n = K + 1
    _columns_k(rows, K, fw, cols)
    _colour_sums_k(ys, ws, cols, n, colour.gram, sums)
    total = 0.0
    for c in range(3):
        total += _nnls_k(colour.gram[c], sums.b[c], sums.syy[c], n, colour.rho[c], colour.free[c], nnls)
    return 0.5 * total


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _wdot5(W, a, B, out, o):
    """out[o + m] = sum_i W_i a_i B[m, i] for m < 5 (one pass over lights)."""
    b0, b1, b2, b3, b4 = B[0], B[1], B[2], B[3], B[4]
    s0 = s1 = s2 = s3 = s4 = 0.0
    for i in range(W.shape[0]):
        t = W[i] * a[i]
        s0 += t * b0[i]
        s1 += t * b1[i]
        s2 += t * b2[i]
        s3 += t * b3[i]
        s4 += t * b4[i]
    out[o], out[o + 1], out[o + 2], out[o + 3], out[o + 4] = s0, s1, s2, s3, s4


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _wdot2(W, a, B, out, o):
    """out[o + m] = sum_i W_i a_i B[m, i] for m < 2."""
    b0, b1 = B[0], B[1]
    s0 = s1 = 0.0
    for i in range(W.shape[0]):
        t = W[i] * a[i]
        s0 += t * b0[i]
        s1 += t * b1[i]
    out[o], out[o + 1] = s0, s1


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _wdot10(W0, a0, W1, a1, B, out):
    """out[m] = sum_i W0_i a0_i B[m, i], out[5 + m] = sum_i W1_i a1_i B[m, i] for m < 5: two
    _wdot5 in one pass over lights (B's rows read once; the passes are bound by memory)."""
    b0, b1, b2, b3, b4 = B[0], B[1], B[2], B[3], B[4]
    s0 = s1 = s2 = s3 = s4 = 0.0
    r0 = r1 = r2 = r3 = r4 = 0.0
    for i in range(W0.shape[0]):
        t = W0[i] * a0[i]
        u = W1[i] * a1[i]
        c0, c1, c2, c3, c4 = b0[i], b1[i], b2[i], b3[i], b4[i]
        s0 += t * c0
        s1 += t * c1
        s2 += t * c2
        s3 += t * c3
        s4 += t * c4
        r0 += u * c0
        r1 += u * c1
        r2 += u * c2
        r3 += u * c3
        r4 += u * c4
    out[0], out[1], out[2], out[3], out[4] = s0, s1, s2, s3, s4
    out[5], out[6], out[7], out[8], out[9] = r0, r1, r2, r3, r4


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _wdot7(W, e, B, D, out):
    """out[m] = sum_i W_i e_i B[m, i] (m < 5), out[5 + m] = sum_i W_i D[m, i] (m < 2)."""
    b0, b1, b2, b3, b4 = B[0], B[1], B[2], B[3], B[4]
    d0, d1 = D[0], D[1]
    s0 = s1 = s2 = s3 = s4 = 0.0
    r0 = r1 = 0.0
    for i in range(W.shape[0]):
        w = W[i]
        t = w * e[i]
        s0 += t * b0[i]
        s1 += t * b1[i]
        s2 += t * b2[i]
        s3 += t * b3[i]
        s4 += t * b4[i]
        r0 += w * d0[i]
        r1 += w * d1[i]
    out[0], out[1], out[2], out[3], out[4] = s0, s1, s2, s3, s4
    out[5], out[6] = r0, r1


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _ne_weights_k(ws, wys, fw, cols, rho, K, ne):
    """Per-light channel-combined weights of the normal equations (fast-path comment above)
    into ne (NormalEquationsK): E (3K, L) e_c,k (row 3k + c); Wt rows [0] Wdd, [1 + k] Wd_k,
    [1 + K + pair(k, k')] W_kk' (k <= k', row-major); U rows [0] sum_c rd_c u_c,
    [1 + k] sum_c e_c,k u_c; Wx (3, L) scratch out: u_c = w_c (y_c - R_c)."""
    X, Ct = cols
    E, Wt, U, Wx = ne.E, ne.Wt, ne.U, ne.Wx
    L = fw.shape[0]
    x0 = X[0]
    for c in range(3):
        rd = rho[c, 0]
        wc, qc, uc = ws[c], wys[c], Wx[c]
        for i in range(L):
            uc[i] = qc[i] - wc[i] * (rd * x0[i] + Ct[i])
        for k in range(K):
            rs = rho[c, k + 1]
            xk = X[k + 1]
            ek = E[3 * k + c]
            for i in range(L):
                uc[i] -= wc[i] * rs * xk[i]
                ek[i] = rs + fw[i] * (1.0 - rs)
    w0, w1, w2 = ws[0], ws[1], ws[2]
    u0, u1, u2 = Wx[0], Wx[1], Wx[2]
    rd0, rd1, rd2 = rho[0, 0], rho[1, 0], rho[2, 0]
    wdd, ud = Wt[0], U[0]
    for i in range(L):
        wdd[i] = w0[i] * rd0 * rd0 + w1[i] * rd1 * rd1 + w2[i] * rd2 * rd2
        ud[i] = rd0 * u0[i] + rd1 * u1[i] + rd2 * u2[i]
    t = 1 + K
    for k in range(K):
        e0, e1, e2 = E[3 * k], E[3 * k + 1], E[3 * k + 2]
        wd, uk = Wt[1 + k], U[1 + k]
        for i in range(L):
            wd[i] = w0[i] * rd0 * e0[i] + w1[i] * rd1 * e1[i] + w2[i] * rd2 * e2[i]
            uk[i] = e0[i] * u0[i] + e1[i] * u1[i] + e2[i] * u2[i]
        for k2 in range(k, K):
            f0, f1, f2 = E[3 * k2], E[3 * k2 + 1], E[3 * k2 + 2]
            wk = Wt[t]
            for i in range(L):
                wk[i] = w0[i] * e0[i] * f0[i] + w1[i] * e1[i] * f1[i] + w2[i] * e2[i] * f2[i]
            t += 1


@njit(cache=True, fastmath=geo.FASTMATH)
def _normal_equations_k_soa(ws, wys, fw, rows, cols, K, colour, ne, nnls):
    """Kaufman-projected J^T J (5K, 5K) and J^T r (5K,) as _normal_equations_k into ne
    (NormalEquationsK), from the SoA rows (K, ROWS_GRAD, L), the colour columns cols
    (ColumnsK) and the colour solve `colour` (ColourK) of _colour_k_soa at the same point;
    ws, wys (3, L) float64 w and w y."""
    X = cols.X
    rho, gram, free = colour
    JtJ, Jtr, E, Wt, U, Wx, ones, M, acc = ne
    sub, rhs, x = nnls
    n = K + 1
    ng = 5 * K
    _ne_weights_k(ws, wys, fw, cols, rho, K, ne)
    dA = rows[0, geo.RW_DA:geo.RW_DA + 2]
    for p in range(ng):
        Jtr[p] = 0.0
        for q in range(ng):
            JtJ[p, q] = 0.0
    # dS dS^T blocks, lobe pairs k <= k2, two rows m of lobe k per pass; the fifth row of a
    # diagonal block shares its pass with J^T r's sum_i U_k dS_k
    t = 1 + K
    for k in range(K):
        dSk = rows[k, geo.RW_DS:geo.RW_DS + 5]
        for k2 in range(k, K):
            dS2 = rows[k2, geo.RW_DS:geo.RW_DS + 5]
            Wk = Wt[t]
            for m in range(0, 4, 2):
                _wdot10(Wk, dSk[m], Wk, dSk[m + 1], dS2, acc)
                for h in range(2):
                    for m2 in range(5):
                        JtJ[5 * k + m + h, 5 * k2 + m2] += acc[5 * h + m2]
                        if k2 != k:
                            JtJ[5 * k2 + m2, 5 * k + m + h] += acc[5 * h + m2]
            if k2 == k:
                _wdot10(Wk, dSk[4], ones, U[1 + k], dS2, acc)
                for m in range(5):
                    Jtr[5 * k + m] -= acc[5 + m]
            else:
                _wdot5(Wk, dSk[4], dS2, acc, 0)
            for m2 in range(5):
                JtJ[5 * k + 4, 5 * k2 + m2] += acc[m2]
                if k2 != k:
                    JtJ[5 * k2 + m2, 5 * k + 4] += acc[m2]
            t += 1
        # cross terms with lobe 1's dA: sum Wd_k dA_m2 dS_k,m at (5k + m, m2) and (m2, 5k + m)
        _wdot10(Wt[1 + k], dA[0], Wt[1 + k], dA[1], dSk, acc)
        for m2 in range(2):
            for m in range(5):
                JtJ[5 * k + m, m2] += acc[5 * m2 + m]
                JtJ[m2, 5 * k + m] += acc[5 * m2 + m]
    for m in range(2):
        _wdot2(Wt[0], dA[m], dA, acc, 0)
        JtJ[m, 0] += acc[0]
        JtJ[m, 1] += acc[1]
    _wdot2(ones, U[0], dA, acc, 0)
    Jtr[0] -= acc[0]
    Jtr[1] -= acc[1]
    # M = Phi^T J per channel on the free colour columns: -sum w X_p (e_k dS_k + [k = 1] rd dA)
    for c in range(3):
        rd = rho[c, 0]
        wc = ws[c]
        nf = 0
        for p in range(n):
            if free[c, p] > 0.0:
                nf += 1
                for i in range(wc.shape[0]):
                    Wx[0, i] = wc[i] * X[p, i]
                _wdot7(Wx[0], E[c], rows[0, geo.RW_DS:geo.RW_DS + 5], dA, acc)
                for m in range(5):
                    M[c, p, m] = -acc[m]
                M[c, p, 0] -= rd * acc[5]
                M[c, p, 1] -= rd * acc[6]
                for k in range(1, K):
                    _wdot5(Wx[0], E[3 * k + c], rows[k, geo.RW_DS:geo.RW_DS + 5], acc, 0)
                    for m in range(5):
                        M[c, p, 5 * k + m] = -acc[m]
        if nf == 0:
            continue
        # projection onto the complement of the free colour columns: JtJ -= M_F^T G_FF^-1 M_F
        for q in range(ng):
            ii = 0
            for p in range(n):
                if free[c, p] > 0.0:
                    jj = 0
                    for p2 in range(n):
                        if free[c, p2] > 0.0:
                            sub[ii, jj] = gram[c, p, p2]
                            jj += 1
                    rhs[ii] = M[c, p, q]
                    ii += 1
            if not kernel._cholesky_solve(sub[:nf, :nf], rhs[:nf], x[:nf]):
                continue
            for pp in range(q + 1):
                s = 0.0
                ii = 0
                for p in range(n):
                    if free[c, p] > 0.0:
                        s += M[c, p, pp] * x[ii]
                        ii += 1
                JtJ[pp, q] -= s
    for p in range(ng):
        for q in range(p):
            JtJ[p, q] = JtJ[q, p]


@njit(cache=True, fastmath=geo.FASTMATH)
def _rows_k(config, gs, theta, K, fr, gvw, rows, zmin=None):
    """rows[k] (ROWS_GRAD, L): the models' spec_rows with derivatives at lobe k's geometry;
    zmin: kernel.light_zmin(gs) (the Smith term skipped where it is 1), or None."""
    for k in range(K):
        kernel._rows_at(config, gs, theta[5 * k:5 * k + 5], fr, gvw, rows[k], True, zmin)


@njit(cache=True, fastmath=geo.FASTMATH)
def lm_texel_k_soa(y, w, light_soa, fw, config, K, max_iter, log_smin, fits, texel):
    """lm_texel_k on the fast path (fast-path comment above; the same results up to
    rounding) for texel `texel` of fits (bundles.TexelFits with rho (n, 3, K+1), written in
    place: theta in: the start): y, w planar (3, L) float32 as kernel.lm_tile's, y finite
    where w = 0 (core's tile preparation zeroes them); light_soa (bundles.LightRows: gs and
    zmin read; the rows skip the Smith term on the leading lights where it is 1), fw (L,)
    the Fresnel weights of kernel.light_rows; config (bundles.ModelConfig)."""
    gs, zmin = light_soa.gs, light_soa.zmin
    theta = fits.theta[texel]
    L = y.shape[1]
    n = K + 1
    ng = 5 * K
    ys = np.empty((3, L))
    ws = np.empty((3, L))
    wys = np.empty((3, L))
    kernel._load_planar64(y, w, ys, ws, wys)
    rows = np.empty((2, K, geo.ROWS_GRAD, L))
    X = np.empty((2, n, L))
    Ct = np.empty((2, L))
    cols = (ColumnsK(X[0], Ct[0]), ColumnsK(X[1], Ct[1]))
    sums = ColourSumsK(np.empty((3, L)), np.empty((3, n)), np.empty(3))
    ne = NormalEquationsK(np.empty((ng, ng)), np.empty(ng), np.empty((3 * K, L)),
                          np.empty((1 + K + K * (K + 1) // 2, L)), np.empty((1 + K, L)), np.empty((3, L)), np.ones(L),
                          np.empty((3, n, ng)), np.empty(10))
    JtJ, Jtr = ne.JtJ, ne.Jtr
    fr = np.empty((12, 3))
    gvw = np.empty(6)
    rho = np.empty((2, 3, n))
    gram = np.empty((2, 3, n, n))
    free = np.empty((2, 3, n))
    colours = (ColourK(rho[0], gram[0], free[0]), ColourK(rho[1], gram[1], free[1]))
    nnls = _new_nnls(n)
    Aw = np.empty((ng, ng))
    step = np.empty(ng)
    trial = np.empty(ng)
    # lobe 1 may stay as narrow as the fewer-lobe fit made it, but not become narrower
    log_smin1 = min(log_smin, min(theta[3], theta[4]))
    _clamp_k(theta, K, log_smin, log_smin1)
    cur = 0
    _rows_k(config, gs, theta, K, fr, gvw, rows[cur], zmin)
    cost = _colour_k_soa(ys, ws, fw, rows[cur], K, cols[cur], colours[cur], sums, nnls)
    lam = 1e-3
    status = kernel.STATUS_MAXITER
    it = 0
    need_ne = True
    while it < max_iter:
        it += 1
        if need_ne:
            _normal_equations_k_soa(ws, wys, fw, rows[cur], cols[cur], K, colours[cur], ne, nnls)
            need_ne = False
        step_norm = kernel._damped_step(JtJ, Jtr, lam, theta, Aw, step, trial)
        if step_norm == -1.0:
            status = kernel.STATUS_NOSIGNAL
            break
        if step_norm == -2.0:
            _, cost, lam, done = kernel._judge_trial(np.inf, cost, lam, np.inf, FTOL_EXTRA)
            if done:
                status = kernel.STATUS_CONVERGED
                break
            continue
        _clamp_k(trial, K, log_smin, log_smin1)
        nxt = 1 - cur
        _rows_k(config, gs, trial, K, fr, gvw, rows[nxt], zmin)
        c_new = _colour_k_soa(ys, ws, fw, rows[nxt], K, cols[nxt], colours[nxt], sums, nnls)
        accepted, cost, lam, done = kernel._judge_trial(c_new, cost, lam, step_norm, FTOL_EXTRA)
        if accepted:
            for p in range(ng):
                theta[p] = trial[p]
            cur = nxt
            need_ne = True
        if done:
            status = kernel.STATUS_CONVERGED
            break
    for c in range(3):
        for q in range(n):
            fits.rho[texel, c, q] = rho[cur, c, q]
    # diagnostics from the final rows: sum (R - y)^2, sum y^2 over usable observations
    sse = 0.0
    sso = 0.0
    Xc = X[cur]
    Cc = Ct[cur]
    for c in range(3):
        yc, wc = ys[c], ws[c]
        for i in range(L):
            r = rho[cur, c, 0] * Xc[0, i] + Cc[i] - yc[i]
            for k in range(K):
                r += rho[cur, c, k + 1] * Xc[k + 1, i]
            if wc[i] > 0.0:
                sse += r * r
                sso += yc[i] * yc[i]
    fits.diag[texel, 0] = sse
    fits.diag[texel, 1] = sso
    fits.cost[texel] = cost
    fits.iterations[texel] = it
    fits.status[texel] = status


def lm_tile_k(obs, lights, config, K, max_iter, log_smin, fits):
    """lm_texel_k for every texel p: obs (bundles.Observations) y, w (n, 3, L) planar
    float32 (as kernel.lm_tile); lights (bundles.Lights), config (bundles.ModelConfig);
    fits (bundles.TexelFits) theta (n, 5K) in/out, rho (n, 3, K+1), cost, iterations,
    status (n,), diag (n, 2) out. One texel per thread (prange), on the fast path
    (lm_texel_k_soa; lm_texel_k is its reference). The lights in the fit's read-only form
    (bundles.kernel_lights): one compiled form for every caller, as kernel.lm_tile."""
    _lm_tile_k(obs, kernel_lights(lights), config, int(K), int(max_iter), float(log_smin), fits)


@njit(parallel=True, cache=True, fastmath=geo.FASTMATH)
def _lm_tile_k(obs, lights, config, K, max_iter, log_smin, fits):
    """lm_tile_k's compiled form (its docstring)."""
    gs, fw = kernel.light_rows(lights.l, lights.v, lights.h, config.model_id, config.fresnel)
    light_soa = LightRows(gs, gs.astype(np.float32), kernel.light_zmin(gs))
    for p in prange(obs.y.shape[0]):
        lm_texel_k_soa(obs.y[p], obs.w[p], light_soa, fw, config, K, max_iter, log_smin, fits, p)


@njit(parallel=True, cache=True, fastmath=geo.FASTMATH)
def predict_tile_k(lights, config, theta, rho, K, out):
    """R (n, L, 3) of K-lobe texels into out: theta (n, 5K), rho (n, 3, K+1) as lm_texel_k."""
    L = lights.l.shape[0]
    for p in prange(theta.shape[0]):
        fr = np.empty((12, 3))
        work = np.empty(32)
        basis = np.empty((K, L, 18))
        _bases(lights, config, theta[p], K, fr, work, basis)
        for i in range(L):
            for c in range(3):
                r = rho[p, c, 0] * basis[0, i, 0]
                for k in range(K):
                    r += rho[p, c, k + 1] * basis[k, i, 1] + basis[k, i, 2]
                out[p, i, c] = r


def pack(theta, rho, theta_x, rho_x, K):
    """Per-texel (n, 5K) geometry and (n, 3, K+1) colour of the first K lobes from the
    fit's arrays: theta (n, 5), rho (n, 6) = (rho_d RGB, rho_s RGB), theta_x (n, J, 5),
    rho_x (n, J, 3)."""
    n = theta.shape[0]
    t = np.empty((n, 5 * K))
    t[:, :5] = theta
    r = np.zeros((n, 3, K + 1))
    r[:, :, 0] = rho[:, :3]
    r[:, :, 1] = rho[:, 3:]
    for k in range(1, K):
        t[:, 5 * k:5 * k + 5] = theta_x[:, k - 1]
        r[:, :, k + 1] = rho_x[:, k - 1]
    return t, r


def extra_prediction(lights, config, theta_x, rho_x, lobes):
    """The extra lobes' specular terms (P, L, 3) under lights (bundles.Lights) (0 for texels
    with one lobe), to add to the single-lobe prediction of kernel.model_tile: theta_x
    (P, J, 5), rho_x (P, J, 3), lobes (P,) lobes per texel."""
    P, J = theta_x.shape[:2]
    L = lights.l.shape[0]
    out = np.zeros((P, L, 3))
    for j in range(J):
        sel = np.flatnonzero(lobes > j + 1)
        if sel.size == 0:
            continue
        t = np.ascontiguousarray(theta_x[sel, j])
        r = np.zeros((sel.size, 3, 2))
        r[:, :, 1] = rho_x[sel, j]
        pj = np.zeros((sel.size, L, 3))
        predict_tile_k(lights, config, t, r, 1, pj)
        out[sel] += pj
    return out


@per_light_set
def sigma_floor(h):
    """The smallest lobe width of the K-lobe fit: SPACING_FACTOR x the median angle between
    each fitted light's half vector h (L, 3) and its nearest neighbour (radians). Every tile
    of a fit has the same lights: the value is kept per light set (takigi.fit.memo; a
    KD-tree per tile cost 1.5 ms, ~1 % of a 32 x 32 tile's fit)."""
    from scipy.spatial import cKDTree
    if len(h) < 2:
        return float(np.exp(kernel.LOG_SIGMA_MIN))
    d, _ = cKDTree(h).query(h, k=2)
    ang = 2.0 * np.arcsin(np.clip(d[:, 1] / 2.0, 0.0, 1.0))
    return float(max(SPACING_FACTOR * np.median(ang), np.exp(kernel.LOG_SIGMA_MIN)))


def widen_needles(obs, setup, active, theta_start, fits, log_floor=None):
    """Refit single-lobe texels whose lobe ended narrower than the light set resolves.

    A lobe narrower than NEEDLE_FRACTION x `sigma_floor` and than its own start (the moment
    estimate) has shrunk between the lights: one bright light fits exactly and its neighbours see
    nothing, so (sigma, rho_s) is not determined by the data (such a lobe, sigma 0.008 and
    rho_s 31 on a simulated kinran texel, predicts 1e3 on held-out lights). Those texels are refitted from their start with
    lobe 1 >= min(floor, start), the rule of the K-lobe fit (module docstring), and take
    that fit even at a higher cost (a regularisation, documented in docs/fit.md).
    obs: the tile's bundles.Observations (planar); setup: its bundles.LMSetup; theta_start (P, 5) the LM's starts; fits: the tile's
    bundles.TexelFits, updated in place; log_floor: log sigma_floor(h) if already known
    (takigi.fit.fitlights). Returns the indices refitted."""
    s = setup
    theta = fits.theta
    floor = float(np.log(sigma_floor(s.h))) if log_floor is None else float(log_floor)
    smin = np.minimum(theta[:, 3], theta[:, 4])
    start = np.minimum(theta_start[:, 3], theta_start[:, 4])
    # shrunk from its start to under half the light spacing: a true lobe that narrow is
    # itself not resolved by the lights, and between NEEDLE_FRACTION x floor and the floor
    # a narrow primary lobe can still be what the data support (a 0.05 lobe on a 0.065 grid)
    idx = np.flatnonzero(active & (smin < floor + np.log(NEEDLE_FRACTION)) & (smin < start - 1e-9))
    if idx.size == 0:
        return idx
    refit = TexelFits.zeros(idx.size, np.ascontiguousarray(theta_start[idx]), (3, 2))
    with numba.parallel_chunksize(1):
        lm_tile_k(_subset(obs, idx), s.lights, s.config, 1, s.max_iter, floor, refit)
    fits.replace(idx, refit.theta, np.concatenate([refit.rho[:, :, 0], refit.rho[:, :, 1]], axis=1), refit.cost,
                 refit.status, refit.diag, refit.iterations)
    return idx


def _subset(obs, idx):
    """Texels idx of obs (bundles.Observations), contiguous copies."""
    return Observations(np.ascontiguousarray(obs.y[idx]), np.ascontiguousarray(obs.w[idx]))


def _residual_peak(y, valid, pred, h):
    """Slopes (a, b) of the half vector of each texel's largest positive residual (channel
    mean of y - R over lights with all channels usable); y (n, 3, L) planar, pred (n, L, 3)."""
    res = np.where(valid, y.mean(axis=1, dtype=np.float64) - pred.mean(axis=2), -np.inf)
    peak = np.argmax(res, axis=1)
    return h[peak, 0] / h[peak, 2], h[peak, 1] / h[peak, 2]


def validation_lights(n_lights):
    """(L,) bool: the fitted lights (in the fit's order) the K-lobe candidates are not fitted
    to but judged on: j with frac(j / golden ratio) < VALIDATION_FRACTION, a low-discrepancy
    quarter that no regular light grid aligns with (every 4th light of a theta-major OGM
    protocol would be the same azimuths in every ring)."""
    j = np.arange(n_lights)
    return np.mod(j * 0.6180339887498949, 1.0) < VALIDATION_FRACTION


def _fold_sums(ys, ws, pred, val):
    """Per texel: (cost on the fitting lights 1/2 sum w r^2, unweighted validation sum of
    squares sum r^2, usable fitting observations); ys, ws (n, 3, L), pred (n, L, 3), val (L,)."""
    r = ys.astype(np.float64) - pred.transpose(0, 2, 1)
    use = ws > 0
    fit_mask = use & ~val[None, None, :]
    cost = 0.5 * np.sum(np.where(fit_mask, ws * r * r, 0.0), axis=(1, 2))
    sse = np.sum(np.where(use & val[None, None, :], r * r, 0.0), axis=(1, 2))
    return cost, sse, fit_mask.sum(axis=(1, 2))


def _demanded(c0, c1, rho_k, nobs, v0, v1):
    """The criterion for keeping lobe K (module docstring): all lobes on, BIC in noise units,
    and either the validation lights' unweighted squared error lower by MIN_VALIDATION_DROP
    or the cost on the fitted lights lower by MIN_FIT_DROP. c0, c1 (n,) costs with K - 1 and
    K lobes on the lights the candidate was fitted to, nobs their observations; rho_k
    (n, 3, K + 1) the K-lobe colour; v0, v1 (n,) the validation sums of squares."""
    lobe_on = np.all(np.any(rho_k[:, :, 1:] > 0, axis=1), axis=1)
    bic = 2.0 * (c0 - c1) > PARAMS_PER_LOBE * np.log(np.maximum(nobs, 2))
    return lobe_on & bic & ((v1 <= (1.0 - MIN_VALIDATION_DROP) * v0) | (c1 <= (1.0 - MIN_FIT_DROP) * c0))


def add_lobes(obs, valid, setup, active, nobs, fits, lobes, max_iter=MAX_ITER_EXTRA, log_floor=None):
    """Greedy lobe addition for one tile (module docstring). In: the tile's observations
    (bundles.Observations, planar) and their valid (P, L) mask, its bundles.LMSetup
    (its max_iter is the single-lobe LM's; the K-lobe LM runs up to `max_iter`) and the
    single-lobe fit (bundles.TexelFits of P texels), updated in place where lobes are added
    (lobe 1 and the diffuse term are refitted jointly with the others). Returns (theta_x (P, J, 5), rho_x (P, J, 3), n_lobes (P,) uint8)
    with J = lobes - 1 slots; empty slots are rho 0 with nominal geometry. log_floor: log
    sigma_floor(h) if already known (takigi.fit.fitlights)."""
    if not 1 <= lobes <= MAX_LOBES:
        raise ValueError(f"lobes must be in 1..{MAX_LOBES}, got {lobes}")
    lights, config, h = setup.lights, setup.config, setup.h
    theta, rho, cost, iters, status, diag = fits
    P = obs.y.shape[0]
    J = lobes - 1
    theta_x = np.zeros((P, J, 5))
    theta_x[..., 3:] = np.log(SIGMA_EMPTY)
    rho_x = np.zeros((P, J, 3))
    n_lobes = np.ones(P, np.uint8)
    nobs = np.asarray(nobs, np.float64)
    log_smin = float(np.log(sigma_floor(h))) if log_floor is None else float(log_floor)
    val = validation_lights(obs.y.shape[2])
    for K in range(2, lobes + 1):
        with np.errstate(invalid="ignore", divide="ignore"):
            chi2 = 2.0 * cost / np.maximum(nobs - n_params(K - 1), 1)
        idx = np.flatnonzero(active & (n_lobes == K - 1) & (chi2 > CHI2_EXTRA))
        if idx.size == 0:
            break
        ys, ws = _subset(obs, idx)
        t_prev, r_prev = pack(theta[idx], rho[idx], theta_x[idx], rho_x[idx], K - 1)
        pred = np.zeros((idx.size, ys.shape[2], 3))
        predict_tile_k(lights, config, t_prev, r_prev, K - 1, pred)
        sa, sb = _residual_peak(ys, valid[idx], pred, h)
        # the candidate is fitted without the validation lights and judged on them
        c_prev, v_prev, n_fit = _fold_sums(ys, ws, pred, val)
        ws_fit = np.where(val[None, None, :], np.float32(0.0), ws)
        n = idx.size
        best_t = np.zeros((n, 5 * K))
        best_r = np.zeros((n, 3, K + 1))
        best_c = np.full(n, np.inf)
        best_s = np.zeros(n, np.int64)
        best_d = np.zeros((n, 2))
        best_v = np.full(n, np.inf)
        it_sum = np.zeros(n, np.int64)
        todo = np.ones(n, bool)
        for sig in SIGMA_STARTS:
            sel = np.flatnonzero(todo)
            if sel.size == 0:
                break
            t = np.empty((sel.size, 5 * K))
            ns = sel.size
            t[:, :5 * (K - 1)] = t_prev[sel]
            t[:, 5 * (K - 1):] = np.stack([sa[sel], sb[sel], np.zeros(ns), np.full(ns, np.log(sig)),
                                           np.full(ns, np.log(sig))], 1)
            cand = TexelFits.zeros(ns, t, (3, K + 1))
            _, r2, c2, i2, s2, d2 = cand
            with numba.parallel_chunksize(2):
                lm_tile_k(Observations(np.ascontiguousarray(ys[sel]), np.ascontiguousarray(ws_fit[sel])), lights,
                          config, K, max_iter, log_smin, cand)
            it_sum[sel] += i2
            pk = np.zeros((ns, ys.shape[2], 3))
            predict_tile_k(lights, config, t, r2, K, pk)
            _, v2, _ = _fold_sums(ys[sel], ws[sel], pk, val)
            better = c2 < best_c[sel]
            b = sel[better]
            best_t[b], best_r[b], best_c[b], best_v[b] = t[better], r2[better], c2[better], v2[better]
            best_s[b], best_d[b] = s2[better], d2[better]
            keep = _demanded(c_prev, best_c, best_r, n_fit, v_prev, best_v)
            todo &= ~keep
        iters[idx] += it_sum
        j = idx[keep]
        if j.size == 0:
            continue
        # the kept candidates refitted on all their lights, from the validated fit
        kk = np.flatnonzero(keep)
        final = TexelFits.zeros(kk.size, np.ascontiguousarray(best_t[kk]), (3, K + 1))
        bt, br, c2, i2, s2, d2 = final
        with numba.parallel_chunksize(2):
            lm_tile_k(Observations(np.ascontiguousarray(ys[kk]), np.ascontiguousarray(ws[kk])), lights, config, K,
                      max_iter, log_smin, final)
        iters[j] += i2
        best_c[kk], best_s[kk], best_d[kk] = c2, s2, d2
        theta[j] = bt[:, :5]
        rho[j, :3] = br[:, :, 0]
        rho[j, 3:] = br[:, :, 1]
        for k in range(1, K):
            theta_x[j, k - 1] = bt[:, 5 * k:5 * k + 5]
            rho_x[j, k - 1] = br[:, :, k + 1]
        cost[j] = best_c[keep]
        status[j] = best_s[keep]
        diag[j] = best_d[keep]
        n_lobes[j] = K
    return theta_x, rho_x, n_lobes


def reference_reflectance(material, light_dirs, view_dir=(0.0, 0.0, 1.0)):
    """R (lights, H, W, 3) of a fitted Material with all its lobes, from the model's numpy
    reference (`reflectance`; takigi.material's ExtraLobes contract): the primary lobe with
    the diffuse term, plus each filled extra slot's specular term. Independent of the
    compiled kernels, for tests and bench/bench_fit_accuracy.py."""
    from takigi.models import get_model
    m = get_model(material.model)
    opts = dict(material.metadata.get("options", {}))
    l = np.asarray(light_dirs, np.float64)[:, None, None, :]
    v = np.asarray(view_dir, np.float64)
    zero = np.zeros(material.shape + (3,))
    out = None
    for k, (rs, n, psi, sx, sy) in enumerate(material.lobes()):
        rd = material.rho_d if k == 0 else zero
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            r = m.reflectance(l, v, np.asarray(n, np.float64)[None], np.asarray(psi, np.float64)[None],
                              np.asarray(sx, np.float64)[None], np.asarray(sy, np.float64)[None],
                              np.asarray(rd, np.float64)[None], np.asarray(rs, np.float64)[None], **opts)
        if k > 0:
            r = np.where(np.any(np.asarray(rs) != 0, axis=-1)[None, ..., None], r, 0.0)
        out = r if out is None else out + r
    return out
