"""Shared texel geometry for the reflectance models: tangent frame, half vector, local coords.

The tangent frame (docs/models.md, "Tangent frame"), which the GLSL shader reproduces:

    T0 = (cos psi, sin psi, 0)                 # the thread direction in the sample plane
    T  = normalize(T0 - (T0 . N) N)            # Gram-Schmidt of T0 against the normal N
    B  = N x T                                 # right-handed (T, B, N)

N is the micro-facet (mean) normal of the texel, unit, z > 0 in the sample frame. Because
T0 lies in the sample plane and N.z > 0, T0 is never parallel to N and T is always
defined. The half vector is h = normalize(l + v) (docs/conventions.md); its local
coordinates are (h.T, h.B, h.N) and theta_h, phi_h are its angles in that frame.

Fit parameterisation of the geometry (takigi.fit): N = normalize(a, b, 1), so (a, b) =
(N.x / N.z, N.y / N.z) are the normal's slopes and keep N.z > 0 without bounds; psi free
(period pi); sigma = exp(log sigma). `frame_grad` returns the frame and its derivatives
with respect to (a, b, psi), for the analytic Jacobians of the models' kernels.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, types
from numba.extending import intrinsic, overload

from takigi.frames import normalize

# Rows of the packed frame array `fr` (shape (12, 3)) used by the numba kernels.
ROW_N, ROW_T, ROW_B = 0, 1, 2
ROW_DN, ROW_DT, ROW_DB = 3, 6, 9   # each followed by d/da, d/db, d/dpsi
# LLVM fast-math flags of all kernels: contraction, reassociation, reciprocal and
# approximate functions; NOT nnan/ninf (the kernels compare against 0 and inf weights).
FASTMATH = {"contract", "reassoc", "arcp", "afn", "nsz"}
# Specular terms are skipped where the lobe exponent E > E_SKIP: exp(-40) = 4e-18 of the
# lobe's peak, below float64 resolution of any observation that also has a diffuse part.
E_SKIP = 40.0


def tangent_frame(normal, psi):
    """(T, B) of the lobe frame, each (..., 3), from unit normals (..., 3) and psi (...) radians."""
    n = normalize(normal)
    psi = np.asarray(psi, dtype=np.float64)
    t0 = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=-1)
    t0, n = np.broadcast_arrays(t0, n)
    t = t0 - np.sum(t0 * n, axis=-1, keepdims=True) * n
    t = normalize(t)
    b = np.cross(n, t)
    return t, b


def half_vector(light, view):
    """h = normalize(l + v), (..., 3)."""
    return normalize(np.asarray(light, dtype=np.float64) + np.asarray(view, dtype=np.float64))


def dot3(u, v):
    """u . v over the last axis (length 3) of broadcast arrays, component by component: the
    same bits as np.sum(u * v, axis=-1) (left-to-right sum) in ~1/8 of its time, since
    numpy's reduction over a length-3 axis is slow and the product array is never formed."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def local(w, t, b, n):
    """Coordinates (x, y, z) of directions w in the frame (t, b, n); three arrays (...)."""
    return dot3(w, t), dot3(w, b), dot3(w, n)


