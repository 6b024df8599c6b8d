"""`takigi scene build` with no arguments writes a complete default bundle (issue 6, "must show").

Every glTF is loaded with independent readers (trimesh, pygltflib); the BTF part is the
project's own pipeline, cached under $TAKIGI_CACHE (first build: minutes; then seconds).
"""

import json
import os
import shutil

import numpy as np
import pygltflib
import pytest
import trimesh
from PIL import Image

from scene_gltf_check import gltf_primitive_arrays, tangent_agreement
from takigi.cli import main
from takigi.errors import InputError
from takigi.scene.bundle import check_user_gltf, validate_bundle
from tests.conftest import default_bundle_of_the_cli, needs_default_materials

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
@needs_default_materials          # tests/conftest.py: its tests run last and wait for make test's build
def bundle(tmp_path_factory):
    """`takigi scene build` with no arguments, run once per test run (tests/conftest.py); the
    tests only read it."""
    return default_bundle_of_the_cli(tmp_path_factory)


def test_complete_and_valid(bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    assert doc["format"] == "takigi-bundle" and doc["version"] == 1
    for key in ("stage", "performer", "bonfires", "fabric", "materials", "lights", "environment", "cameras"):
        assert key in doc
    for rel in doc["files"]:
        assert (bundle / rel).is_file()
    assert {"geometry/stage.glb", "geometry/performer.glb", "geometry/bonfires.glb", "textures/fabric_mask.png",
            "materials/materials.json", "lights/static.json", "lights/fire.json"} <= set(doc["files"])
    # the score the music and the musicians follow: the default one, as the viewer's copy
    from takigi.music.default import default_score

    assert doc["score"] == {"path": "score.json", "source": "default"} and "score.json" in doc["files"]
    assert json.loads((bundle / "score.json").read_text()) == json.loads(json.dumps(default_score()))
    assert doc["musicians"]["score"] == "score.json"
    assert validate_bundle(bundle)["default_camera"] == "shiro_shoin"
    assert doc["provenance"]["btf"]["chain"]["kinran"]["path"].startswith("takigi.sim")
    assert not (bundle.parent / "bundle.partial").exists()
    from takigi.scene.bundle import PARTIAL_MARKER
    assert not (bundle / PARTIAL_MARKER).exists() and PARTIAL_MARKER not in doc["files"]   # the build's own mark, gone


def test_every_gltf_opens_with_independent_readers(bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    for key in ("stage", "performer", "bonfires"):
        path = bundle / doc[key]["gltf"]
        scene = trimesh.load(str(path), force="scene")
        assert len(scene.geometry) > 0
        g = pygltflib.GLTF2().load(str(path))
        assert g.asset.version == "2.0"


def _node_world(scene, name):
    parents = scene.graph.transforms.parents
    pts = []
    for node in scene.graph.nodes_geometry:
        cur, hit = node, node == name
        while not hit and cur in parents:
            cur = parents[cur]
            hit = cur == name
        if hit:
            xf, g = scene.graph[node]
            pts.append(trimesh.transform_points(scene.geometry[g].vertices, xf))
    return np.concatenate(pts)


def test_stage_parts_and_dimensions(bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    scene = trimesh.load(str(bundle / doc["stage"]["gltf"]), force="scene")
    for n in ("butai_floor", "pillar_shite", "pillar_metsuke", "pillar_waki", "pillar_fue", "roof", "atoza",
              "kagami_ita", "jiutai_za", "hashigakari", "pine_1", "pine_2", "pine_3", "kizahashi", "shirasu"):
        assert n in scene.graph.nodes, n
    c = {n: _node_world(scene, f"pillar_{n}") for n in ("metsuke", "waki", "shite")}
    c = {n: v[v[:, 1] > 0.5].mean(axis=0) for n, v in c.items()}
    assert c["waki"][0] - c["metsuke"][0] == pytest.approx(doc["stage"]["span_m"], abs=1e-3)
    assert c["metsuke"][2] - c["shite"][2] == pytest.approx(5.91, abs=1e-3)
    assert _node_world(scene, "butai_floor")[:, 1].max() == pytest.approx(doc["stage"]["floor_height_m"], abs=1e-3)


def test_garment_tangents_agree_with_uvs(bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    path = bundle / doc["performer"]["gltf"]
    for node in doc["performer"]["fabric_meshes"]:
        _, prims = gltf_primitive_arrays(path, node)
        for p in prims:
            cos, hand = tangent_agreement(p["POSITION"], p["NORMAL"], p["TEXCOORD_0"], p["TANGENT"], p["indices"])
            assert np.median(cos) > 0.99 and hand.mean() > 0.99
    g = pygltflib.GLTF2().load(str(path))
    assert [g.nodes[j].name for j in g.skins[0].joints] == doc["performer"]["skeleton"]["joints"]


def test_every_slot_the_mask_names_exists(bundle):
    from takigi.btf.materialset import read_material_set
    from takigi.btf.web import read_web

    doc = json.loads((bundle / "bundle.json").read_text())
    fab = doc["fabric"]
    index = np.asarray(Image.open(bundle / fab["mask"]["index"]))
    slots = {s["index"]: s for s in fab["slots"]}
    used = set(np.unique(index).tolist())
    assert used == set(slots)                         # the default design uses every slot
    entries = {e.name: e for e in read_material_set(bundle / fab["material_set"])}
    for i in used:
        name = slots[i]["material"]
        assert name in entries
        btf = read_web(bundle / "materials" / entries[name].btf)
        assert btf.lobes == 2 and len(btf.levels) > 2
        tile = entries[name].tile_size_m
        assert slots[i]["btf_uv_scale"][0] == pytest.approx(fab["layout_size_m"][0] / tile[0], rel=1e-3)
    rgb = np.asarray(Image.open(bundle / fab["mask"]["colors"]).convert("RGB"))
    for i, s in slots.items():
        assert np.all(rgb[index == i] == s["mask_color"])


def test_baskets_stand_at_the_lighting_fires(bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    fire = json.loads((bundle / doc["lights"]["fire"]["path"]).read_text())
    scene = trimesh.load(str(bundle / doc["bonfires"]["gltf"]), force="scene")
    assert len(doc["bonfires"]["fires"]) == len(fire["fires"]) == 6   # docs/lighting.md, "Where the fires stand"
    for entry in doc["bonfires"]["fires"]:
        f = fire["fires"][entry["fire_index"]]
        assert f["name"] == entry["name"]
        v = _node_world(scene, entry["node"] + "_basket")
        assert v[:, [0, 2]].mean(axis=0) == pytest.approx([f["position_m"][0], f["position_m"][2]], abs=0.02)
        assert 0.5 <= v[:, 1].max() <= 1.3 + 0.02
        assert f["position_m"][1] > v[:, 1].max() - 0.05       # the flame sits on the basket


def test_missing_or_corrupt_file_is_named(bundle, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(bundle, b)
    (b / "textures" / "pattern_color.png").unlink()
    with pytest.raises(InputError, match="pattern_color.png.*missing referenced file"):
        validate_bundle(b)
    shutil.copy2(bundle / "textures" / "pattern_color.png", b / "textures" / "pattern_color.png")
    data = (b / "geometry" / "stage.glb").read_bytes()
    (b / "geometry" / "stage.glb").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="stage.glb.*truncated"):
        validate_bundle(b)


def _strip(src, dst, node_name, attr):
    g = pygltflib.GLTF2().load(str(src))
    for node in g.nodes:
        if node.name == node_name:
            for prim in g.meshes[node.mesh].primitives:
                setattr(prim.attributes, attr, None)
    g.save_binary(str(dst))


def test_user_gltf_without_tangents_or_uvs(bundle, tmp_path):
    perf = tmp_path / "no_tangents.glb"
    _strip(bundle / "geometry" / "performer.glb", perf, "garment", "TANGENT")
    with pytest.raises(InputError, match=r"no_tangents.glb: mesh 'garment' primitive 0: no TANGENT"):
        check_user_gltf(perf, role="performer")
    stage = tmp_path / "no_uv_floor.glb"
    _strip(bundle / "geometry" / "stage.glb", stage, "butai_floor", "TEXCOORD_0")
    with pytest.raises(InputError, match="butai_floor.*no TEXCOORD_0"):
        check_user_gltf(stage, role="stage")


def test_cli_refuses_bad_mask_and_missing_stage(tmp_path, capsys):
    bad = tmp_path / "mask.png"
    Image.fromarray(np.zeros((100, 100, 3), np.uint8)).save(bad)
    assert main(["scene", "build", "-o", str(tmp_path / "x"), "--mask", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("takigi: error: ") and "mask.png" in err and "4:3" in err
    assert main(["scene", "build", "-o", str(tmp_path / "y"), "--stage", str(tmp_path / "none.glb")]) == 2
    assert "none.glb: no such file" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_every_part_replaceable_by_the_users_own(bundle, tmp_path):
    """User stage, performer, mask + pattern, panorama and material set, on a 5.4 m stage."""
    from takigi.lighting.panorama import write_exr
    from takigi.scene import fabric_mask as fm

    stage = tmp_path / "my_stage.glb"
    shutil.copy2(bundle / "geometry" / "stage.glb", stage)
    perf = tmp_path / "my_performer.glb"
    shutil.copy2(bundle / "geometry" / "performer.glb", perf)
    index, _ = fm.default_mask((640, 480))
    index[:, :100] = 3                                      # a user design: more satin
    mask = tmp_path / "my_mask.png"
    Image.fromarray(fm.index_to_colors(index)).save(mask)
    pattern = tmp_path / "my_pattern.png"
    Image.fromarray(np.full((480, 640, 3), 128, np.uint8)).save(pattern)
    pano = np.full((32, 64, 3), 0.2, np.float32)
    pano[4:7, 40:44] = 500.0                                # a sun
    pano_path = tmp_path / "sky.exr"
    write_exr(pano_path, pano)
    out = tmp_path / "user_bundle"
    rc = main(["scene", "build", "-q", "-o", str(out), "--stage-width", "5.4", "--stage", str(stage),
               "--performer", str(perf), "--mask", str(mask), "--pattern", str(pattern),
               "--panorama", str(pano_path), "--btf", str(bundle / "materials")])
    assert rc == 0
    doc = validate_bundle(out)
    for key in ("stage", "performer"):
        assert doc[key]["source"] == "user" and doc[key]["gltf"] == f"geometry/my_{key}.glb"
    assert doc["fabric"]["mask"]["width"] == 640 and doc["fabric"]["material_set_source"] == "user"
    assert np.array_equal(np.asarray(Image.open(out / doc["fabric"]["mask"]["index"])), index)
    assert doc["lights"]["static"]["format"] == "takigi.lightset"
    assert doc["environment"]["background"]["path"] == "environment/background.exr"
    # the bonfires follow the stage width (takigi.lighting.fire.default_bonfires(5.4))
    from takigi.lighting.fire import default_bonfires
    xs = sorted(abs(f["flame_center_m"][0]) for f in doc["bonfires"]["fires"])
    assert xs[-1] == pytest.approx(max(abs(f.position_m[0]) for f in default_bonfires(5.4)), abs=1e-4)


def test_material_set_missing_a_slot_material(bundle, tmp_path):
    from takigi.btf.materialset import read_material_set, write_material_set

    mats = tmp_path / "mats"
    shutil.copytree(bundle / "materials", mats)
    only = [e for e in read_material_set(mats / "materials.json") if e.name == "kinran"]
    write_material_set(only, mats / "materials.json")
    with pytest.raises(InputError, match="no material 'kikko'.*fabric slot 'kikko'"):
        from takigi.scene.bundle import BundleOptions, build_bundle

        build_bundle(tmp_path / "b", BundleOptions(btf=str(mats)))


def test_stage_width_out_of_range_names_the_option(tmp_path, capsys):
    assert main(["scene", "build", "-o", str(tmp_path / "b"), "--stage-width", "50"]) == 2
    assert "--stage-width" in capsys.readouterr().err


# ---------------------------------------------------------------------- the performance (issue 19)

def _animation(path):
    from takigi.scene.gltf import accessor_array

    g = pygltflib.GLTF2().load(str(path))
    anim = next(a for a in g.animations if a.name == "performance")
    out = {}
    for ch in anim.channels:
        smp = anim.samplers[ch.sampler]
        out[(g.nodes[ch.target.node].name, ch.target.path)] = (accessor_array(g, smp.input)[:, 0].astype(np.float64),
                                                               accessor_array(g, smp.output).astype(np.float64),
                                                               smp.interpolation)
    return out


def test_default_performance_is_a_long_travelling_animation(bundle):
    """The default bundle's performer carries the default kata as glTF animation
    `performance`: >= 30 s, >= 15 joints that really turn, the root travelling >= 2 m, and the
    keys are the kata clip's (takigi.motion.kata.default_kata on this stage) to float32."""
    from takigi.motion.kata import default_kata
    from takigi.scene.stage import StageParams

    doc = json.loads((bundle / "bundle.json").read_text())
    pe = doc["performance"]
    assert pe["source"] == "generated" and pe["animation"] == "performance" and pe["gltf"] == doc["performer"]["gltf"]
    assert pe["duration_s"] >= 30.0
    chans = _animation(bundle / pe["gltf"])
    assert {interp for _, _, interp in chans.values()} == {"LINEAR"}
    turning = []
    for (node, path), (t, v, _) in chans.items():
        assert t[0] == 0.0 and t[-1] == pytest.approx(pe["duration_s"], abs=1e-4)
        if path == "rotation":
            ang = 2 * np.degrees(np.arccos(np.clip(np.abs(v @ v[0]), 0, 1)))   # angle from the first key
            if ang.max() > 5.0:
                turning.append(node)
    assert len(turning) >= 15, turning
    t, root, _ = chans[("Hips", "translation")]
    assert np.sum(np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1)) >= 2.0
    assert np.ptp(root[:, 0]) + np.ptp(root[:, 2]) >= 2.0
    clip = default_kata(StageParams(span_m=doc["stage"]["span_m"]))
    assert np.allclose(root, clip.root_translation, atol=1e-5)
    q = chans[("RightForeArm", "rotation")][1]
    ref = clip.rotations[:, clip.index("RightForeArm")]
    assert np.allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-5)   # the same rotation (up to sign)
    assert "fan" in pe and pe["fan"]["parent"] == "RightHand"
    assert any(c["kind"] == "follow" for c in doc["cameras"])


def test_a_broken_animation_entry_is_named(bundle, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(bundle, b)
    doc = json.loads((b / "bundle.json").read_text())
    doc["performance"]["animation"] = "dance"
    (b / "bundle.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="performer.glb.*no animation named 'dance'"):
        validate_bundle(b)
    doc["performance"]["animation"] = "performance"
    doc["performance"]["duration_s"] = 10.0
    (b / "bundle.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="key times must increase from 0 to duration_s = 10.0"):
        validate_bundle(b)


def test_a_clip_off_the_skeleton_is_refused(tmp_path, capsys):
    from takigi.motion.clip import Clip
    from takigi.scene import skeleton as sk
    from takigi.scene.animation import check_clip

    names = list(sk.JOINT_NAMES)
    names[names.index("LeftForeArm")] = "LeftElbow"
    parents = [sk.JOINT_NAMES.index(sk.PARENTS[n]) if sk.PARENTS[n] else -1 for n in sk.JOINT_NAMES]
    offsets = np.array([sk.local_translation(n) for n in sk.JOINT_NAMES])
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (2, len(names), 1))
    clip = Clip(joints=names, parents=parents, offsets=offsets, rotations=rot,
                root_translation=np.tile(offsets[0], (2, 1)), times=[0.0, 0.1], source="x.clip.npz")
    with pytest.raises(InputError, match="x.clip.npz: joint.*LeftElbow are not on the performer's skeleton.*mapping"):
        check_clip(clip)
    longer = clip.replace(joints=sk.JOINT_NAMES, offsets=offsets * 1.1)
    with pytest.raises(InputError, match="bone offset differs from the performer's by"):
        check_clip(longer)
    perf = tmp_path / "p.glb"
    perf.write_bytes(b"")
    assert main(["scene", "build", "-o", str(tmp_path / "o"), "--performer", str(perf), "--motion", "m.bvh"]) == 2
    assert "--motion" in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_motion_file_replaces_the_kata(bundle, tmp_path, capsys):
    """`takigi scene build --motion FILE`: a clip on the bundle skeleton (the test walk) is
    played as it is; a file that is not a motion is refused naming it, nothing written."""
    from takigi.motion.clip import save_clip
    from tests.browser.walk_clip import walk_clip

    clip = walk_clip()
    path = save_clip(clip, tmp_path / "walk.clip.npz")
    out = tmp_path / "b"
    assert main(["scene", "build", "-q", "-o", str(out), "--motion", str(path), "--btf", str(bundle / "materials")]) == 0
    doc = validate_bundle(out)
    pe = doc["performance"]
    assert pe["source"] == "user" and pe["motion_file"] == "walk.clip.npz"
    assert pe["duration_s"] == pytest.approx(8.0) and pe["frames"] == 161
    t, root, _ = _animation(out / pe["gltf"])[("Hips", "translation")]
    assert np.allclose(root, clip.root_translation, atol=1e-6)
    bad = tmp_path / "notes.txt"
    bad.write_text("not a motion\n")
    assert main(["scene", "build", "-q", "-o", str(tmp_path / "c"), "--motion", str(bad),
                 "--btf", str(bundle / "materials")]) == 2
    assert "notes.txt" in capsys.readouterr().err and not (tmp_path / "c").exists()


def test_the_performance_is_made_for_the_bundles_stage():
    """--stage-width 5.4: the default kata walks that stage's boards, not the default's."""
    from takigi.motion.contact import measure
    from takigi.scene.bundle import BundleOptions, performance_clip
    from takigi.scene.stage import StageParams

    narrow = StageParams(span_m=5.4).validate()
    clip = performance_clip(BundleOptions(stage_width_m=5.4), narrow)
    assert measure(clip, narrow)["sole_points_off_boards"] == 0
    default = performance_clip(BundleOptions()).root_translation
    assert clip.root_translation.shape != default.shape or not np.allclose(clip.root_translation, default)


def test_scene_build_mapping_needs_a_motion_and_reaches_the_retargeting(tmp_path, monkeypatch, capsys):
    from takigi.cli import main
    from takigi.motion import performance as perf
    from takigi.scene.bundle import BundleOptions, performance_clip

    assert main(["scene", "build", "-o", str(tmp_path / "b"), "--mapping", "map.json", "-q"]) == 2
    assert "--mapping" in capsys.readouterr().err and not any(tmp_path.iterdir())
    seen = {}
    monkeypatch.setattr(perf, "performance", lambda path, *, mapping=None, params=None: seen.update(
        path=path, mapping=mapping) or "clip")
    assert performance_clip(BundleOptions(motion="take.bvh", mapping="map.json")) == "clip"
    assert seen == {"path": "take.bvh", "mapping": "map.json"}
