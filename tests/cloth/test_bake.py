"""`takigi cloth bake`: the file's arrays, its determinism, the BTF frames of the
deformed cloth, and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from takigi.cli import main
from takigi.cloth import frames
from takigi.cloth.bake import ARRAYS, read_bake
from takigi.errors import InputError


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    d = tmp_path_factory.mktemp("bundle")
    (d / "bundle.json").write_text(json.dumps({"performer": {"source": "generated"}}))
    return d


@pytest.fixture(scope="module")
def baked(bundle, tmp_path_factory):
    out = tmp_path_factory.mktemp("bake")
    paths = [out / "a.npz", out / "b.npz"]
    for p in paths:
        assert main(["cloth", "bake", str(bundle), "-o", str(p), "--scripted", "--duration", "0.5",
                     "--settle", "0.2"]) == 0
    return paths


def test_bake_is_deterministic_and_complete(baked):
    a, b = (p.read_bytes() for p in baked)
    assert a == b
    arrays, meta = read_bake(baked[0])
    F = 16                                          # 0 .. 0.5 s at 30 frames a second
    V = arrays["fabric_uv_m"].shape[0]
    assert arrays["times"].shape == (F,) and np.allclose(np.diff(arrays["times"]), 1 / 30)
    assert arrays["positions"].shape == (F, V, 3) and arrays["positions"].dtype == np.float32
    assert arrays["faces"].shape[1] == 3 and arrays["faces"].max() == V - 1
    assert arrays["pinned"].dtype == bool and 50 < arrays["pinned"].sum() < V // 10
    assert arrays["capsules"].shape == (F, len(meta["capsules"]), 7)
    assert np.all(np.isfinite(arrays["positions"]))
    assert np.abs(np.diff(arrays["positions"], axis=0)).max() > 1e-3    # it moves
    assert set(ARRAYS) <= set(np.load(baked[0]).files)
    m = meta["measured"]
    assert m["capsule_depth_max_m"] <= 0.002 and m["pin_error_max_m"] <= 1e-4


def _rolled_sheet(R=0.05):
    """A 30 x 12 grid sheet rolled round a cylinder of radius R, u along the circumference:
    (R, u samples, U grid, positions, uv, faces)."""
    from takigi.scene.mesh import grid_indices
    u = np.linspace(0.0, 1.5 * np.pi * R, 30)
    v = np.linspace(0.0, 0.3, 12)
    U, Vv = np.meshgrid(u, v)
    P = np.stack([R * np.sin(U / R), Vv, R * np.cos(U / R)], -1).reshape(-1, 3)
    uv = np.stack([U, Vv], -1).reshape(-1, 2)
    return R, u, U, P, uv, grid_indices(len(u), len(v)).astype(np.int64)


def test_tangents_follow_the_weft_on_a_folded_sheet():
    """A sheet rolled round a cylinder (u along the circumference): the analytic weft
    direction is (cos(u/R), 0, -sin(u/R)); every corner's tangent within cos 0.99 of its
    triangle's dP/du, and the vertex tangents within 0.2 deg of the analytic ones."""
    R, u, U, P, uv, faces = _rolled_sheet()
    n, t = frames.normals_and_tangents(P, faces, uv)
    assert frames.tangent_cosines(P, faces, uv, t).min() > 0.99
    ref = np.stack([np.cos(U / R), np.zeros_like(U), -np.sin(U / R)], -1).reshape(-1, 3)
    half_segment = 0.5 * (u[1] - u[0]) / R
    assert np.min(np.sum(t[:, :3] * ref, axis=1)) >= np.cos(half_segment) - 1e-9
    assert np.abs(np.sum(n * ref, axis=1)).max() <= np.sin(half_segment) + 1e-12


def test_baked_tangents_are_the_deformed_meshs(baked):
    arrays, meta = read_bake(baked[0])
    uv = arrays["fabric_uv_m"].astype(np.float64)
    for f in (0, len(arrays["times"]) - 1):
        x = arrays["positions"][f].astype(np.float64)
        n, t = frames.normals_and_tangents(x, arrays["faces"], uv)
        assert np.abs(arrays["tangents"][f][:, :3] / 127.0 - t[:, :3]).max() < 0.02     # snorm8 of the same
        assert np.abs(arrays["normals"][f] / 127.0 - n).max() < 0.02
        assert set(np.unique(arrays["tangents"][f][:, 3])) <= {-127, 127}