def normal_from_slopes(a, b):
    """N = normalize(a, b, 1): the fit's normal parameterisation."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return normalize(np.stack([a, b, np.ones_like(a)], axis=-1))


def slopes_from_normal(n):
    n = np.asarray(n, dtype=np.float64)
    return n[..., 0] / n[..., 2], n[..., 1] / n[..., 2]


@njit(cache=True, fastmath=FASTMATH)
def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@njit(cache=True, fastmath=FASTMATH)
def frame_grad(a, b, psi, fr):
    """Fill fr (12, 3): N, T, B and d/da, d/db, d/dpsi of N, T, B (see module docstring)."""
    inv = 1.0 / np.sqrt(1.0 + a * a + b * b)
    N0, N1, N2 = a * inv, b * inv, inv
    fr[0, 0], fr[0, 1], fr[0, 2] = N0, N1, N2
    # dN/du = (I - N N^T) / |u| with u = (a, b, 1)
    for k in range(2):
        for j in range(3):
            e = 1.0 if j == k else 0.0
            fr[ROW_DN + k, j] = (e - fr[0, j] * fr[0, k]) * inv
    fr[ROW_DN + 2, 0] = 0.0
    fr[ROW_DN + 2, 1] = 0.0
    fr[ROW_DN + 2, 2] = 0.0
    c, s = np.cos(psi), np.sin(psi)
    t00, t01 = c, s                      # T0 = (c, s, 0)
    tn = t00 * N0 + t01 * N1             # T0 . N
    tx, ty, tz = t00 - tn * N0, t01 - tn * N1, -tn * N2
    tl = np.sqrt(tx * tx + ty * ty + tz * tz)
    fr[1, 0], fr[1, 1], fr[1, 2] = tx / tl, ty / tl, tz / tl
    dt = np.empty(3)
    for k in range(3):
        if k < 2:
            d0x, d0y = 0.0, 0.0
        else:
            d0x, d0y = -s, c
        dNk0, dNk1, dNk2 = fr[ROW_DN + k, 0], fr[ROW_DN + k, 1], fr[ROW_DN + k, 2]
        dtn = d0x * N0 + d0y * N1 + t00 * dNk0 + t01 * dNk1
        dt[0] = d0x - dtn * N0 - tn * dNk0
        dt[1] = d0y - dtn * N1 - tn * dNk1
        dt[2] = -dtn * N2 - tn * dNk2
        proj = fr[1, 0] * dt[0] + fr[1, 1] * dt[1] + fr[1, 2] * dt[2]
        for j in range(3):
            fr[ROW_DT + k, j] = (dt[j] - fr[1, j] * proj) / tl
    # B = N x T
    fr[2, 0] = N1 * fr[1, 2] - N2 * fr[1, 1]
    fr[2, 1] = N2 * fr[1, 0] - N0 * fr[1, 2]
    fr[2, 2] = N0 * fr[1, 1] - N1 * fr[1, 0]
    for k in range(3):
        dn = fr[ROW_DN + k]
        dtk = fr[ROW_DT + k]
        T = fr[1]
        fr[ROW_DB + k, 0] = (dn[1] * T[2] - dn[2] * T[1]) + (N1 * dtk[2] - N2 * dtk[1])
        fr[ROW_DB + k, 1] = (dn[2] * T[0] - dn[0] * T[2]) + (N2 * dtk[0] - N0 * dtk[2])
        fr[ROW_DB + k, 2] = (dn[0] * T[1] - dn[1] * T[0]) + (N0 * dtk[1] - N1 * dtk[0])


# Packed local quantities `g` (shape (6, 4)) filled by `local_grad`: for each of
# hx = h.T, hy = h.B, hz = h.N, ci = l.N, co = v.N, E (the lobe exponent) the value in
# column 0 and d/da, d/db, d/dpsi in columns 1..3; E's d/dlog(sigma_x), d/dlog(sigma_y)
# are returned separately (they are the only sigma dependence of the geometry).
G_HX, G_HY, G_HZ, G_CI, G_CO, G_E = 0, 1, 2, 3, 4, 5


@njit(cache=True, fastmath=FASTMATH)
def local_grad(l, v, h, fr, sx, sy, g):
    """Local coordinates of h, l, v in the lobe frame and the lobe exponent

        E = (hx^2 / sigma_x^2 + hy^2 / sigma_y^2) / hz^2 = tan^2(theta_h) (cos^2 phi_h / sigma_x^2
                                                          + sin^2 phi_h / sigma_y^2),

    with their derivatives (see G_* above). Returns (dE/dlog sigma_x, dE/dlog sigma_y).
    Only valid where hz > 0 (callers check)."""
    for k in range(4):
        if k == 0:
            rT, rB, rN = ROW_T, ROW_B, ROW_N
        else:
            rT, rB, rN = ROW_DT + k - 1, ROW_DB + k - 1, ROW_DN + k - 1
        g[G_HX, k] = h[0] * fr[rT, 0] + h[1] * fr[rT, 1] + h[2] * fr[rT, 2]
        g[G_HY, k] = h[0] * fr[rB, 0] + h[1] * fr[rB, 1] + h[2] * fr[rB, 2]
        g[G_HZ, k] = h[0] * fr[rN, 0] + h[1] * fr[rN, 1] + h[2] * fr[rN, 2]
        g[G_CI, k] = l[0] * fr[rN, 0] + l[1] * fr[rN, 1] + l[2] * fr[rN, 2]
        g[G_CO, k] = v[0] * fr[rN, 0] + v[1] * fr[rN, 1] + v[2] * fr[rN, 2]
    hx, hy, hz = g[G_HX, 0], g[G_HY, 0], g[G_HZ, 0]
    if hz <= 0.0:
        for k in range(4):
            g[G_E, k] = 0.0
        return 0.0, 0.0
    ix2 = 1.0 / (sx * sx)
    iy2 = 1.0 / (sy * sy)
    ihz2 = 1.0 / (hz * hz)
    E = (hx * hx * ix2 + hy * hy * iy2) * ihz2
    g[G_E, 0] = E
    for k in range(1, 4):
        g[G_E, k] = (2.0 * hx * g[G_HX, k] * ix2 + 2.0 * hy * g[G_HY, k] * iy2) * ihz2 \
            - 2.0 * E * g[G_HZ, k] / hz
    return -2.0 * hx * hx * ix2 * ihz2, -2.0 * hy * hy * iy2 * ihz2


# --- vectorisable pieces for the fit's structure-of-arrays kernels -----------------------
# Rows of the light-geometry array `gs` (9, L) the SoA kernels read: l, v, h (x, y, z each).
GS_L, GS_V, GS_H = 0, 3, 6
# Rows of the SoA basis `rows` (ROWS_GRAD, L) written by the models' `spec_rows`:
# A (diffuse basis, = l.N where lit), S (the specular term without Fresnel), dA/da, dA/db
# (A does not depend on psi or sigma), dS/d(a, b, psi, log sigma_x, log sigma_y).
RW_A, RW_S, RW_DA, RW_DS = 0, 1, 2, 4
ROWS_VALUE, ROWS_GRAD = 2, 9
_LN2_HI = 0.693147180369123816490          # Cody-Waite split of ln 2 (fdlibm)
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700
EXP_NEG_MAX = 43.0                         # exp_neg clamps its argument here (2^-62 ~ 2e-19)


def light_soa(ld, vd, hd):
    """The (9, L) float64 light-geometry array `gs` (rows l, v, h) of the SoA kernels."""
    return np.ascontiguousarray(np.concatenate([np.asarray(ld, np.float64).T, np.asarray(vd, np.float64).T,
                                                np.asarray(hd, np.float64).T]))


@intrinsic
def _f64_from_bits(typingctx, bits):
    """Reinterpret an int64 as the float64 with the same bits (an LLVM bitcast, vectorisable)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())
    return sig, codegen


