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

import numpy as np
from numba import njit, prange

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
def _basis(model_id, l, v, h, theta, opt_g, opt_f, const_view, fr, g, work, work3, basis):
    """Basis A, B, C and derivatives (L, 18) at geometry theta (the models' basis_grad_fast)."""
    geo.frame_grad(theta[0], theta[1], theta[2], fr)
    sx = np.exp(theta[3])
    sy = np.exp(theta[4])
    gv_pre = work[26:32]
    gv_pre[0] = -1.0
    if model_id == 1 and opt_g > 0.0 and const_view and l.shape[0] > 0:
        # fixed camera: G1(v) and its derivatives once per evaluation, into work[27:32]
        gv_pre[0] = beckmann.g1_dir(v[0, 0], v[0, 1], v[0, 2], fr, sx, sy, work, 27)
    if model_id == 0:
        paper.basis_lights(l, v, h, fr, sx, sy, opt_g, opt_f, E_SKIP_FIT, gv_pre, basis)
    else:
        beckmann.basis_lights(l, v, h, fr, sx, sy, opt_g, opt_f, E_SKIP_FIT, gv_pre, basis)


@njit(cache=True, fastmath=geo.FASTMATH)
def _solve_colour(y, w, basis, rho, gram, free):
    """Weighted NNLS for (rho_d,c, rho_s,c) per channel; returns the cost 1/2 sum w r^2.

    gram (3, 3): per channel (sum wAA, sum wAB, sum wBB); free (3, 2): 1 where the
    parameter is not at its bound 0 (for the Kaufman projection)."""
    total = 0.0
    for c in range(3):
        saa = 0.0
        sab = 0.0
        sbb = 0.0
        say = 0.0
        sby = 0.0
        syy = 0.0
        for i in range(y.shape[0]):
            wi = w[i, c]
            if wi > 0.0:
                A = basis[i, 0]
                B = basis[i, 1]
                r = y[i, c] - basis[i, 2]
                saa += wi * A * A
                sab += wi * A * B
                sbb += wi * B * B
                say += wi * A * r
                sby += wi * B * r
                syy += wi * r * r
        gram[c, 0] = saa
        gram[c, 1] = sab
        gram[c, 2] = sbb
        # candidates: both free, d only, s only, none; keep the best feasible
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
def lm_texel(y, w, l, v, h, theta, model_id, opt_g, opt_f, const_view, max_iter, rho_out, diag_out):
    """Fit one texel in place (theta (5,) in: initial, out: final); rho_out (6,) the colour,
    diag_out (2,) = (sum (R - y)^2, sum y^2) over usable observations. Returns (cost, iters, status)."""
    L = y.shape[0]
    basis = np.empty((2, L, 18))
    fr = np.empty((12, 3))
    g = np.empty((6, 4))
    work = np.empty(32)
    work3 = np.empty((2, 3, 4))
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
    _basis(model_id, l, v, h, theta, opt_g, opt_f, const_view, fr, g, work, work3, basis[cur])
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
        dmax = 0.0
        for k in range(N_GEOM):
            dmax = max(dmax, JtJ[k, k])
        if dmax <= 0.0:
            status = STATUS_NOSIGNAL
            break
        for k in range(N_GEOM):
            for m in range(N_GEOM):
                Aw[k, m] = JtJ[k, m]
            Aw[k, k] += lam * max(JtJ[k, k], 1e-12 * dmax)
            Jtr[k] = -Jtr[k]
        ok = _cholesky_solve(Aw, Jtr, step)
        for k in range(N_GEOM):
            Jtr[k] = -Jtr[k]
        if not ok:
            lam *= 10.0
            if lam > LAMBDA_MAX:
                status = STATUS_CONVERGED
                break
            continue
        snorm = 0.0
        for k in range(N_GEOM):
            trial[k] = theta[k] + step[k]
            snorm += step[k] * step[k]
        _clamp(trial)
        nxt = 1 - cur
        _basis(model_id, l, v, h, trial, opt_g, opt_f, const_view, fr, g, work, work3, basis[nxt])
        c_new = _solve_colour(y, w, basis[nxt], rho[nxt], gram[nxt], free[nxt])
        if c_new < cost:
            dec = cost - c_new
            cost = c_new
            for k in range(N_GEOM):
                theta[k] = trial[k]
            cur = nxt
            need_ne = True
            lam = max(lam * 0.3, 1e-9)
            if dec <= FTOL * cost or np.sqrt(snorm) <= XTOL:
                status = STATUS_CONVERGED
                break
        else:
            lam *= 10.0
            if lam > LAMBDA_MAX or np.sqrt(snorm) <= XTOL:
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
def lm_tile(y, w, l, v, h, theta, model_id, opt_g, opt_f, const_view, max_iter, active, rho, cost, iters, status,
            diag):
    """Fit all texels p with active[p] of a tile: y, w (P, L, 3); theta (P, 5) in/out;
    rho (P, 6) out; cost, iters, status (P,) out; diag (P, 2) out (see lm_texel).
    One texel per thread (prange)."""
    for p in prange(y.shape[0]):
        if not active[p]:
            continue
        c, it, st = lm_texel(y[p], w[p], l, v, h, theta[p], model_id, opt_g, opt_f, const_view, max_iter, rho[p],
                             diag[p])
        cost[p] = c
        iters[p] = it
        status[p] = st


@njit(parallel=True, cache=True, fastmath=geo.FASTMATH)
def model_tile(l, v, h, theta, rho, model_id, opt_g, opt_f, const_view, out):
    """Evaluate the model R (P, L, 3) for fitted texels (kernel form); used for residual maps."""
    for p in prange(theta.shape[0]):
        fr = np.empty((12, 3))
        g = np.empty((6, 4))
        work = np.empty(32)
        work3 = np.empty((2, 3, 4))
        basis = np.empty((l.shape[0], 18))
        _basis(model_id, l, v, h, theta[p], opt_g, opt_f, const_view, fr, g, work, work3, basis)
        for i in range(l.shape[0]):
            for c in range(3):
                out[p, i, c] = rho[p, c] * basis[i, 0] + rho[p, 3 + c] * basis[i, 1] + basis[i, 2]


@njit(cache=True, fastmath=geo.FASTMATH)
def full_model_jacobian(l, v, h, q, model_id, opt_g, opt_f, const_view, R, J):
    """R (L, 3) and its Jacobian J (L, 3, 11) in all 11 parameters
    q = (a, b, psi, log sx, log sy, rho_d RGB, rho_s RGB): the un-projected problem, for
    general-purpose solvers (the scipy baseline of bench/bench_fit.py) and tests."""
    fr = np.empty((12, 3))
    g = np.empty((6, 4))
    work = np.empty(32)
    work3 = np.empty((2, 3, 4))
    L = l.shape[0]
    basis = np.empty((L, 18))
    _basis(model_id, l, v, h, q[:5], opt_g, opt_f, const_view, fr, g, work, work3, basis)
    for i in range(L):
        b = basis[i]
        for c in range(3):
            rd = q[5 + c]
            rs = q[8 + c]
            R[i, c] = rd * b[0] + rs * b[1] + b[2]
            for k in range(11):
                J[i, c, k] = 0.0
            for k in range(N_GEOM):
                J[i, c, k] = rd * b[3 + k] + rs * b[8 + k] + b[13 + k]
            J[i, c, 5 + c] = b[0]
            J[i, c, 8 + c] = b[1]
