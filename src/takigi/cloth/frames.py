"""Normals and weft tangents of the deformed garment, for the BTF shader.

The anisotropic BTF's lobes follow the threads (docs/conventions.md), so the tangent
frame must follow the cloth as it folds: per triangle, dP/du and dP/dv solve
[P1 - P0, P2 - P0] = [dP/du, dP/dv] [[du1, du2], [dv1, dv2]] in the fabric coordinates
(u weft, v warp; Lengyel's tangent-space derivation, "Mathematics for 3D Game
Programming and Computer Graphics", 3rd ed., section 7.8.3); per vertex the
area-weighted sums of the face normals and of dP/du, the tangent made orthogonal to the
normal (Gram-Schmidt), and w = the handedness of (n, t, dP/dv) as glTF's TANGENT.w.

What the BTF shader uses on the live cloth is neither: it takes dP/du per fragment from
screen-space derivatives and makes it orthogonal to the interpolated normal
(`shader_tangents`, viewer/src/shaders/btf_frag.glsl). `seen_cosines` measures that tangent
against the triangle's dP/du (docs/cloth.md, "BTF frames").
"""

from __future__ import annotations

import numpy as np


def triangle_derivatives(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray):
    """Per triangle: dP/du (T, 3), dP/dv (T, 3), and the face normal times twice the area (T, 3)."""
    P = np.asarray(positions, np.float64)
    f = np.asarray(faces, np.int64)
    e1, e2 = P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]]
    d1, d2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    det = np.where(np.abs(det) < 1e-300, 1e-300, det)[:, None]
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) / det
    dpdv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) / det
    return dpdu, dpdv, np.cross(e1, e2)


def normals_and_tangents(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray):
    """Unit vertex normals (V, 3) and tangents (V, 4): xyz along the weft (dP/du), w = +-1."""
    P = np.asarray(positions, np.float64)
    f = np.asarray(faces, np.int64)
    dpdu, dpdv, fn = triangle_derivatives(P, f, uv)
    area = np.linalg.norm(fn, axis=1, keepdims=True)
    tu = dpdu / np.maximum(np.linalg.norm(dpdu, axis=1, keepdims=True), 1e-300) * area
    tv = dpdv / np.maximum(np.linalg.norm(dpdv, axis=1, keepdims=True), 1e-300) * area
    V = len(P)
    n = np.zeros((V, 3))
    t = np.zeros((V, 3))
    b = np.zeros((V, 3))
    for k in range(3):
        np.add.at(n, f[:, k], fn)
        np.add.at(t, f[:, k], tu)
        np.add.at(b, f[:, k], tv)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    t -= n * np.sum(n * t, axis=1, keepdims=True)
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    w = np.where(np.sum(np.cross(n, t) * b, axis=1) < 0.0, -1.0, 1.0)
    return n, np.concatenate([t, w[:, None]], axis=1)


