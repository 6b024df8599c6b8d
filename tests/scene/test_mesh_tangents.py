"""Tangent frames of generated meshes agree with their UV parametrisation."""

import numpy as np
import pytest

from scene_gltf_check import tangent_agreement
from takigi.scene.mesh import ellipsoid, surface, tube, vertex_normals, vertex_tangents


def _check(m, min_cos=0.98):
    m.finish()
    cos, hand = tangent_agreement(m.positions.astype(float), m.normals.astype(float), m.uvs.astype(float),
                                  m.tangents.astype(float), m.indices.astype(np.int64))
    assert np.median(cos) > min_cos
    assert hand.mean() > 0.98
    return cos


def test_curved_sheet_tangent_is_dpdu():
    u, v = np.meshgrid(np.linspace(0, 1, 30), np.linspace(0, 1, 20))
    pts = np.stack([np.cos(u * 2), v * 1.5, np.sin(u * 2) + 0.2 * v ** 2], -1)
    m = surface(pts, np.stack([u, v], -1))
    _check(m)


def test_mirrored_uv_gives_negative_handedness():
    u, v = np.meshgrid(np.linspace(0, 1, 5), np.linspace(0, 1, 5))
    pts = np.stack([u, np.zeros_like(u), -v], -1)
    a = surface(pts, np.stack([u, v], -1)).finish()
    b = surface(pts, np.stack([u, 1 - v], -1)).finish()
    assert np.all(a.tangents[:, 3] == -b.tangents[:, 3])
    # the tangent follows +u either way
    assert np.allclose(a.tangents[:, :3], [1, 0, 0], atol=1e-6)


def test_tube_and_ellipsoid_frames():
    _check(tube(np.array([[0, 0, 0], [0.1, 0.5, 0.0], [0.2, 1.0, 0.1]]), 0.1, n_around=16, caps=False))
    cos = _check(ellipsoid([0, 0, 0], [0.2, 0.3, 0.1], 32, 24), min_cos=0.97)
    assert np.percentile(cos, 5) > 0.8


def test_normals_point_outward_on_closed_tube():
    m = tube(np.array([[0, 0, 0], [0, 1, 0]]), 0.2, n_around=12, caps=True)
    n = vertex_normals(m.positions, m.indices)
    radial = m.positions.astype(float) * [1, 0, 1]
    side = np.linalg.norm(radial, axis=1) > 0.19
    d = np.sum(n[side] * radial[side], axis=1)
    assert np.all(d > -1e-6) and np.mean(d > 0.1) > 0.5   # wall vertices outward (cap rims are axial)