# exp on [-ln2/2, ln2/2]: the degree-10 Chebyshev interpolant (near-minimax; max relative
# error 1.1e-15 there), converted to monomial coefficients for Horner's rule.
_EXP_C = tuple(float(c) for c in np.polynomial.chebyshev.cheb2poly(
    np.polynomial.chebyshev.chebinterpolate(lambda t: np.exp(t * 0.5 * np.log(2.0)), 10))
    / (0.5 * np.log(2.0)) ** np.arange(11))
_E0, _E1, _E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10 = _EXP_C


@njit(cache=True, fastmath=FASTMATH, inline="always", error_model="numpy")
def exp_neg(E):
    """exp(-E) for 0 <= E <= EXP_NEG_MAX (clamped outside), written so that a loop calling it
    vectorises (np.exp does not: numba has no vector math library here).

    Range reduction E = n ln2 + r, |r| <= ln2 / 2 (Cody-Waite two-part ln 2, as fdlibm),
    exp(-r) by the degree-10 Chebyshev interpolant above, and 2^-n (0 <= n <= 62) built
    from its exponent bits. Relative error < 2e-15 (tests compare with np.exp)."""
    x = min(max(E, 0.0), EXP_NEG_MAX)
    n = np.floor(x * _INV_LN2 + 0.5)
    t = n * _LN2_HI - x + n * _LN2_LO          # = -r
    p = _E0 + t * (_E1 + t * (_E2 + t * (_E3 + t * (_E4 + t * (_E5 + t * (_E6 + t * (
        _E7 + t * (_E8 + t * (_E9 + t * _E10)))))))))
    return p * _f64_from_bits((np.int64(1023) - np.int64(n)) << 52)