def tangent_cosines(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Per triangle and corner (T, 3): the cosine between the vertex tangent and the
    triangle's own dP/du, both projected on the triangle's plane (what the shader sees
    when it interpolates the vertex tangent across the face)."""
    faces = np.asarray(faces)
    return corner_cosines(positions, faces, uv, np.asarray(tangents)[faces][..., :3])


def shader_tangents(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The weft tangent of viewer/src/shaders/btf_frag.glsl at each triangle corner (T, 3, 3):
    dP/du of the triangle, made orthogonal to the interpolated normal (`fragment_tangents`)."""
    return fragment_tangents(positions, faces, uv, normals)


def cotangent_tangents(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The tangent the BTF shader used before, per corner (T, 3, 3): Schueler's cotangent frame
    ("Followup: normal mapping without precomputed tangents", 2013), T = (dp2 x N) du1 +
    (N x dp1) du2, which solves T . dp = du with T orthogonal to N: the gradient of u, normal to
    the warp (dP/dv), not along the weft. They agree only where the threads cross at right
    angles; the cloth shears on the bias (shear compliance 0.5 m/N)."""
    P = np.asarray(positions, np.float64)
    f = np.asarray(faces, np.int64)
    e1, e2 = P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]]
    d1, d2 = uv[f[:, 1]] - uv[f[:, 0]], uv[f[:, 2]] - uv[f[:, 0]]
    out = np.empty((len(f), 3, 3))
    for k in range(3):
        n = np.asarray(normals, np.float64)[f[:, k]]
        t = np.cross(e2, n) * d1[:, :1] + np.cross(n, e1) * d2[:, :1]
        t *= np.where(np.sum(n * np.cross(e1, e2), axis=1) < 0.0, -1.0, 1.0)[:, None]
        out[:, k] = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    return out


def seen_cosines(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray, normals: np.ndarray,
                 corner_tangents: np.ndarray):
    """How far the tangent a shader uses is from the thread, per triangle corner (T, 3), as
    two cosines with the triangle's own dP/du:

    - in_frame: against dP/du projected on the shading tangent plane (orthogonal to the
      interpolated normal `normals` (V, 3) at the corner), the plane the tangent must lie in:
      the error of the tangent's direction about the normal, which sets where the BTF's
      anisotropic lobes point;
    - full: against dP/du itself; it adds the tilt of the shading normal out of the face
      along the weft (vertex normals are smoothed over the neighbouring faces), which no
      tangent orthogonal to that normal can remove.

    corner_tangents (T, 3, 3) as `shader_tangents` gives them."""
    f = np.asarray(faces, np.int64)
    dpdu, _, _ = triangle_derivatives(positions, f, uv)
    u = dpdu / np.maximum(np.linalg.norm(dpdu, axis=1, keepdims=True), 1e-300)
    in_frame = np.empty((len(f), 3))
    full = np.empty((len(f), 3))
    for k in range(3):
        n = np.asarray(normals, np.float64)[f[:, k]]
        t = np.asarray(corner_tangents)[:, k]
        t = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
        full[:, k] = np.sum(t * u, axis=1)
        up = u - n * np.sum(n * u, axis=1, keepdims=True)
        up /= np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-300)
        tp = t - n * np.sum(n * t, axis=1, keepdims=True)
        tp /= np.maximum(np.linalg.norm(tp, axis=1, keepdims=True), 1e-300)
        in_frame[:, k] = np.sum(tp * up, axis=1)
    return in_frame, full


def fragment_tangents(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The weft tangent a shader gets from screen-space derivatives, at each triangle corner
    (T, 3, 3): within a triangle the world position P and the fabric coordinates (u, v) are
    both linear, so dFdx/dFdy of P and of (u, v) give the triangle's own dP/du,

        dP/du = (dP/dx dv/dy - dP/dy dv/dx) / (du/dx dv/dy - du/dy dv/dx)

    (the derivative tangent frame of Schueler, "Normal mapping without precomputed
    tangents", ShaderX5 2006), which the shader then makes orthogonal to the interpolated
    vertex normal (Gram-Schmidt), as it does a TANGENT attribute. At the corners the
    interpolated normal is the vertex normal `normals` (V, 3); between them it is a blend
    of the three, so the corners bound the deviation from the triangle's own weft."""
    dpdu, _, _ = triangle_derivatives(positions, faces, uv)
    out = np.empty((len(faces), 3, 3))
    for k in range(3):
        n = np.asarray(normals, np.float64)[np.asarray(faces)[:, k]]
        t = dpdu - n * np.sum(n * dpdu, axis=1, keepdims=True)
        out[:, k] = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
    return out


def corner_cosines(positions: np.ndarray, faces: np.ndarray, uv: np.ndarray, corner_tangents: np.ndarray) -> np.ndarray:
    """As tangent_cosines, for tangents given per triangle corner (T, 3, 3)."""
    dpdu, _, fn = triangle_derivatives(positions, faces, uv)
    n = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    ref = dpdu - n * np.sum(n * dpdu, axis=1, keepdims=True)
    ref /= np.maximum(np.linalg.norm(ref, axis=1, keepdims=True), 1e-300)
    out = np.empty((len(faces), 3))
    for k in range(3):
        t = corner_tangents[:, k]
        t = t - n * np.sum(n * t, axis=1, keepdims=True)
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
        out[:, k] = np.sum(t * ref, axis=1)
    return out
