"""The weft tangent the BTF shader uses on the live cloth (takigi.cloth.frames.shader_tangents,
the rule of viewer/src/shaders/btf_frag.glsl) against dP/du of the deformed triangles, on a
sheared, folded sheet (docs/cloth.md, "BTF frames").

The reference dP/du is taken independently of frames.triangle_derivatives: every triangle
of a thread grid has one edge along the weft (dv = 0), and along it P changes by dP/du du,
so dP/du = (P_b - P_a) / (u_b - u_a) on that edge."""

from __future__ import annotations

import numpy as np
import pytest

from takigi.cloth import frames
from takigi.scene.mesh import grid_indices

R = 0.05            # m, the cylinder the sheet is rolled round (a forearm's size)


def _sheared_roll(shear_deg: float):
    """A 30 x 12 grid sheet: the weft (u) runs round a cylinder of radius R, the warp (v) is
    sheared by shear_deg off the cylinder's axis (s = u + v tan(shear) along the
    circumference). (positions, uv, faces)."""
    u = np.linspace(0.0, 1.5 * np.pi * R, 30)
    v = np.linspace(0.0, 0.3, 12)
    U, V = np.meshgrid(u, v)
    S = U + V * np.tan(np.radians(shear_deg))
    P = np.stack([R * np.sin(S / R), V, R * np.cos(S / R)], -1).reshape(-1, 3)
    uv = np.stack([U, V], -1).reshape(-1, 2)
    return P, uv, grid_indices(len(u), len(v)).astype(np.int64)


def _weft_edge_dpdu(P, uv, faces):
    """dP/du per triangle from its weft edge (the edge with dv = 0), unit length."""
    out = np.full((len(faces), 3), np.nan)
    for k, tri in enumerate(faces):
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            if abs(uv[b, 1] - uv[a, 1]) < 1e-12:
                out[k] = (P[b] - P[a]) / (uv[b, 0] - uv[a, 0])
    assert np.all(np.isfinite(out))
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _cosines_against(ref, normals, faces, corner_tangents):
    """Per corner: (in the shading plane, full) cosines of the tangents with ref (T, 3)."""
    inf, full = np.empty((len(faces), 3)), np.empty((len(faces), 3))
    for k in range(3):
        n = normals[faces[:, k]]
        t = corner_tangents[:, k] / np.linalg.norm(corner_tangents[:, k], axis=1, keepdims=True)
        full[:, k] = np.sum(t * ref, axis=1)
        rp = ref - n * np.sum(n * ref, axis=1, keepdims=True)
        tp = t - n * np.sum(n * t, axis=1, keepdims=True)
        inf[:, k] = np.sum(tp * rp, axis=1) / np.linalg.norm(tp, axis=1) / np.linalg.norm(rp, axis=1)
    return inf, full


@pytest.mark.parametrize("shear_deg", [0.0, 25.0])
def test_shader_tangent_is_the_weft_of_its_triangle(shear_deg):
    """The shader's tangent, with the garment's own vertex normals, within cos 0.99 of the
    triangle's dP/du in the shading plane at every corner (to rounding), whatever the shear;
    seen_cosines agrees with the independent reference."""
    P, uv, faces = _sheared_roll(shear_deg)
    n, _ = frames.normals_and_tangents(P, faces, uv)
    ref = _weft_edge_dpdu(P, uv, faces)
    t = frames.shader_tangents(P, faces, uv, n)
    inf, full = _cosines_against(ref, n, faces, t)
    assert inf.min() > 1.0 - 1e-9
    assert np.abs(np.sum(t * n[faces], axis=2)).max() < 1e-12            # orthogonal to the normal
    got_inf, got_full = frames.seen_cosines(P, faces, uv, n, t)
    assert np.allclose(got_inf, inf, atol=1e-12) and np.allclose(got_full, full, atol=1e-12)
    # what is left of the full cosine is the normal's tilt out of the face along the weft
    tilt = np.stack([np.sum(n[faces[:, k]] * ref, axis=1) for k in range(3)], 1)
    assert np.allclose(full, np.sqrt(1.0 - tilt ** 2), atol=1e-12)


def test_cotangent_misses_the_weft_where_the_cloth_shears():
    """The frame the shader used before (Schueler's cotangent: the gradient of u, normal to the
    warp) is the weft only where the threads cross at right angles: on the 25 deg shear it is
    ~25 deg off at every corner (cos 0.907-0.910 on the chords), which the measurement sees."""
    for shear_deg in (0.0, 25.0):
        P, uv, faces = _sheared_roll(shear_deg)
        n, _ = frames.normals_and_tangents(P, faces, uv)
        ref = _weft_edge_dpdu(P, uv, faces)
        cot = frames.cotangent_tangents(P, faces, uv, n)
        inf, _ = _cosines_against(ref, n, faces, cot)
        if shear_deg == 0.0:
            assert inf.min() > 1.0 - 1e-9
        else:
            assert inf.max() < 0.92
        got, _ = frames.seen_cosines(P, faces, uv, n, cot)
        assert np.allclose(got, inf, atol=1e-12)