@intrinsic
def _f32_from_bits(typingctx, bits):
    """Reinterpret an int32 as the float32 with the same bits (an LLVM bitcast, vectorisable)."""
    sig = types.float32(types.int32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.FloatType())
    return sig, codegen


# float32 exp for the fit's mixed-precision LM (takigi.fit.kernel, docs/fit.md "Mixed
# precision"): the same range reduction in float32 with the float32 Cody-Waite split of ln 2
# (cephes expf: the high part 0.693359375 has 9 significant bits, so n ln2_hi is exact),
# and the degree-6 Chebyshev interpolant (max relative error 1.5e-9 on [-ln2/2, ln2/2],
# below float32's 6e-8).
_LN2_HI_F32 = np.float32(0.693359375)
_LN2_LO_F32 = np.float32(-2.12194440e-4)
_INV_LN2_F32 = np.float32(1.44269504088896341)
_EXP_NEG_MAX_F32 = np.float32(EXP_NEG_MAX)
_F32_ZERO = np.float32(0.0)
_F32_HALF = np.float32(0.5)
_EXP_C32 = tuple(np.float32(c) for c in np.polynomial.chebyshev.cheb2poly(
    np.polynomial.chebyshev.chebinterpolate(lambda t: np.exp(t * 0.5 * np.log(2.0)), 6))
    / (0.5 * np.log(2.0)) ** np.arange(7))
_F0, _F1, _F2, _F3, _F4, _F5, _F6 = _EXP_C32


@njit(cache=True, fastmath=FASTMATH, inline="always", error_model="numpy")
def exp_neg32(E):
    """exp(-E) in float32 for float32 0 <= E <= EXP_NEG_MAX (clamped outside): exp_neg's
    algorithm at float32 (8 lanes per AVX2 vector instead of 4). Relative error < 3e-7
    (tests compare with np.exp)."""
    x = min(max(E, _F32_ZERO), _EXP_NEG_MAX_F32)
    n = np.floor(x * _INV_LN2_F32 + _F32_HALF)
    t = (n * _LN2_HI_F32 - x) + n * _LN2_LO_F32          # = -r
    p = _F0 + t * (_F1 + t * (_F2 + t * (_F3 + t * (_F4 + t * (_F5 + t * _F6)))))
    return p * _f32_from_bits((np.int32(127) - np.int32(n)) << np.int32(23))


def exp_neg_t(E):
    """exp(-E) in E's precision: exp_neg for float64, exp_neg32 for float32 (for loops that
    are written once for both precisions, e.g. beckmann._fixed_view_grad_loop)."""
    return np.exp(-E)


@overload(exp_neg_t, inline="always", fastmath=FASTMATH)
def _exp_neg_t_impl(E):
    if isinstance(E, types.Float) and E.bitwidth == 32:
        return lambda E: exp_neg32(E)
    return lambda E: exp_neg(E)


@njit(cache=True, fastmath=FASTMATH)
def frame_tuple(fr):
    """The frame array fr (12, 3) as a flat tuple (36 scalars, row-major) so that the SoA
    loops keep it in registers (no loads that might alias the output arrays)."""
    return (fr[0, 0], fr[0, 1], fr[0, 2], fr[1, 0], fr[1, 1], fr[1, 2], fr[2, 0], fr[2, 1], fr[2, 2],
            fr[3, 0], fr[3, 1], fr[3, 2], fr[4, 0], fr[4, 1], fr[4, 2], fr[5, 0], fr[5, 1], fr[5, 2],
            fr[6, 0], fr[6, 1], fr[6, 2], fr[7, 0], fr[7, 1], fr[7, 2], fr[8, 0], fr[8, 1], fr[8, 2],
            fr[9, 0], fr[9, 1], fr[9, 2], fr[10, 0], fr[10, 1], fr[10, 2], fr[11, 0], fr[11, 1], fr[11, 2])