def _last_frame(baked):
    """The bake's arrays, its fabric uv and its last frame's positions, in float64."""
    arrays, _ = read_bake(baked[0])
    return arrays, arrays["fabric_uv_m"].astype(np.float64), arrays["positions"][-1].astype(np.float64)


@pytest.mark.xfail(strict=True, reason="not met with vertex tangents (the bake's, the MeshPhysical baseline's): "
                                       "averaged over the faces round a vertex, 3-5 % of the kata's triangle corners see "
                                       "a weft tangent more than 8 deg off (docs/cloth.md, 'BTF frames')")
def test_every_baked_tangent_within_cos_0_99_of_its_triangles_weft(baked):
    arrays, uv, x = _last_frame(baked)
    cos = frames.tangent_cosines(x, arrays["faces"], uv, arrays["tangents"][-1] / 127.0)
    assert cos.min() > 0.99


def test_shader_tangents_of_the_baked_cloth_follow_its_triangles_weft(baked):
    """The BTF shader's tangent (frames.shader_tangents) on the simulated cloth: in the shading
    plane it is the triangle's own dP/du at every corner (tests/cloth/test_frames.py checks the
    rule against an independent dP/du)."""
    arrays, _ = read_bake(baked[0])
    uv = arrays["fabric_uv_m"].astype(np.float64)
    for f in (0, len(arrays["times"]) - 1):
        x = arrays["positions"][f].astype(np.float64)
        n, _ = frames.normals_and_tangents(x, arrays["faces"], uv)
        in_frame, _ = frames.seen_cosines(x, arrays["faces"], uv, n, frames.shader_tangents(x, arrays["faces"], uv, n))
        assert in_frame.min() > 0.99


@pytest.mark.xfail(strict=True, reason="issue 20's target read in full, not met: the smoothed vertex normals tilt "
                                       "out of the 3.75 cm faces (median 11 deg), and a tangent orthogonal to the "
                                       "shading normal tilts with it; ~44 % of the kata's corners are more than 8 deg "
                                       "off dP/du itself (docs/cloth.md, 'BTF frames')")
def test_shader_tangents_of_the_baked_cloth_within_cos_0_99_of_dpdu_itself(baked):
    arrays, uv, x = _last_frame(baked)
    n, _ = frames.normals_and_tangents(x, arrays["faces"], uv)
    _, full = frames.seen_cosines(x, arrays["faces"], uv, n, frames.shader_tangents(x, arrays["faces"], uv, n))
    assert full.min() > 0.99


def test_derivative_tangents_on_a_folded_sheet_are_the_analytic_weft():
    """An independent check of fragment_tangents: a sheet rolled round a cylinder with the
    exact normals, the corner tangents within the half-segment angle of the analytic weft."""
    R, u, U, P, uv, faces = _rolled_sheet()
    exact_n = np.stack([np.sin(U / R), np.zeros_like(U), np.cos(U / R)], -1).reshape(-1, 3)
    t = frames.fragment_tangents(P, faces, uv, exact_n)
    ref = np.stack([np.cos(U / R), np.zeros_like(U), -np.sin(U / R)], -1).reshape(-1, 3)
    half_segment = 0.5 * (u[1] - u[0]) / R
    for k in range(3):
        assert np.min(np.sum(t[:, k] * ref[faces[:, k]], axis=1)) >= np.cos(half_segment) - 1e-9
        assert np.abs(np.sum(t[:, k] * exact_n[faces[:, k]], axis=1)).max() < 1e-12   # orthogonal to n
    assert frames.corner_cosines(P, faces, uv, t).min() > 0.99


def test_bake_errors(bundle, tmp_path, capsys):
    assert main(["cloth", "bake", str(tmp_path), "-o", str(tmp_path / "x.npz"), "--scripted"]) == 2
    assert "no bundle.json" in capsys.readouterr().err
    assert main(["cloth", "bake", str(bundle), "-o", str(tmp_path / "x.npz"), "--scripted", "--fps", "25"]) == 2
    assert "whole number of simulation steps" in capsys.readouterr().err
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="cannot read as a cloth bake"):
        read_bake(tmp_path / "bad.npz")
