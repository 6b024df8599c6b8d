"""Batched Levenberg-Marquardt over the texels of a tile (numba, one thread per texel).

The loop that runs the maths of takigi.models; no model formula lives here.

Per texel, the parameters split into
- geometry theta = (a, b, psi, log sigma_x, log sigma_y)  (takigi.models.geometry), fitted by LM;
- colour rho_d, rho_s (RGB), which enter R_c = rho_d,c A(theta) + rho_s,c B(theta) + C(theta)
  linearly and are solved exactly for each theta by weighted, non-negative least squares
  per channel (2 unknowns: a closed form with a 2-variable active set).

That is variable projection (Golub and Pereyra 1973) with Kaufman's Jacobian approximation
(Kaufman, BIT 15, 1975): the LM Jacobian of the reduced residual is the full Jacobian in
theta at the optimal colour, projected onto the orthogonal complement of the columns of the
free colour parameters: J_K^T J_K = J^T J - M^T G^-1 M with G = Phi^T Phi, M = Phi^T J,
Phi = (sqrt(w) A, sqrt(w) B) per channel. Steps are accepted on the reduced cost, so every
accepted step lowers  cost = 1/2 sum_obs w (y - R)^2.

Marquardt damping (JtJ + lambda diag(JtJ)); lambda x 0.3 after an accepted step, x 10
after a rejected one. Converged when an accepted step lowers the cost by less than
FTOL relative, or the step is below XTOL, or lambda exceeds LAMBDA_MAX (no descent step
exists at working precision: a local minimum).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from takigi.fit.bundles import LightRows, kernel_lights
from takigi.models import beckmann, geometry as geo, paper

N_GEOM = 5
FTOL = 1e-9
XTOL = 1e-9
LAMBDA_MAX = 1e10
# Box on the geometry, enforced by clamping after each step (a reparameterisation keeps
# sigma > 0 and N.z > 0; the box only keeps LM out of meaningless regions).
LOG_SIGMA_MIN = float(np.log(0.005))
LOG_SIGMA_MAX = float(np.log(2.0))
SLOPE_MAX = 3.0   # normal tilt <= 71.6 degrees
# Specular terms skipped in the fit where the lobe exponent E > 25: exp(-25) = 1.4e-11 of
# the lobe's peak, far below any HDR noise floor (the models' basis_grad skip at 40).
E_SKIP_FIT = 25.0

STATUS_MAXITER = 0
STATUS_CONVERGED = 1
STATUS_NOSIGNAL = 2


@njit(cache=True, fastmath=geo.FASTMATH)
def _basis(lights, config, theta, fr, work, basis):
    """Basis A, B, C and derivatives (L, 18) at geometry theta (the models' basis_lights) for
    lights (bundles.Lights) and config (bundles.ModelConfig); scratch fr (12, 3), work (32,)."""
    l, v, h = lights
    opt_g, opt_f = config.shadowing, config.fresnel
    geo.frame_grad(theta[0], theta[1], theta[2], fr)
    sx = np.exp(theta[3])
    sy = np.exp(theta[4])
    gv_pre = work[26:32]
    gv_pre[0] = -1.0
    if config.model_id == 1 and opt_g > 0.0 and config.const_view and l.shape[0] > 0:
        # fixed camera: G1(v) and its derivatives once per evaluation, into work[27:32]
        gv_pre[0] = beckmann.g1_dir(v[0, 0], v[0, 1], v[0, 2], fr, sx, sy, work, 27)
    if config.model_id == 0:
        paper.basis_lights(l, v, h, fr, sx, sy, opt_g, opt_f, E_SKIP_FIT, gv_pre, basis)
    else:
        beckmann.basis_lights(l, v, h, fr, sx, sy, opt_g, opt_f, E_SKIP_FIT, gv_pre, basis)


@njit(cache=True, fastmath=geo.FASTMATH)
def _solve_colour(y, w, basis, rho, gram, free):
    """Weighted NNLS for (rho_d,c, rho_s,c) per channel; returns the cost 1/2 sum w r^2.

    gram (3, 3): per channel (sum wAA, sum wAB, sum wBB); free (3, 2): 1 where the
    parameter is not at its bound 0 (for the Kaufman projection). The sums over lights,
    then `_colour_from_sums`' closed-form active set."""
    sums = np.zeros((3, 6))
    for c in range(3):
        for i in range(y.shape[0]):
            wi = w[i, c]
            if wi > 0.0:
                A = basis[i, 0]
                B = basis[i, 1]
                r = y[i, c] - basis[i, 2]
                sums[c, 0] += wi * A * A
                sums[c, 1] += wi * A * B
                sums[c, 2] += wi * B * B
                sums[c, 3] += wi * A * r
                sums[c, 4] += wi * B * r
                sums[c, 5] += wi * r * r
    return _colour_from_sums(sums, rho, gram, free)


@njit(cache=True, fastmath=geo.FASTMATH)
def _normal_equations(y, w, basis, rho, gram, free, JtJ, Jtr):
    """Kaufman-projected J^T J and J^T r of the reduced problem (module docstring)."""
    for k in range(N_GEOM):
        Jtr[k] = 0.0
        for m in range(N_GEOM):
            JtJ[k, m] = 0.0
    M = np.zeros((3, 2, N_GEOM))
    j = np.empty(N_GEOM)
    for c in range(3):
        rd = rho[c]
        rs = rho[3 + c]
        for i in range(y.shape[0]):
            wi = w[i, c]
            if wi <= 0.0:
                continue
            sw = np.sqrt(wi)
            # direct indexing, no row views (a view costs an atomic reference count)
            r = sw * (y[i, c] - rd * basis[i, 0] - rs * basis[i, 1] - basis[i, 2])
            for k in range(N_GEOM):
                j[k] = -sw * (rd * basis[i, 3 + k] + rs * basis[i, 8 + k] + basis[i, 13 + k])
            pa = sw * basis[i, 0]
            pb = sw * basis[i, 1]
            for k in range(N_GEOM):
                jk = j[k]
                Jtr[k] += jk * r
                M[c, 0, k] += pa * jk
                M[c, 1, k] += pb * jk
                for m in range(k, N_GEOM):
                    JtJ[k, m] += jk * j[m]
        # projection onto the complement of the free colour columns
        fd = free[c, 0] > 0.0
        fs = free[c, 1] > 0.0
        saa, sab, sbb = gram[c, 0], gram[c, 1], gram[c, 2]
        if fd and fs:
            det = saa * sbb - sab * sab
            if det > 0.0:
                i00, i01, i11 = sbb / det, -sab / det, saa / det
                for k in range(N_GEOM):
                    for m in range(k, N_GEOM):
                        JtJ[k, m] -= (M[c, 0, k] * (i00 * M[c, 0, m] + i01 * M[c, 1, m])
                                      + M[c, 1, k] * (i01 * M[c, 0, m] + i11 * M[c, 1, m]))
        elif fd and saa > 0.0:
            for k in range(N_GEOM):
                for m in range(k, N_GEOM):
                    JtJ[k, m] -= M[c, 0, k] * M[c, 0, m] / saa
        elif fs and sbb > 0.0:
            for k in range(N_GEOM):
                for m in range(k, N_GEOM):
                    JtJ[k, m] -= M[c, 1, k] * M[c, 1, m] / sbb
    for k in range(N_GEOM):
        for m in range(k):
            JtJ[k, m] = JtJ[m, k]


@njit(cache=True, fastmath=geo.FASTMATH)
def _cholesky_solve(Aw, rhs, x):
    """Solve the SPD system Aw x = rhs in place (Aw overwritten); False if not SPD."""
    n = rhs.shape[0]
    for i in range(n):
        for k in range(i + 1):
            s = Aw[i, k]
            for p in range(k):
                s -= Aw[i, p] * Aw[k, p]
            if i == k:
                if s <= 0.0:
                    return False
                Aw[i, i] = np.sqrt(s)
            else:
                Aw[i, k] = s / Aw[k, k]
    for i in range(n):
        s = rhs[i]
        for p in range(i):
            s -= Aw[i, p] * x[p]
        x[i] = s / Aw[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for p in range(i + 1, n):
            s -= Aw[p, i] * x[p]
        x[i] = s / Aw[i, i]
    return True


@njit(cache=True, fastmath=geo.FASTMATH)
def _clamp(theta):
    theta[0] = min(max(theta[0], -SLOPE_MAX), SLOPE_MAX)
    theta[1] = min(max(theta[1], -SLOPE_MAX), SLOPE_MAX)
    theta[3] = min(max(theta[3], LOG_SIGMA_MIN), LOG_SIGMA_MAX)
    theta[4] = min(max(theta[4], LOG_SIGMA_MIN), LOG_SIGMA_MAX)


@njit(cache=True, fastmath=geo.FASTMATH)
def lm_texel(y, w, lights, config, max_iter, theta, rho_out, diag_out):
    """Fit one texel in place: y, w (L, 3) its observations and weights, lights
    (bundles.Lights), config (bundles.ModelConfig); theta (5,) in: initial, out: final;
    rho_out (6,) the colour, diag_out (2,) = (sum (R - y)^2, sum y^2) over usable
    observations. Returns (cost, iters, status)."""
    L = y.shape[0]
    basis = np.empty((2, L, 18))
    fr = np.empty((12, 3))
    work = np.empty(32)
    rho = np.empty((2, 6))
    gram = np.empty((2, 3, 3))
    free = np.empty((2, 3, 2))
    JtJ = np.empty((N_GEOM, N_GEOM))
    Aw = np.empty((N_GEOM, N_GEOM))
    Jtr = np.empty(N_GEOM)
    step = np.empty(N_GEOM)
    trial = np.empty(N_GEOM)
    _clamp(theta)
    cur = 0
    _basis(lights, config, theta, fr, work, basis[cur])
    cost = _solve_colour(y, w, basis[cur], rho[cur], gram[cur], free[cur])
    lam = 1e-3
    status = STATUS_MAXITER
    it = 0
    need_ne = True
    while it < max_iter:
        it += 1
        if need_ne:
            _normal_equations(y, w, basis[cur], rho[cur], gram[cur], free[cur], JtJ, Jtr)
            need_ne = False
        step_norm = _damped_step(JtJ, Jtr, lam, theta, Aw, step, trial)
        if step_norm == -1.0:
            status = STATUS_NOSIGNAL
            break
        if step_norm == -2.0:
            _, cost, lam, done = _judge_trial(np.inf, cost, lam, np.inf, FTOL)
            if done:
                status = STATUS_CONVERGED
                break
            continue
        _clamp(trial)
        nxt = 1 - cur
        _basis(lights, config, trial, fr, work, basis[nxt])
        c_new = _solve_colour(y, w, basis[nxt], rho[nxt], gram[nxt], free[nxt])
        accepted, cost, lam, done = _judge_trial(c_new, cost, lam, step_norm, FTOL)
        if accepted:
            for k in range(N_GEOM):
                theta[k] = trial[k]
            cur = nxt
            need_ne = True
        if done:
            status = STATUS_CONVERGED
            break
    for k in range(6):
        rho_out[k] = rho[cur, k]
    # fit diagnostics from the final basis: sum (R - y)^2, sum y^2 over usable observations
    sse = 0.0
    sso = 0.0
    for i in range(L):
        for c in range(3):
            if w[i, c] > 0.0:
                r = rho[cur, c] * basis[cur, i, 0] + rho[cur, 3 + c] * basis[cur, i, 1] + basis[cur, i, 2] - y[i, c]
                sse += r * r
                sso += y[i, c] * y[i, c]
    diag_out[0] = sse
    diag_out[1] = sso
    return cost, it, status


@njit(parallel=True, cache=True, fastmath=geo.FASTMATH)
def lm_tile_reference(obs, lights, config, max_iter, active, fits):
    """The reference form of `lm_tile` (its first six arguments, with obs (P, L, 3); the
    same results): lm_texel on the (L, 18) basis of the models' basis_lights. Kept for the
    tests, which hold the fast structure-of-arrays path to it."""
    for p in prange(obs.y.shape[0]):
        if active[p]:
            _reference_texel(obs, lights, config, max_iter, fits, p)


@njit(cache=True, fastmath=geo.FASTMATH)
def _reference_texel(obs, lights, config, max_iter, fits, p):
    """lm_texel on texel p, its results into fits. (A function of its own: numba 0.68 loses
    the stores a prange body makes into arrays taken from a tuple argument; the stores of a
    function it calls land.)"""
    c, it, st = lm_texel(obs.y[p], obs.w[p], lights, config, max_iter, fits.theta[p], fits.rho[p], fits.diag[p])
    fits.cost[p] = c
    fits.iterations[p] = it
    fits.status[p] = st


@njit(parallel=True, cache=True, fastmath=geo.FASTMATH)
def model_tile(lights, config, theta, rho, out):
    """The model R into out (P, L, 3) for texels of geometry theta (P, 5) and colour rho
    (P, 6) under lights (bundles.Lights); the held-out lights' predictions."""
    L = lights.l.shape[0]
    for p in prange(theta.shape[0]):
        fr = np.empty((12, 3))
        work = np.empty(32)
        basis = np.empty((L, 18))
        _basis(lights, config, theta[p], fr, work, basis)
        for i in range(L):
            for c in range(3):
                out[p, i, c] = rho[p, c] * basis[i, 0] + rho[p, 3 + c] * basis[i, 1] + basis[i, 2]


# --- the fast path: structure of arrays, values-only trial steps, fused normal equations ---
#
# Same problem, same variable projection and Kaufman Jacobian, same step control as
# lm_texel; what differs is how the sums over lights are formed:
# - the models' `spec_rows` give A, S and (only where needed) their derivatives as rows
#   over lights (branch-free, vectorised loops); the basis of the colour solve is A,
#   B = (1 - w) S, C = w S with the per-light Schlick weight w (0 without Fresnel);
# - a trial step needs only A and S (the cost at the trial point): derivatives are
#   evaluated once per *accepted* step, so a rejected step costs a fraction of one;
# - the normal equations are sums over lights of products of the 7 non-zero derivative
#   components (dA/da, dA/db, dS (5)) with per-light weights that combine the three
#   channels first (exact: JtJ = sum_i [dA dA^T W_dd + (dA dS^T + dS dA^T) W_ds +
#   dS dS^T W_ss], W_** = sum_c w_c (coefficients)), instead of per channel and parameter.
# Tests (tests/fit/test_kernel_soa.py) hold cost, gradient and JtJ to the reference.

N_BLOCK = 4          # texels per parallel work item (scratch is allocated once per item)
# Stop (converged) at a point where the undamped Gauss-Newton step predicts a relative cost
# decrease below PRED_TOL (fast path only; the reference stops on FTOL after the step).
PRED_TOL = 1e-8
SCRATCH_ROWS = 2 * geo.ROWS_GRAD    # float64 rows at the current and trial point


@njit(cache=True, fastmath=geo.FASTMATH)
def _rows_at(config, gs, theta, fr, gvw, rows, grad, zmin=None):
    """rows (geo.RW_*) of the models' spec_rows at geometry theta for config
    (bundles.ModelConfig), with derivatives if grad (frame into fr, scratch gvw (6,)); zmin:
    light_zmin of gs, for beckmann's Smith-free prefix (beckmann.spec_rows), or None."""
    opt_g = config.shadowing
    geo.frame_grad(theta[0], theta[1], theta[2], fr)
    sx = np.exp(theta[3])
    sy = np.exp(theta[4])
    gvw[0] = -1.0
    if config.model_id == 1 and opt_g > 0.0 and config.const_view and gs.shape[1] > 0:
        gvw[0] = beckmann.g1_dir(gs[3, 0], gs[4, 0], gs[5, 0], fr, sx, sy, gvw, 1)
    if config.model_id == 0:
        paper.spec_rows(gs, fr, sx, sy, opt_g, E_SKIP_FIT, gvw, rows, grad)
    else:
        beckmann.spec_rows(gs, fr, sx, sy, opt_g, E_SKIP_FIT, gvw, rows, grad, zmin)


@njit(cache=True, inline="always")
def _fresnel_at(fw, i, zero):
    """Light i's Schlick weight fw[i]; `zero` (0 in the caller's precision) for fw None
    (Fresnel off, the default: the sums that call this are then compiled without the
    weight, the branch pruned)."""
    if fw is None:
        return zero
    return fw[i]


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy", inline="always")
def _channel_terms(w, y, A, B, C):
    """One light's terms of _colour_sums for one channel: w AA, w AB, w BB, w A (y - C),
    w B (y - C), w (y - C)^2."""
    u = y - C
    r = w * u
    wa = w * A
    wb = w * B
    return wa * A, wa * B, wb * B, A * r, B * r, r * u


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _colour_sums(ys, ws, fw, rows, sums, syy=None):
    """Per channel (sum wAA, sum wAB, sum wBB, sum wA(y-C), sum wB(y-C), sum w(y-C)^2) into
    sums (3, 6), with B = (1 - fw) S, C = fw S; ys, ws (3, L) = y, w. Float64 arithmetic
    whatever the inputs' precision (float32 y, w and rows are converted on load: exact).
    syy (3,), optional: the last sum, sum w y^2, precomputed (_weighted_squares), used where
    fw is None (C = 0: the sum does not depend on the rows), so that the loop leaves it out;
    ignored with Fresnel weights."""
    rA = rows[geo.RW_A]
    rS = rows[geo.RW_S]
    y0, y1, y2 = ys[0], ys[1], ys[2]
    w0, w1, w2 = ws[0], ws[1], ws[2]
    a00 = a01 = a02 = a03 = a04 = a05 = 0.0
    a10 = a11 = a12 = a13 = a14 = a15 = 0.0
    a20 = a21 = a22 = a23 = a24 = a25 = 0.0
    each = syy is None or fw is not None      # a constant of the compiled loop (syy only where C = 0)
    for i in range(rA.shape[0]):
        A = np.float64(rA[i])
        S = np.float64(rS[i])
        f = np.float64(_fresnel_at(fw, i, 0.0))
        C = f * S
        B = S - C
        d0, d1, d2, d3, d4, d5 = _channel_terms(np.float64(w0[i]), np.float64(y0[i]), A, B, C)
        a00, a01, a02, a03, a04 = a00 + d0, a01 + d1, a02 + d2, a03 + d3, a04 + d4
        if each:
            a05 += d5
        d0, d1, d2, d3, d4, d5 = _channel_terms(np.float64(w1[i]), np.float64(y1[i]), A, B, C)
        a10, a11, a12, a13, a14 = a10 + d0, a11 + d1, a12 + d2, a13 + d3, a14 + d4
        if each:
            a15 += d5
        d0, d1, d2, d3, d4, d5 = _channel_terms(np.float64(w2[i]), np.float64(y2[i]), A, B, C)
        a20, a21, a22, a23, a24 = a20 + d0, a21 + d1, a22 + d2, a23 + d3, a24 + d4
        if each:
            a25 += d5
    if not each:
        a05, a15, a25 = syy[0], syy[1], syy[2]
    sums[0, 0], sums[0, 1], sums[0, 2], sums[0, 3], sums[0, 4], sums[0, 5] = a00, a01, a02, a03, a04, a05
    sums[1, 0], sums[1, 1], sums[1, 2], sums[1, 3], sums[1, 4], sums[1, 5] = a10, a11, a12, a13, a14, a15
    sums[2, 0], sums[2, 1], sums[2, 2], sums[2, 3], sums[2, 4], sums[2, 5] = a20, a21, a22, a23, a24, a25


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _weighted_squares(ys, ws, syy):
    """syy[c] = sum w_c y_c^2 (float64), _colour_sums' last sum where C = 0."""
    for c in range(3):
        yc = ys[c]
        wc = ws[c]
        a = 0.0
        for i in range(yc.shape[0]):
            y = np.float64(yc[i])
            a += np.float64(wc[i]) * y * y
        syy[c] = a


@njit(cache=True, fastmath=geo.FASTMATH)
def _colour_from_sums(sums, rho, gram, free):
    """The NNLS colour solve of _solve_colour from precomputed sums (3, 6); returns the cost."""
    total = 0.0
    for c in range(3):
        saa, sab, sbb, say, sby, syy = sums[c, 0], sums[c, 1], sums[c, 2], sums[c, 3], sums[c, 4], sums[c, 5]
        gram[c, 0] = saa
        gram[c, 1] = sab
        gram[c, 2] = sbb
        best = syy
        bd = 0.0
        bs = 0.0
        fd = 0.0
        fs = 0.0
        det = saa * sbb - sab * sab
        if det > 1e-14 * (saa * sbb + 1e-300):
            d = (sbb * say - sab * sby) / det
            s = (saa * sby - sab * say) / det
            if d >= 0.0 and s >= 0.0:
                q = syy - 2.0 * (d * say + s * sby) + d * d * saa + 2.0 * d * s * sab + s * s * sbb
                if q < best:
                    best, bd, bs, fd, fs = q, d, s, 1.0, 1.0
        if fd == 0.0 and saa > 0.0:
            d = say / saa
            if d > 0.0:
                q = syy - d * say
                if q < best:
                    best, bd, bs, fd, fs = q, d, 0.0, 1.0, 0.0
        if (fd == 0.0 or fs == 0.0) and sbb > 0.0:
            s = sby / sbb
            if s > 0.0:
                q = syy - s * sby
                if q < best:
                    best, bd, bs, fd, fs = q, 0.0, s, 0.0, 1.0
        rho[c] = bd
        rho[3 + c] = bs
        free[c, 0] = fd
        free[c, 1] = fs
        total += max(best, 0.0)
    return 0.5 * total


@njit(cache=True, inline="always")
def _grad_rows(rows):
    """The rows the normal equations and the gradient read: A, S, dA/da, dA/db, dS (5)."""
    return (rows[geo.RW_A], rows[geo.RW_S], rows[geo.RW_DA], rows[geo.RW_DA + 1], rows[geo.RW_DS],
            rows[geo.RW_DS + 1], rows[geo.RW_DS + 2], rows[geo.RW_DS + 3], rows[geo.RW_DS + 4])


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy", inline="always")
def _weighted_residuals(rho, one, f, A, S, w3, y3):
    """One light's e_c = rs_c (1 - f) + f and u_c = w_c (y_c - rd_c A - e_c S), c = 0, 1, 2
    (f: its Schlick weight; w3, y3 its three weights and observations), in the precision of
    rho and `one`."""
    wa, wb, wc = w3
    ya, yb, yc = y3
    e0 = rho[3] + f * (one - rho[3])
    e1 = rho[4] + f * (one - rho[4])
    e2 = rho[5] + f * (one - rho[5])
    return (e0, e1, e2, wa * (ya - (rho[0] * A + e0 * S)), wb * (yb - (rho[1] * A + e1 * S)),
            wc * (yc - (rho[2] * A + e2 * S)))


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _ne_combined(ws, ys, fw, rows, rho, acc, one=1.0):
    """Channel-combined sums of the normal equations into acc (35,):
    [0:3] sum W_dd dA_k dA_m (00, 01, 11); [3:13] sum W_ds dA_k dS_m (k = 0, 1; m = 0..4);
    [13:28] sum W_ss dS_k dS_m (upper triangle, row-major); [28:30] sum dA_k U_d;
    [30:35] sum dS_k U_s, with e_c = rs_c (1 - fw) + fw, r_c = y_c - rd_c A - e_c S,
    W_dd = sum_c w_c rd_c^2, W_ds = sum_c w_c rd_c e_c, W_ss = sum_c w_c e_c^2,
    U_d = sum_c w_c rd_c r_c, U_s = sum_c w_c e_c r_c.
    Generic in precision: `one` (1.0 or np.float32(1.0)) and rho's type set the arithmetic
    and the accumulators (float32 in the mixed-precision LM); ws, ys (3, L) may be float32
    in either (the float64 path reads them converted)."""
    zero = one - one
    rd0, rd1, rd2 = rho[0], rho[1], rho[2]
    rs0, rs1, rs2 = rho[3], rho[4], rho[5]
    w0, w1, w2 = ws[0], ws[1], ws[2]
    y0, y1, y2 = ys[0], ys[1], ys[2]
    rA, rS, ra0, ra1, rt0, rt1, rt2, rt3, rt4 = _grad_rows(rows)
    d00 = d01 = d11 = zero
    x00 = x01 = x02 = x03 = x04 = x10 = x11 = x12 = x13 = x14 = zero
    ga0 = ga1 = gs0 = gs1 = gs2 = gs3 = gs4 = zero
    for i in range(rA.shape[0]):
        A = rA[i]
        S = rS[i]
        wa, wb, wc = w0[i], w1[i], w2[i]
        e0, e1, e2, u0, u1, u2 = _weighted_residuals(rho, one, _fresnel_at(fw, i, zero), A, S, (wa, wb, wc),
                                                     (y0[i], y1[i], y2[i]))
        Wdd = wa * rd0 * rd0 + wb * rd1 * rd1 + wc * rd2 * rd2
        Wds = wa * rd0 * e0 + wb * rd1 * e1 + wc * rd2 * e2
        Ud = rd0 * u0 + rd1 * u1 + rd2 * u2
        Us = e0 * u0 + e1 * u1 + e2 * u2
        a0, a1 = ra0[i], ra1[i]
        s0, s1, s2, s3, s4 = rt0[i], rt1[i], rt2[i], rt3[i], rt4[i]
        d00 += Wdd * a0 * a0
        d01 += Wdd * a0 * a1
        d11 += Wdd * a1 * a1
        p0 = Wds * a0
        p1 = Wds * a1
        x00 += p0 * s0
        x01 += p0 * s1
        x02 += p0 * s2
        x03 += p0 * s3
        x04 += p0 * s4
        x10 += p1 * s0
        x11 += p1 * s1
        x12 += p1 * s2
        x13 += p1 * s3
        x14 += p1 * s4
        ga0 += a0 * Ud
        ga1 += a1 * Ud
        gs0 += s0 * Us
        gs1 += s1 * Us
        gs2 += s2 * Us
        gs3 += s3 * Us
        gs4 += s4 * Us
    acc[0], acc[1], acc[2] = d00, d01, d11
    acc[3], acc[4], acc[5], acc[6], acc[7] = x00, x01, x02, x03, x04
    acc[8], acc[9], acc[10], acc[11], acc[12] = x10, x11, x12, x13, x14
    acc[28], acc[29] = ga0, ga1
    acc[30], acc[31], acc[32], acc[33], acc[34] = gs0, gs1, gs2, gs3, gs4
    # the dS dS^T block in a second pass (fewer live accumulators per loop)
    t00 = t01 = t02 = t03 = t04 = t11 = t12 = t13 = t14 = t22 = t23 = t24 = t33 = t34 = t44 = zero
    for i in range(rA.shape[0]):
        f = _fresnel_at(fw, i, zero)
        e0 = rs0 + f * (one - rs0)
        e1 = rs1 + f * (one - rs1)
        e2 = rs2 + f * (one - rs2)
        Wss = w0[i] * e0 * e0 + w1[i] * e1 * e1 + w2[i] * e2 * e2
        s0, s1, s2, s3, s4 = rt0[i], rt1[i], rt2[i], rt3[i], rt4[i]
        p0 = Wss * s0
        p1 = Wss * s1
        p2 = Wss * s2
        p3 = Wss * s3
        t00 += p0 * s0
        t01 += p0 * s1
        t02 += p0 * s2
        t03 += p0 * s3
        t04 += p0 * s4
        t11 += p1 * s1
        t12 += p1 * s2
        t13 += p1 * s3
        t14 += p1 * s4
        t22 += p2 * s2
        t23 += p2 * s3
        t24 += p2 * s4
        t33 += p3 * s3
        t34 += p3 * s4
        t44 += Wss * s4 * s4
    acc[13], acc[14], acc[15], acc[16], acc[17] = t00, t01, t02, t03, t04
    acc[18], acc[19], acc[20], acc[21] = t11, t12, t13, t14
    acc[22], acc[23], acc[24] = t22, t23, t24
    acc[25], acc[26] = t33, t34
    acc[27] = t44


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _gradient_k(ws, ys, fw, rows, rho, Jtr, one=1.0):
    """J^T r alone, as _normal_equations_rows computes it (-(sum dA_k U_d + sum dS_k U_s), the
    Kaufman projection drops out against the residual at the optimal colour), in the
    precision of rows, rho and `one`: a quarter of the normal equations' passes, for the
    convergence test with the previous point's J^T J (`lm_texel_mixed`, GRAD_CHECK_REL)."""
    zero = one - one
    rd0, rd1, rd2 = rho[0], rho[1], rho[2]
    w0, w1, w2 = ws[0], ws[1], ws[2]
    y0, y1, y2 = ys[0], ys[1], ys[2]
    rA, rS, ra0, ra1, rt0, rt1, rt2, rt3, rt4 = _grad_rows(rows)
    ga0 = ga1 = gs0 = gs1 = gs2 = gs3 = gs4 = zero
    for i in range(rA.shape[0]):
        e0, e1, e2, u0, u1, u2 = _weighted_residuals(rho, one, _fresnel_at(fw, i, zero), rA[i], rS[i],
                                                     (w0[i], w1[i], w2[i]), (y0[i], y1[i], y2[i]))
        Ud = rd0 * u0 + rd1 * u1 + rd2 * u2
        Us = e0 * u0 + e1 * u1 + e2 * u2
        ga0 += ra0[i] * Ud
        ga1 += ra1[i] * Ud
        gs0 += rt0[i] * Us
        gs1 += rt1[i] * Us
        gs2 += rt2[i] * Us
        gs3 += rt3[i] * Us
        gs4 += rt4[i] * Us
    Jtr[0] = -(np.float64(ga0) + np.float64(gs0))
    Jtr[1] = -(np.float64(ga1) + np.float64(gs1))
    Jtr[2] = -np.float64(gs2)
    Jtr[3] = -np.float64(gs3)
    Jtr[4] = -np.float64(gs4)


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _ne_channel(wc, fw, rows, rsc, out, one=1.0):
    """Per-channel sums for the Kaufman projection into out (14,): [0:2] sum w A dA_k,
    [2:7] sum w A e dS_k, [7:9] sum w B dA_k, [9:14] sum w B e dS_k (B = (1 - fw) S,
    e = rs_c (1 - fw) + fw); generic in precision as _ne_combined."""
    zero = one - one
    rA, rS, ra0, ra1, rt0, rt1, rt2, rt3, rt4 = _grad_rows(rows)
    pa0 = pa1 = qa0 = qa1 = qa2 = qa3 = qa4 = zero
    pb0 = pb1 = qb0 = qb1 = qb2 = qb3 = qb4 = zero
    for i in range(rA.shape[0]):
        f = _fresnel_at(fw, i, zero)
        e = rsc + f * (one - rsc)
        wA = wc[i] * rA[i]
        wB = wc[i] * (rS[i] - f * rS[i])
        wAe = wA * e
        wBe = wB * e
        a0, a1 = ra0[i], ra1[i]
        s0, s1, s2, s3, s4 = rt0[i], rt1[i], rt2[i], rt3[i], rt4[i]
        pa0 += wA * a0
        pa1 += wA * a1
        qa0 += wAe * s0
        qa1 += wAe * s1
        qa2 += wAe * s2
        qa3 += wAe * s3
        qa4 += wAe * s4
        pb0 += wB * a0
        pb1 += wB * a1
        qb0 += wBe * s0
        qb1 += wBe * s1
        qb2 += wBe * s2
        qb3 += wBe * s3
        qb4 += wBe * s4
    out[0], out[1], out[2], out[3], out[4], out[5], out[6] = pa0, pa1, qa0, qa1, qa2, qa3, qa4
    out[7], out[8], out[9], out[10], out[11], out[12], out[13] = pb0, pb1, qb0, qb1, qb2, qb3, qb4


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _ne_channels_plain(ws, rows, out, one=1.0):
    """_ne_channel's sums for all three channels with Fresnel off (B = S, e = rs_c, a
    factor the caller applies) into out (42,): channel c at 14 c, [0:2] sum w A dA_k,
    [2:7] sum w A dS_k, [7:9] sum w S dA_k, [9:14] sum w S dS_k. Two passes over the
    lights, one per basis row (A, then S), each with the three channels' 21 sums, in place
    of three passes with 14 each: 22 instead of 30 row reads, which come from L2 (a
    texel's rows are ~80 KB)."""
    zero = one - one
    rA, rS, ra0, ra1, rt0, rt1, rt2, rt3, rt4 = _grad_rows(rows)
    w0, w1, w2 = ws[0], ws[1], ws[2]
    for part in range(2):
        src = rA if part == 0 else rS
        a = b = c = (zero, zero, zero, zero, zero, zero, zero)     # channels 0, 1, 2
        for i in range(src.shape[0]):
            X = src[i]
            d = (ra0[i], ra1[i], rt0[i], rt1[i], rt2[i], rt3[i], rt4[i])
            a = _add_scaled7(a, w0[i] * X, d)
            b = _add_scaled7(b, w1[i] * X, d)
            c = _add_scaled7(c, w2[i] * X, d)
        for ch, t in enumerate((a, b, c)):
            o = 14 * ch + 7 * part
            out[o], out[o + 1], out[o + 2], out[o + 3], out[o + 4], out[o + 5], out[o + 6] = t


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy", inline="always")
def _add_scaled7(t, x, d):
    """t + x d for 7-tuples t, d (register accumulators of _ne_channels_plain)."""
    return (t[0] + x * d[0], t[1] + x * d[1], t[2] + x * d[2], t[3] + x * d[3], t[4] + x * d[4], t[5] + x * d[5],
            t[6] + x * d[6])


class Colour(NamedTuple):
    """The colour solve at one point (`_colour_from_sums`): rho (6,) = (rho_d RGB, rho_s RGB),
    gram (3, 3) per channel (sum wAA, sum wAB, sum wBB), free (3, 2) 1 where rho_d,c /
    rho_s,c is not at its bound 0."""

    rho: np.ndarray
    gram: np.ndarray
    free: np.ndarray


class NormalEquations(NamedTuple):
    """The LM's normal equations J^T J (N_GEOM, N_GEOM), J^T r (N_GEOM,) and the scratch
    `_normal_equations_rows` forms them in: acc (35,) (`_ne_combined`), pc (42,)
    (`_ne_channel`, `_ne_channels_plain`), M (3, 2, N_GEOM) = Phi^T J per channel."""

    JtJ: np.ndarray
    Jtr: np.ndarray
    acc: np.ndarray
    pc: np.ndarray
    M: np.ndarray


@njit(cache=True)
def _new_normal_equations():
    return NormalEquations(np.empty((N_GEOM, N_GEOM)), np.empty(N_GEOM), np.empty(35), np.empty(42),
                           np.empty((3, 2, N_GEOM)))


@njit(cache=True, fastmath=geo.FASTMATH)
def _normal_equations_rows(ws, ys, fw, rows, colour, rk, one, ne):
    """Kaufman-projected J^T J and J^T r (as _normal_equations) into ne (NormalEquations)
    from the SoA rows and the colour solve `colour` (Colour) at their point, with the sums
    over lights in the precision of fw, rows, rk (= colour.rho in that precision) and one
    (1.0 or np.float32(1.0)); the 5 x 5 assembly in float64."""
    rho, gram, free = colour
    JtJ, Jtr, acc, pc, M = ne
    _ne_combined(ws, ys, fw, rows, rk, acc, one)
    for k in range(N_GEOM):
        for m in range(N_GEOM):
            JtJ[k, m] = 0.0
    # symmetric cross terms: entry (k, m) gets X_km + X_mk (X_km = 0 for k >= 2)
    for k in range(N_GEOM):
        for m in range(k, N_GEOM):
            v = 0.0
            if k < 2:
                v += acc[3 + 5 * k + m]
            if m < 2:
                v += acc[3 + 5 * m + k]
            JtJ[k, m] = v
    JtJ[0, 0] += acc[0]
    JtJ[0, 1] += acc[1]
    JtJ[1, 1] += acc[2]
    t = 13
    for k in range(N_GEOM):
        for m in range(k, N_GEOM):
            JtJ[k, m] += acc[t]
            t += 1
    Jtr[0] = -(acc[28] + acc[30])
    Jtr[1] = -(acc[29] + acc[31])
    Jtr[2] = -acc[32]
    Jtr[3] = -acc[33]
    Jtr[4] = -acc[34]
    if fw is None:
        _ne_channels_plain(ws, rows, pc, one)
    for c in range(3):
        rd = rho[c]
        if fw is None:
            # Fresnel off: e = rs_c, one factor of the channel's sums (_ne_channels_plain)
            o = 14 * c
            e = rho[3 + c]
            for k in range(N_GEOM):
                M[c, 0, k] = -((rd * pc[o + k] if k < 2 else 0.0) + e * pc[o + 2 + k])
                M[c, 1, k] = -((rd * pc[o + 7 + k] if k < 2 else 0.0) + e * pc[o + 9 + k])
        else:
            _ne_channel(ws[c], fw, rows, rk[3 + c], pc, one)
            for k in range(N_GEOM):
                M[c, 0, k] = -((rd * pc[k] if k < 2 else 0.0) + pc[2 + k])
                M[c, 1, k] = -((rd * pc[7 + k] if k < 2 else 0.0) + pc[9 + k])
        fd = free[c, 0] > 0.0
        fs = free[c, 1] > 0.0
        saa, sab, sbb = gram[c, 0], gram[c, 1], gram[c, 2]
        if fd and fs:
            det = saa * sbb - sab * sab
            if det > 0.0:
                i00, i01, i11 = sbb / det, -sab / det, saa / det
                for k in range(N_GEOM):
                    for m in range(k, N_GEOM):
                        JtJ[k, m] -= (M[c, 0, k] * (i00 * M[c, 0, m] + i01 * M[c, 1, m])
                                      + M[c, 1, k] * (i01 * M[c, 0, m] + i11 * M[c, 1, m]))
        elif fd and saa > 0.0:
            for k in range(N_GEOM):
                for m in range(k, N_GEOM):
                    JtJ[k, m] -= M[c, 0, k] * M[c, 0, m] / saa
        elif fs and sbb > 0.0:
            for k in range(N_GEOM):
                for m in range(k, N_GEOM):
                    JtJ[k, m] -= M[c, 1, k] * M[c, 1, m] / sbb
    for k in range(N_GEOM):
        for m in range(k):
            JtJ[k, m] = JtJ[m, k]


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _load_planar64(y, w, ys, ws, wys):
    """One texel's planar (3, L) float32 observations and weights as float64 y, w and w y
    (3, L) (the K-lobe LM's sums read them so)."""
    for c in range(3):
        yc, wc = y[c], w[c]
        a, b, q = ys[c], ws[c], wys[c]
        for i in range(yc.shape[0]):
            u = np.float64(yc[i])
            v = np.float64(wc[i])
            a[i] = u
            b[i] = v
            q[i] = u * v


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _weight_range(ys, ws):
    """The largest weight and |w y| of one texel's planar (3, L) float32 y, w (the mixed
    path's range check, MIXED_W_MAX): a max over the values' int32 bit patterns, which
    order as the non-negative floats do and vectorise (float max reductions do not without
    no-NaN fast-math); |w y| in float32, where an overflow is +inf and NaN is larger still,
    so both fail the check. Negative weights (not made by core) do not count."""
    m = np.int32(0)
    for c in range(3):
        yc = ys[c]
        wc = ws[c]
        for i in range(yc.shape[0]):
            b = np.float32(wc[i])
            q = np.float32(abs(yc[i] * b))
            m = max(m, max(b.view(np.int32), q.view(np.int32)))
    return np.float64(np.int32(m).view(np.float32))


@njit(cache=True, fastmath=geo.FASTMATH)
def _gn_decrease(JtJ, Jtr, Aw, gn):
    """Gauss-Newton's predicted cost decrease 1/2 g^T (J^T J)^-1 g, with the undamped step's
    negative in gn; -1 where J^T J is not positive definite. Aw: scratch (N_GEOM, N_GEOM)."""
    for k in range(N_GEOM):
        for m in range(N_GEOM):
            Aw[k, m] = JtJ[k, m]
    if not _cholesky_solve(Aw, Jtr, gn):
        return -1.0
    pred = 0.0
    for k in range(N_GEOM):
        pred += 0.5 * Jtr[k] * gn[k]
    return pred


@njit(cache=True, fastmath=geo.FASTMATH)
def _model_decrease(JtJ, Jtr, step):
    """The decrease the Gauss-Newton model predicts for a step: -(g . s + 1/2 s^T J^T J s)."""
    n = JtJ.shape[0]
    d = 0.0
    for k in range(n):
        q = 0.0
        for m in range(n):
            q += JtJ[k, m] * step[m]
        d -= step[k] * (Jtr[k] + 0.5 * q)
    return d


@njit(cache=True, fastmath=geo.FASTMATH)
def _damped_step(JtJ, Jtr, lam, theta, Aw, step, trial):
    """Marquardt's step: (J^T J + lam max(diag(J^T J), 1e-12 max diag)) step = -J^T r and
    trial = theta + step, for any number of parameters (the single- and K-lobe LMs; the
    floor keeps a parameter without signal, e.g. a lobe zero on every light, damped). The
    caller clamps trial to its box. Returns |step|; -1 where J^T J has no positive diagonal
    (no signal), -2 where the damped system is not positive definite (raise lam)."""
    n = JtJ.shape[0]
    dmax = 0.0
    for k in range(n):
        dmax = max(dmax, JtJ[k, k])
    if dmax <= 0.0:
        return -1.0
    for k in range(n):
        for m in range(n):
            Aw[k, m] = JtJ[k, m]
        Aw[k, k] += lam * max(JtJ[k, k], 1e-12 * dmax)
        Jtr[k] = -Jtr[k]
    ok = _cholesky_solve(Aw, Jtr, step)
    for k in range(n):
        Jtr[k] = -Jtr[k]
    if not ok:
        return -2.0
    snorm = 0.0
    for k in range(n):
        trial[k] = theta[k] + step[k]
        snorm += step[k] * step[k]
    return np.sqrt(snorm)


@njit(cache=True, fastmath=geo.FASTMATH, inline="always")
def _judge_trial(c_new, cost, lam, step_norm, ftol):
    """Marquardt's update after a trial of cost c_new from a point of cost `cost` (all the
    LMs: single- and K-lobe, reference and fast). Accepted (lower cost): lam x 0.3 (floor
    1e-9), done when the decrease is <= ftol of the new cost (ftol 0: no such test) or the
    step <= XTOL. Rejected: lam x 10, done when lam > LAMBDA_MAX or the step <= XTOL (a
    damped system that is not positive definite: step_norm inf). Returns (accepted, cost,
    lam, done)."""
    if c_new < cost:
        return True, c_new, max(lam * 0.3, 1e-9), cost - c_new <= ftol * c_new or step_norm <= XTOL
    lam = lam * 10.0
    return False, cost, lam, lam > LAMBDA_MAX or step_norm <= XTOL


@njit(cache=True, inline="always")
def _has_start(alt):
    """alt (5,) holds a second start: every value finite (init's theta_alt is NaN where none)."""
    ok = True
    for k in range(N_GEOM):
        ok &= np.isfinite(alt[k])
    return ok


@njit(cache=True, fastmath=geo.FASTMATH, inline="always")
def _start_from(alt, trial):
    """The second start into trial, clamped to the LM's box as the first is."""
    for k in range(N_GEOM):
        trial[k] = alt[k]
    _clamp(trial)


@njit(cache=True, fastmath=geo.FASTMATH, inline="always")
def _better_start(c_alt, cost, trial, theta):
    """The LM's choice between its two starts (init.ALT_NOISE, docs/fit.md step 3): the
    second (in trial, its rows and colour in slot 1) where its cost is lower, then copied
    to theta. Returns (took it, the start's cost, the slot of the start's rows)."""
    if c_alt < cost:
        for k in range(N_GEOM):
            theta[k] = trial[k]
        return True, c_alt, 1
    return False, cost, 0


@njit(cache=True, fastmath=geo.FASTMATH)
def lm_texel_soa(ys, ws, light_soa, fw, config, max_iter, fits, texel, scratch, alt):
    """lm_texel on the fast path (same problem, step control and results up to rounding) for
    texel p of fits (bundles.TexelFits, written in place: theta in: the start).
    ys, ws (3, L) its observations and weights (float32 rows of lm_tile's planar tile, read
    in float64), light_soa (bundles.LightRows; gs read), fw (L,) Fresnel weights (models'
    fresnel_row), config (bundles.ModelConfig), scratch (SCRATCH_ROWS, L) float64
    caller-owned; alt (5,) a second start (NaN: none), taken instead of theta where its
    cost is lower (`_better_start`). Returns whether it took the second start.

    Every model evaluation (the start and each trial) computes the rows with derivatives:
    an accepted trial's rows then give the normal equations at the new point directly,
    and nearly every trial is accepted (a rejected one costs the derivatives in vain)."""
    gs = light_soa.gs
    theta = fits.theta[texel]
    grows = (scratch[0:geo.ROWS_GRAD], scratch[geo.ROWS_GRAD:2 * geo.ROWS_GRAD])
    fr = np.empty((12, 3))
    gvw = np.empty(6)
    sums = np.empty((3, 6))
    rho = np.empty((2, 6))
    gram = np.empty((2, 3, 3))
    free = np.empty((2, 3, 2))
    ne = _new_normal_equations()
    JtJ, Jtr = ne.JtJ, ne.Jtr
    Aw = np.empty((N_GEOM, N_GEOM))
    step = np.empty(N_GEOM)
    trial = np.empty(N_GEOM)
    _clamp(theta)
    cur = 0
    _rows_at(config, gs, theta, fr, gvw, grows[cur], True)
    _colour_sums(ys, ws, fw, grows[cur], sums)
    cost = _colour_from_sums(sums, rho[cur], gram[cur], free[cur])
    took = False
    if _has_start(alt):
        _start_from(alt, trial)
        _rows_at(config, gs, trial, fr, gvw, grows[1], True)
        _colour_sums(ys, ws, fw, grows[1], sums)
        c_alt = _colour_from_sums(sums, rho[1], gram[1], free[1])
        took, cost, cur = _better_start(c_alt, cost, trial, theta)
    lam = 1e-3
    status = STATUS_MAXITER
    it = 0
    need_ne = True
    while it < max_iter:
        it += 1
        if need_ne:
            _normal_equations_rows(ws, ys, fw, grows[cur], Colour(rho[cur], gram[cur], free[cur]), rho[cur], 1.0, ne)
            need_ne = False
            # Gauss-Newton's predicted decrease 1/2 g^T (J^T J)^-1 g: when even the undamped
            # step promises less than PRED_TOL relative, the point is a minimum to that
            # tolerance; stop without evaluating a trial (which would cost a model pass)
            pred = _gn_decrease(JtJ, Jtr, Aw, step) if PRED_TOL > 0.0 else -1.0
            if 0.0 <= pred <= PRED_TOL * cost:
                status = STATUS_CONVERGED
                it -= 1          # no trial step was evaluated in this iteration
                break
        step_norm = _damped_step(JtJ, Jtr, lam, theta, Aw, step, trial)
        if step_norm == -1.0:
            status = STATUS_NOSIGNAL
            break
        if step_norm == -2.0:
            _, cost, lam, done = _judge_trial(np.inf, cost, lam, np.inf, FTOL)
            if done:
                status = STATUS_CONVERGED
                break
            continue
        _clamp(trial)
        nxt = 1 - cur
        _rows_at(config, gs, trial, fr, gvw, grows[nxt], True)
        _colour_sums(ys, ws, fw, grows[nxt], sums)
        c_new = _colour_from_sums(sums, rho[nxt], gram[nxt], free[nxt])
        accepted, cost, lam, done = _judge_trial(c_new, cost, lam, step_norm, FTOL)
        if accepted:
            for k in range(N_GEOM):
                theta[k] = trial[k]
            cur = nxt
            need_ne = True
        if done:
            status = STATUS_CONVERGED
            break
    _write_result(fits, texel, rho[cur], cost, it, status)
    _diagnostics(ys, ws, fw, grows[cur], rho[cur], fits.diag[texel])
    return took


@njit(cache=True, inline="always")
def _write_result(fits, p, rho, cost, iterations, status):
    """Texel p's colour, cost, iteration count and status into fits (bundles.TexelFits)."""
    for k in range(6):
        fits.rho[p, k] = rho[k]
    fits.cost[p] = cost
    fits.iterations[p] = iterations
    fits.status[p] = status


# --- mixed precision: float32 steps, float64 decisions ---------------------------------------
#
# For the common configuration (beckmann, Smith G on, a fixed camera) lm_tile runs
# lm_texel_mixed: the rows (A, S and derivatives) of every step and the sums of the normal
# equations in float32, 8 lights per AVX2 vector instead of 4; the colour solve's sums in
# float64 from those rows (which give the reported cost, colour and diagnostics, the cost
# to ~1e-6 relative). Why the float32 steps lose nothing (docs/fit.md, "Mixed precision"):
# the rows' rounding (~3e-7 relative) perturbs the gradient, and so the point where it
# vanishes, by a cost excess of second order in that rounding (~1e-12 relative); what it
# does perturb at first order is the cost itself (~1e-6 relative at an SNR of ~300), so step
# decisions below that level are not taken on the float32 cost: when the undamped
# Gauss-Newton step predicts a relative decrease below MIXED_NOISE_REL, the float32 phase
# stops and that one step (the polish) is kept only if it lowers the cost, judged on the cost
# change computed to a fraction of itself (polish_change).
MIXED_NOISE_REL = 1e-5
# A texel with a weight or |w y| above this runs the float64 path: the float32 sums of the
# normal equations (~L x w x derivatives^2) must stay far below float32's 3.4e38.
MIXED_W_MAX = 1e18
# After an accepted step that lowered the cost by at most GRAD_CHECK_REL of itself, the next
# convergence test (is the Gauss-Newton decrease below PRED_TOL, or below MIXED_NOISE_REL:
# the polish?) takes the gradient at the new point (_gradient_k) with the previous point's
# J^T J, in place of the whole normal equations: after so small a step J^T J has hardly
# changed. Only where that predicts convergence or the polish; otherwise the normal
# equations are formed as before. Measured on the bench's 1,024 texels (1,605 such tests):
# after steps of <= 1 % decrease the prediction with the previous J^T J is within 5 % of
# the fresh one in 90 % of the tests, never below 0.95 of it, and both make the same
# decision in all 893 cases; after steps of 1-5 % they disagreed in 2 of 135. On an
# isotropic lobe (psi undetermined, a curved valley) it can be 50x too low after such a
# step: hence the margin (its verdicts are used only below GRAD_CHECK_MARGIN x PRED_TOL, or
# for a polish above PRED_TOL / GRAD_CHECK_MARGIN), the polish's check against the
# prediction (redone from the point's own normal equations if it falls short), and
# GRAD_CHECK_FIT: the step's actual decrease within 5 % of what the model predicted.
GRAD_CHECK_REL = 1e-2
GRAD_CHECK_MARGIN = 0.5
GRAD_CHECK_FIT = 0.05
# A polish that lowered the cost by more than POLISH_AGAIN of itself is followed by the
# convergence test at its point (normal equations there) rather than taken as the end.
POLISH_AGAIN = 1e-7
# A polish that achieved less than POLISH_FIT of its predicted decrease, where that
# prediction exceeds POLISH_RETRY of the cost (a change float32 costs resolve), is followed
# by damped LM steps: one Gauss-Newton step from such a point does not reach the minimum.
POLISH_FIT = 0.5
POLISH_RETRY = 1e-6
SCRATCH32_ROWS = 2 * geo.ROWS_GRAD    # float32 rows at the current and trial point
_ONE32 = np.float32(1.0)


@njit(cache=True, fastmath=geo.FASTMATH)
def _rows_at32(gs, gs32, theta, fr, gvw, rows32, zmin=None):
    """Float32 rows with derivatives (beckmann.rows_fixed_view_f32) at geometry theta; zmin:
    the running minimum of the lights' z (light_zmin), or None."""
    geo.frame_grad(theta[0], theta[1], theta[2], fr)
    sx = np.exp(theta[3])
    sy = np.exp(theta[4])
    gvw[0] = beckmann.g1_dir(gs[3, 0], gs[4, 0], gs[5, 0], fr, sx, sy, gvw, 1)
    beckmann.rows_fixed_view_f32(gs32, fr, sx, sy, E_SKIP_FIT, gvw, rows32, zmin)


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def polish_change(ys, ws, gs, fw, rows0, rows1, rho0, rho1, theta0, theta1):
    """The cost change 1/2 sum w [(R1 - y)^2 - (R0 - y)^2] from (float32 rows0 with
    derivatives, colour rho0) at theta0 to (rows1, rho1) at theta1, for beckmann with a
    fixed camera (sums in float64), accurate to a small fraction of itself however small
    the step. R1 - R0 is never formed as a difference of the two evaluations (whose float32
    rounding, ~3e-7 of R, is as large as the change of a polish step) but as the colour's
    change times the rows at theta0 plus the new colour times the rows' change: the diffuse
    row A = max(l . N, 0) in float64 at both normals (exact across the terminator, where
    it has a kink), the specular row's change by the trapezoidal rule on its derivative
    rows at both ends, dS ~ (dS/dtheta(0) + dS/dtheta(1)) d / 2 (error of third order in
    the step d; Atkinson, An Introduction to Numerical Analysis, 5.1). The sum is
    sum w dR (r0 + dR / 2) with r0 = R0 - y, whose float32 error enters only multiplied by
    dR. ys, ws (3, L); gs (9, L) float64 light geometry (light_rows); fw (L,) Schlick
    weights or None. tests/fit/test_kernel_mixed.py holds it to float64 evaluations."""
    rS0 = rows0[geo.RW_S]
    # half the step, float32 (the derivative rows' precision: dS to ~1e-7 of itself)
    h0, h1, h2, h3, h4 = (np.float32(0.5 * (theta1[0] - theta0[0])), np.float32(0.5 * (theta1[1] - theta0[1])),
                          np.float32(0.5 * (theta1[2] - theta0[2])), np.float32(0.5 * (theta1[3] - theta0[3])),
                          np.float32(0.5 * (theta1[4] - theta0[4])))
    # the normals N = (a, b, 1) / |(a, b, 1)| (geometry.frame_grad), zero where the fixed
    # camera does not see the texel (A = 0 there, as the rows have it)
    v0, v1, v2 = gs[3, 0], gs[4, 0], gs[5, 0]
    i0 = 1.0 / np.sqrt(1.0 + theta0[0] * theta0[0] + theta0[1] * theta0[1])
    i1 = 1.0 / np.sqrt(1.0 + theta1[0] * theta1[0] + theta1[1] * theta1[1])
    m00, m01, m02 = theta0[0] * i0, theta0[1] * i0, i0
    m10, m11, m12 = theta1[0] * i1, theta1[1] * i1, i1
    if v0 * m00 + v1 * m01 + v2 * m02 <= 0.0:
        m00 = m01 = m02 = 0.0
    if v0 * m10 + v1 * m11 + v2 * m12 <= 0.0:
        m10 = m11 = m12 = 0.0
    dn0, dn1, dn2 = m10 - m00, m11 - m01, m12 - m02
    rd0, rd1, rd2, rs0, rs1, rs2 = rho0[0], rho0[1], rho0[2], rho0[3], rho0[4], rho0[5]
    qd0, qd1, qd2, qs0, qs1, qs2 = rho1[0], rho1[1], rho1[2], rho1[3], rho1[4], rho1[5]
    ed0, ed1, ed2, es0, es1, es2 = qd0 - rd0, qd1 - rd1, qd2 - rd2, qs0 - rs0, qs1 - rs1, qs2 - rs2
    lx, ly, lz = gs[0], gs[1], gs[2]
    y0, y1, y2 = ys[0], ys[1], ys[2]
    w0, w1, w2 = ws[0], ws[1], ws[2]
    acc = 0.0
    for i in range(rS0.shape[0]):
        dS = np.float64((rows0[geo.RW_DS, i] + rows1[geo.RW_DS, i]) * h0
                        + (rows0[geo.RW_DS + 1, i] + rows1[geo.RW_DS + 1, i]) * h1
                        + (rows0[geo.RW_DS + 2, i] + rows1[geo.RW_DS + 2, i]) * h2
                        + (rows0[geo.RW_DS + 3, i] + rows1[geo.RW_DS + 3, i]) * h3
                        + (rows0[geo.RW_DS + 4, i] + rows1[geo.RW_DS + 4, i]) * h4)
        c0 = lx[i] * m00 + ly[i] * m01 + lz[i] * m02
        c1 = lx[i] * m10 + ly[i] * m11 + lz[i] * m12
        A = max(c0, 0.0)
        # both lit: the change l . dN without cancellation; across the terminator the values'
        dA = lx[i] * dn0 + ly[i] * dn1 + lz[i] * dn2 if (c0 > 0.0) & (c1 > 0.0) else max(c1, 0.0) - A
        S = np.float64(rS0[i])
        f = np.float64(_fresnel_at(fw, i, 0.0))
        fS = f * S
        fdS = f * dS
        B = S - fS
        dB = dS - fdS
        u = rd0 * A + rs0 * B + fS - np.float64(y0[i])
        e = ed0 * A + qd0 * dA + es0 * B + qs0 * dB + fdS
        acc += np.float64(w0[i]) * e * (u + 0.5 * e)
        u = rd1 * A + rs1 * B + fS - np.float64(y1[i])
        e = ed1 * A + qd1 * dA + es1 * B + qs1 * dB + fdS
        acc += np.float64(w1[i]) * e * (u + 0.5 * e)
        u = rd2 * A + rs2 * B + fS - np.float64(y2[i])
        e = ed2 * A + qd2 * dA + es2 * B + qs2 * dB + fdS
        acc += np.float64(w2[i]) * e * (u + 0.5 * e)
    return acc


@njit(cache=True, fastmath=geo.FASTMATH)
def lm_texel_mixed(ys, ws, light_soa, fw, fw32, max_iter, fits, texel, scratch32, alt):
    """lm_texel_soa for beckmann with Smith G on and a fixed camera, in mixed precision (see
    above): same variable projection, Kaufman Jacobian and step control, for texel `texel` of fits
    (bundles.TexelFits, written in place); ys, ws (3, L) float32 with weights and
    |w y| <= MIXED_W_MAX (lm_tile checks); light_soa (bundles.LightRows: float64 and
    float32 geometry, the running minimum z with which the rows skip the Smith term where
    it is 1); fw, fw32 the Fresnel weights in float64 and float32, or both None (Fresnel
    off); scratch32 (SCRATCH32_ROWS, L) float32; alt (5,) a second start (NaN: none;
    `_better_start`, on the float32 rows' costs). The cost, colour and diagnostics written
    are float64 sums over the float32 rows at the final theta (the cost to ~1e-6 relative;
    where polish steps, or damped steps after a polish that fell short, were taken, the
    float32 cost before them plus their polish_change). Returns whether it took the
    second start."""
    gs, gs32, zmin = light_soa
    theta = fits.theta[texel]
    grows = (scratch32[0:geo.ROWS_GRAD], scratch32[geo.ROWS_GRAD:2 * geo.ROWS_GRAD])
    fr = np.empty((12, 3))
    gvw = np.empty(6)
    sums = np.empty((3, 6))
    rho = np.empty((2, 6))
    rho32 = np.empty(6, np.float32)
    gram = np.empty((2, 3, 3))
    free = np.empty((2, 3, 2))
    ne = _new_normal_equations()
    JtJ, Jtr = ne.JtJ, ne.Jtr
    Aw = np.empty((N_GEOM, N_GEOM))
    step = np.empty(N_GEOM)
    gn = np.empty(N_GEOM)
    trial = np.empty(N_GEOM)
    _clamp(theta)
    cur = 0
    # Fresnel off: sum w y^2 once, not in every colour sum's loop
    if fw is None:
        syy = np.empty(3)
        _weighted_squares(ys, ws, syy)
    else:
        syy = None
    _rows_at32(gs, gs32, theta, fr, gvw, grows[cur], zmin)
    _colour_sums(ys, ws, fw, grows[cur], sums, syy)
    cost = _colour_from_sums(sums, rho[cur], gram[cur], free[cur])
    took = False
    if _has_start(alt):
        _start_from(alt, trial)
        _rows_at32(gs, gs32, trial, fr, gvw, grows[1], zmin)
        _colour_sums(ys, ws, fw, grows[1], sums, syy)
        c_alt = _colour_from_sums(sums, rho[1], gram[1], free[1])
        took, cost, cur = _better_start(c_alt, cost, trial, theta)
    lam = 1e-3
    status = STATUS_MAXITER
    it = 0
    need_ne = True
    small_step = False      # the last accepted step lowered the cost by <= GRAD_CHECK_REL
    damped = False          # after a polish that fell short: damped steps only, judged on polish_change
    offset = 0.0            # the reported cost minus `cost` (taken polish steps)
    while it < max_iter:
        it += 1
        if need_ne:
            for k in range(6):
                rho32[k] = np.float32(rho[cur, k])
            # after a small step, the test with the previous point's J^T J (GRAD_CHECK_REL),
            # taken where it predicts convergence or the polish; otherwise the normal equations
            stale = False
            if small_step:
                _gradient_k(ws, ys, fw32, grows[cur], rho32, Jtr, _ONE32)
                pred = _gn_decrease(JtJ, Jtr, Aw, gn)
                # (decisive only well clear of PRED_TOL: the two predictions differ by a few %)
                stale = (0.0 <= pred <= GRAD_CHECK_MARGIN * PRED_TOL * cost) or (
                    PRED_TOL * cost < GRAD_CHECK_MARGIN * pred <= GRAD_CHECK_MARGIN * MIXED_NOISE_REL * cost)
            if not stale:
                _normal_equations_rows(ws, ys, fw32, grows[cur], Colour(rho[cur], gram[cur], free[cur]), rho32,
                                       _ONE32, ne)
                pred = _gn_decrease(JtJ, Jtr, Aw, gn)
            need_ne = False
            if 0.0 <= pred <= PRED_TOL * cost:
                status = STATUS_CONVERGED
                it -= 1
                break
            if (not damped) and 0.0 <= pred <= MIXED_NOISE_REL * cost:
                # below the float32 cost's resolution: the polish, the Gauss-Newton step judged
                # on its cost change computed to a fraction of itself (polish_change: float32
                # rows with derivatives at both points, the change formed without
                # cancellation), which float32 costs cannot resolve at this size
                for k in range(N_GEOM):
                    trial[k] = theta[k] - gn[k]
                _clamp(trial)
                nxt = 1 - cur
                _rows_at32(gs, gs32, trial, fr, gvw, grows[nxt], zmin)
                _colour_sums(ys, ws, fw, grows[nxt], sums, syy)
                c_pol = _colour_from_sums(sums, rho[nxt], gram[nxt], free[nxt])
                change = polish_change(ys, ws, gs, fw, grows[cur], grows[nxt], rho[cur], rho[nxt], theta, trial)
                if stale and change > GRAD_CHECK_MARGIN * PRED_TOL * cost - pred:
                    # the step from the previous J^T J fell short of its prediction by more
                    # than the convergence tolerance (J^T J near singular: an isotropic
                    # lobe's psi): this point again, with its own normal equations
                    small_step = False
                    need_ne = True
                    it -= 1
                    continue
                it += 1                 # the polish counts as an iteration
                if change < 0.0:
                    # the steps compare float32-row costs, whose rounding differs from point to
                    # point by ~1e-6 of the cost (more than a polish's change): `cost` goes on
                    # as the polish point's float32 one, the difference to the cost before
                    # plus the change (to a fraction of itself) carried in `offset`
                    offset += cost + change - c_pol
                    cost = c_pol
                    for k in range(N_GEOM):
                        theta[k] = trial[k]
                    cur = nxt
                achieved = -min(change, 0.0)
                if achieved < POLISH_FIT * pred and pred > POLISH_RETRY * cost:
                    # the Gauss-Newton step fell well short of a decrease that float32 costs
                    # resolve (a curved valley, e.g. an isotropic lobe's psi): the quadratic
                    # model does not hold near this minimum; from here on, damped steps
                    # (Marquardt's schedule) judged on their accurate cost change
                    damped = True
                    lam = max(lam, 1e-3) * 10.0
                    small_step = False
                    need_ne = change < 0.0 or stale      # a new point, or a J^T J not its own
                    continue
                if achieved > POLISH_AGAIN * cost:
                    # a large step: the test again at its point, with its own normal equations
                    small_step = False
                    need_ne = True
                    continue
                status = STATUS_CONVERGED
                break
        step_norm = _damped_step(JtJ, Jtr, lam, theta, Aw, step, trial)
        if step_norm == -1.0:
            status = STATUS_NOSIGNAL
            break
        if step_norm == -2.0:
            _, cost, lam, done = _judge_trial(np.inf, cost, lam, np.inf, 0.0)
            if done:
                status = STATUS_CONVERGED
                break
            continue
        _clamp(trial)
        nxt = 1 - cur
        _rows_at32(gs, gs32, trial, fr, gvw, grows[nxt], zmin)
        _colour_sums(ys, ws, fw, grows[nxt], sums, syy)
        c_new = _colour_from_sums(sums, rho[nxt], gram[nxt], free[nxt])
        c_old = cost
        if damped:
            # after a polish that fell short the decreases left are at the float32 costs'
            # rounding (~1e-6 of the cost from point to point): judged on polish_change
            c_judge = cost + polish_change(ys, ws, gs, fw, grows[cur], grows[nxt], rho[cur], rho[nxt], theta, trial)
        else:
            c_judge = c_new
        accepted, cost, lam, done = _judge_trial(c_judge, cost, lam, step_norm, 0.0)
        if accepted:
            offset += c_judge - c_new          # `cost` goes on as the float32 one (0 unless damped)
            cost = c_new
            for k in range(N_GEOM):
                step[k] = trial[k] - theta[k]      # as clamped
                theta[k] = trial[k]
            cur = nxt
            need_ne = True
            dec = c_old - c_judge
            small_step = (not damped) and dec <= GRAD_CHECK_REL * c_judge and abs(
                dec - _model_decrease(JtJ, Jtr, step)) <= GRAD_CHECK_FIT * dec
        if done:
            status = STATUS_CONVERGED
            break
    # the reported cost, colour and diagnostics: the float64 sums over the float32 rows at
    # theta (cost to ~1e-6 relative; a float64 evaluation here would cost a model pass for
    # digits nothing reads), the cost corrected by the polish steps' changes where any was taken
    _write_result(fits, texel, rho[cur], cost + offset, it, status)
    _diagnostics(ys, ws, fw, grows[cur], rho[cur], fits.diag[texel])
    return took


@njit(cache=True, fastmath=geo.FASTMATH, error_model="numpy")
def _diagnostics(ys, ws, fw, rows, rho, diag_out):
    """diag_out = (sum (R - y)^2, sum y^2) over usable observations (w > 0)."""
    rA, rS = rows[geo.RW_A], rows[geo.RW_S]
    sse = 0.0
    sso = 0.0
    for c in range(3):
        rd = rho[c]
        rs = rho[3 + c]
        yc = ys[c]
        wc = ws[c]
        for i in range(rA.shape[0]):
            f = np.float64(_fresnel_at(fw, i, 0.0))
            yi = np.float64(yc[i])
            r = rd * rA[i] + (rs + f * (1.0 - rs)) * rS[i] - yi
            u = 1.0 if wc[i] > 0.0 else 0.0
            sse += u * r * r
            sso += u * yi * yi
    diag_out[0] = sse
    diag_out[1] = sso


@njit(cache=True)
def light_rows(l, v, h, model_id, opt_f):
    """gs (9, L) and the per-light Fresnel weights fw (L,) for the fast path."""
    L = l.shape[0]
    gs = np.empty((9, L))
    for i in range(L):
        for j in range(3):
            gs[j, i] = l[i, j]
            gs[3 + j, i] = v[i, j]
            gs[6 + j, i] = h[i, j]
    fw = np.empty(L)
    if model_id == 0:
        paper.fresnel_row(l, h, opt_f, fw)
    else:
        beckmann.fresnel_row(l, h, opt_f, fw)
    return gs, fw


@njit(cache=True)
def light_zmin(gs):
    """The running minimum of the lights' z in gs (9, L): with it the mixed path's rows skip
    the Smith term on the leading lights where it is 1 (beckmann._fixed_view_grad_loop; a fit
    orders its lights by falling z, fitlights.fit_order)."""
    zmin = np.empty(gs.shape[1])
    m = np.inf
    for i in range(gs.shape[1]):
        m = min(m, gs[2, i])
        zmin[i] = m
    return zmin


def lm_tile(obs, lights, config, max_iter, active, fits, mixed=True, range_ok=None, theta_alt=None, took=None):
    """Fit all texels p with active[p] of a tile: obs (bundles.Observations) y, w
    (P, 3, L) float32, planar (as core's tile preparation writes them; lm_tile_reference
    takes (P, L, 3)); lights (bundles.Lights), config (bundles.ModelConfig); fits
    (bundles.TexelFits) in: theta (P, 5) the starts, out: every member (see lm_texel).
    Blocks of N_BLOCK texels per parallel work item (prange), each with its own scratch.
    mixed: beckmann with Smith G on and a fixed camera runs lm_texel_mixed (float32 rows and
    normal equations, float64 colour sums and decisions); False, or any other configuration:
    lm_texel_soa (float64 throughout).
    range_ok (P,) bool, optional: texels whose weights and |w y| are known to be <= MIXED_W_MAX
    (the others, or all without it, are checked with one pass).
    theta_alt (P, 5), optional: second starts (rows of NaN: none; init's theta_alt): where a
    texel has one, the LM evaluates both starts and starts from the one of lower cost (float64
    sums over the path's rows: float32 rows on the mixed path); took (P,) bool out, optional:
    which texels did (theta holds the final point either way).

    One compiled form serves every call (`_lm_tile`): the optional arguments take their
    neutral values here (range_ok all False: every texel checked; theta_alt rows of NaN;
    took a scratch array) and the lights the read-only float64 form the fit's own have
    (bundles.kernel_lights). numba compiles a function anew for each combination of argument
    types, read-only-ness and None included: the LM's seven forms cost ~150 s of compile."""
    P = obs.y.shape[0]
    _lm_tile(obs, kernel_lights(lights), config, int(max_iter), active, fits, bool(mixed),
             np.zeros(P, np.bool_) if range_ok is None else range_ok,
             np.full((P, N_GEOM), np.nan) if theta_alt is None else theta_alt,
             np.empty(P, np.bool_) if took is None else took)


@njit(parallel=True, cache=True, fastmath=geo.FASTMATH)
def _lm_tile(obs, lights, config, max_iter, active, fits, mixed, range_ok, alts, took):
    """lm_tile with every argument given (its docstring)."""
    y, w = obs
    P = y.shape[0]
    L = y.shape[2]
    gs, fw = light_rows(lights.l, lights.v, lights.h, config.model_id, config.fresnel)
    use_mixed = mixed and config.model_id == 1 and config.shadowing > 0.0 and config.const_view and L > 0
    light_soa = LightRows(gs, gs.astype(np.float32), light_zmin(gs))
    fw32 = fw.astype(np.float32)
    # Fresnel off (every weight 0, the default): the mixed path's sums compiled without it
    # (fw None: `_fresnel_at` returns 0, its `fw is None` branch pruned at compile time)
    no_fresnel = not np.any(fw != 0.0)
    nb = (P + N_BLOCK - 1) // N_BLOCK
    for b in prange(nb):
        # float64 rows for the float64 path, float32 ones for the mixed path (allocated on first use)
        scratch = np.empty((0, L))
        scratch32 = np.empty((SCRATCH32_ROWS if use_mixed else 0, L), np.float32)
        for p in range(b * N_BLOCK, min(P, (b + 1) * N_BLOCK)):
            took[p] = False
            if not active[p]:
                continue
            ys = y[p]
            ws = w[p]
            # weights beyond the float32 sums' range (a variance near zero without an error
            # floor, or non-finite): the float64 path; range_ok[p] True: known to be within
            # (core.fit_tile's bound from the error floor), no pass over the texel
            ok = use_mixed
            if ok and not range_ok[p]:
                ok = _weight_range(ys, ws) <= MIXED_W_MAX
            if ok:
                if no_fresnel:
                    tk = lm_texel_mixed(ys, ws, light_soa, None, None, max_iter, fits, p, scratch32, alts[p])
                else:
                    tk = lm_texel_mixed(ys, ws, light_soa, fw, fw32, max_iter, fits, p, scratch32, alts[p])
            else:
                if scratch.shape[0] == 0:
                    scratch = np.empty((SCRATCH_ROWS, L))
                tk = lm_texel_soa(ys, ws, light_soa, fw, config, max_iter, fits, p, scratch, alts[p])
            took[p] = tk


@njit(cache=True, fastmath=geo.FASTMATH)
def full_model_jacobian(lights, config, q, R, J):
    """R (L, 3) and its Jacobian J (L, 3, 11) under lights (bundles.Lights), config
    (bundles.ModelConfig), in all 11 parameters
    q = (a, b, psi, log sx, log sy, rho_d RGB, rho_s RGB): the un-projected problem, for
    general-purpose solvers (the scipy baseline of bench/bench_fit.py) and tests. Evaluated
    with the fast path's SoA rows (R = rho_d A + e S, e = rho_s (1 - w) + w)."""
    L = lights.l.shape[0]
    gs, fw = light_rows(lights.l, lights.v, lights.h, config.model_id, config.fresnel)
    rows = np.empty((geo.ROWS_GRAD, L))
    _rows_at(config, gs, q[:5], np.empty((12, 3)), np.empty(6), rows, True)
    for i in range(L):
        A = rows[geo.RW_A, i]
        S = rows[geo.RW_S, i]
        f = fw[i]
        for c in range(3):
            rd = q[5 + c]
            e = q[8 + c] + f * (1.0 - q[8 + c])
            R[i, c] = rd * A + e * S
            for k in range(11):
                J[i, c, k] = 0.0
            J[i, c, 0] = rd * rows[geo.RW_DA, i] + e * rows[geo.RW_DS, i]
            J[i, c, 1] = rd * rows[geo.RW_DA + 1, i] + e * rows[geo.RW_DS + 1, i]
            for k in range(2, N_GEOM):
                J[i, c, k] = e * rows[geo.RW_DS + k, i]
            J[i, c, 5 + c] = A
            J[i, c, 8 + c] = S - f * S


@njit(cache=True, fastmath=geo.FASTMATH)
def model_values(lights, config, q, R):
    """R (L, 3) of full_model_jacobian without the Jacobian (a residual function's cost)."""
    L = lights.l.shape[0]
    gs, fw = light_rows(lights.l, lights.v, lights.h, config.model_id, config.fresnel)
    rows = np.empty((geo.ROWS_VALUE, L))
    _rows_at(config, gs, q[:5], np.empty((12, 3)), np.empty(6), rows, False)
    for i in range(L):
        A = rows[geo.RW_A, i]
        S = rows[geo.RW_S, i]
        f = fw[i]
        for c in range(3):
            R[i, c] = q[5 + c] * A + (q[8 + c] + f * (1.0 - q[8 + c])) * S
