"""The performer glTF: skin, garment UVs/tangents in the fabric layout, ko-omote proportions."""

import numpy as np
import pygltflib
import pytest

from scene_gltf_check import gltf_primitive_arrays, tangent_agreement
from takigi.scene import fabric_mask as fm
from takigi.scene import skeleton as sk
from takigi.scene.performer import LAYOUT_M, PANELS, build_performer


@pytest.fixture(scope="module")
def performer(tmp_path_factory):
    index, colour = fm.default_mask((640, 480))
    gb, info = build_performer(colour)
    path = tmp_path_factory.mktemp("perf") / "performer.glb"
    gb.write(path)
    return path, info, index


def test_skin_and_joint_names(performer):
    path, info, _ = performer
    g = pygltflib.GLTF2().load(str(path))
    assert len(g.skins) == 1
    joints = [g.nodes[j].name for j in g.skins[0].joints]
    assert joints == sk.JOINT_NAMES
    for name in ("Hips", "Spine", "Neck", "Head", "LeftArm", "RightForeArm", "LeftUpLeg", "RightFoot"):
        assert name in joints
    for mesh_node in ("body", "under_kimono", "garment", "wig", "mask"):
        node = next(n for n in g.nodes if n.name == mesh_node)
        assert node.skin == 0
        _, prims = gltf_primitive_arrays(path, mesh_node)
        for p in prims:
            w = p["WEIGHTS_0"]
            assert np.allclose(w.sum(axis=1), 1.0, atol=1e-5)
            assert p["JOINTS_0"].max() < len(joints)
    # mask and wig move rigidly with the head
    _, prims = gltf_primitive_arrays(path, "mask")
    head = sk.JOINT_NAMES.index("Head")
    assert np.all(prims[0]["JOINTS_0"][:, 0] == head) and np.allclose(prims[0]["WEIGHTS_0"][:, 0], 1.0)


def test_inverse_bind_matches_joint_positions(performer):
    path, _, _ = performer
    g = pygltflib.GLTF2().load(str(path))
    acc = g.accessors[g.skins[0].inverseBindMatrices]
    view = g.bufferViews[acc.bufferView]
    m = np.frombuffer(g.binary_blob(), np.float32, acc.count * 16, view.byteOffset or 0).reshape(-1, 4, 4)
    # column-major: translation in elements 12..14
    for i, name in enumerate(sk.JOINT_NAMES):
        assert np.allclose(m[i][3, :3], -sk.POSITIONS[name], atol=1e-6)


@pytest.mark.parametrize("node", ["garment", "under_kimono"])
def test_fabric_tangents_agree_with_uv_directions(performer, node):
    path, _, _ = performer
    _, prims = gltf_primitive_arrays(path, node)
    for p in prims:
        assert p["TANGENT"] is not None and p["TEXCOORD_0"] is not None
        cos, hand = tangent_agreement(p["POSITION"], p["NORMAL"], p["TEXCOORD_0"], p["TANGENT"], p["indices"])
        assert np.median(cos) > 0.99
        assert np.percentile(cos, 2) > 0.9
        assert hand.mean() > 0.99


def test_garment_weft_is_horizontal_on_body_panels(performer):
    """u = weft: across a body panel the weft runs sideways (x), the warp vertically."""
    path, _, _ = performer
    _, prims = gltf_primitive_arrays(path, "garment")
    p = prims[0]
    uv = p["TEXCOORD_0"] * LAYOUT_M
    u0, v0, w, h, _ = PANELS["body_left"]
    on_front = (uv[:, 0] < u0 + w) & (uv[:, 1] < 0.4)   # the front, near the hem
    t = p["TANGENT"][on_front, :3]
    assert np.mean(np.abs(t[:, 0])) > 0.9


def test_uvs_lie_in_their_panels_and_the_mask_assigns_them(performer):
    path, _, index = performer
    H, W = index.shape
    for node, kinds in (("garment", {0, 1, 2}), ("under_kimono", {3})):
        _, prims = gltf_primitive_arrays(path, node)
        uv = prims[0]["TEXCOORD_0"]
        assert uv.min() >= 0.0 and uv.max() <= 1.0
        uv = uv[prims[0]["indices"]].mean(axis=1)      # triangle centres: inside the panels
        i = np.clip((uv[:, 0] * W).astype(int), 0, W - 1)
        j = np.clip((uv[:, 1] * H).astype(int), 0, H - 1)
        assert set(np.unique(index[j, i])) <= kinds
    # every panel of the layout is used by one of the meshes
    _, g = gltf_primitive_arrays(path, "garment")
    uvm = g[0]["TEXCOORD_0"] * LAYOUT_M
    for name in ("body_left", "body_right", "sleeve_left", "sleeve_right"):
        u0, v0, w, h, _ = PANELS[name]
        inside = (uvm[:, 0] >= u0 - 1e-6) & (uvm[:, 0] <= u0 + w + 1e-6)
        assert inside.any(), name


def test_ko_omote_proportions_and_figure_height(performer):
    path, info, _ = performer
    w, h, d = info["mask_size_m"]
    assert (w, h, d) == pytest.approx((0.135, 0.21, 0.077), abs=1e-3)
    assert 1.55 < info["height_m"] < 1.8
    # kamae: the knees are bent forward of the hip-ankle line
    s = sk.POSITIONS
    assert s["LeftLeg"][2] > max(s["LeftUpLeg"][2], s["LeftFoot"][2]) + 0.03
    # arms in an oval: hands in front of the body, elbows out beyond the shoulders
    assert s["LeftHand"][2] > 0.15 and s["LeftForeArm"][0] > s["LeftArm"][0]
