"""`takigi export usd` (issue 25 item 2): the stage passes usdchecker's validators (usd-core's
UsdValidation, what `usdchecker` runs); read back with pxr it holds the glb's meshes
point for point, the performer's skeleton with the performance as time samples that equal
takigi.motion's clip and forward kinematics, the costume's UsdPreviewSurface and MaterialX
standard_surface bound to the fabric meshes, and one sphere light per fire; a damaged
bundle writes nothing."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib as g
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdLux, UsdShade, UsdSkel  # noqa: E402

from takigi.errors import InputError  # noqa: E402
from takigi.export.fallback import PbrMaps  # noqa: E402
from takigi.export.usd import TANGENT_W, check_usd, export_usd, texture_dir, usd_roughness  # noqa: E402
from takigi.motion import fk, quat  # noqa: E402
from takigi.scene.gltf import accessor_array  # noqa: E402
from tests.browser.fixture_bundle import build_fixture_bundle  # noqa: E402
from tests.browser.test_performance import _with_performance  # noqa: E402
from tests.browser.walk_clip import walk_clip  # noqa: E402
from tests.export.bpy_python import SKIP_REASON, bpy_python  # noqa: E402

MTLX_IDS = {"ND_standard_surface_surfaceshader", "ND_image_color3", "ND_image_float", "ND_image_vector3",
            "ND_normalmap_float", "ND_multiply_float", "ND_geompropvalue_float", "ND_modulo_float"}


@pytest.fixture(scope="module")
def clip():
    return walk_clip(duration_s=2.0)


@pytest.fixture(scope="module")
def bundle(tmp_path_factory, clip):
    return _with_performance(build_fixture_bundle(tmp_path_factory.mktemp("ux") / "bundle", swatch=16), clip)


@pytest.fixture(scope="module")
def exported(bundle, tmp_path_factory):
    out = tmp_path_factory.mktemp("uxo") / "scene.usda"
    export_usd(bundle, out)
    return out


@pytest.fixture(scope="module")
def stage(exported):
    return Usd.Stage.Open(str(exported))


def test_usdchecker_validators(exported, tmp_path, bundle):
    """usdchecker's default validator set: no error but the MaterialX node ids, which usd-core
    cannot resolve (its wheel has no MaterialX Sdr plugin); without the MaterialX network the
    same stage has no error and no warning at all."""
    issues = check_usd(exported)
    errors = [m for s, m in issues if s == "error"]
    assert all("MissingShaderIdInRegistry" in m and any(f"'{i}'" in m for i in MTLX_IDS) for m in errors), errors
    assert any("ND_standard_surface_surfaceshader" in m for m in errors)       # the check ran on them
    plain = export_usd(bundle, tmp_path / "plain.usdc", mtlx=False)
    assert check_usd(plain) == []


def test_stage_metadata_and_meshes(stage, bundle):
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/takigi"
    doc = json.loads((bundle / "bundle.json").read_text())
    assert stage.GetTimeCodesPerSecond() == doc["performance"]["frame_rate_hz"]
    meshes = [UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    for key in ("stage", "performer", "bonfires"):
        gl = g.GLTF2().load_binary(str(bundle / doc[key]["gltf"]))
        n_prims = sum(len(m.primitives) for n in gl.nodes if n.mesh is not None for m in [gl.meshes[n.mesh]])
        mine = [m for m in meshes if str(m.GetPath()).startswith(f"/takigi/{key}/")]
        assert len(mine) == n_prims, key
    # the stage's floor: points equal to the glb's, st = (u, 1 - v), its node transform
    gl = g.GLTF2().load_binary(str(bundle / doc["stage"]["gltf"]))
    node = next(n for n in gl.nodes if n.name == "shirasu")
    prim = gl.meshes[node.mesh].primitives[0]
    usd = UsdGeom.Mesh(stage.GetPrimAtPath("/takigi/stage/stage/shirasu"))
    assert np.array_equal(np.asarray(usd.GetPointsAttr().Get()), accessor_array(gl, prim.attributes.POSITION))
    uv = accessor_array(gl, prim.attributes.TEXCOORD_0)
    st = np.asarray(UsdGeom.PrimvarsAPI(usd).GetPrimvar("st").Get())
    assert np.allclose(st[:, 0], uv[:, 0]) and np.allclose(st[:, 1], 1 - uv[:, 1])
    idx = accessor_array(gl, prim.indices).reshape(-1)
    assert np.array_equal(np.asarray(usd.GetFaceVertexIndicesAttr().Get()), idx)
    # the performer's garment: skinned, points equal, 4 influences a vertex
    pg = g.GLTF2().load_binary(str(bundle / doc["performer"]["gltf"]))
    garment = next(m for m in pg.meshes if m.name == "garment").primitives[0]
    um = UsdGeom.Mesh(stage.GetPrimAtPath("/takigi/performer/performer/garment"))
    assert np.array_equal(np.asarray(um.GetPointsAttr().Get()), accessor_array(pg, garment.attributes.POSITION))
    b = UsdSkel.BindingAPI(um.GetPrim())
    assert b.GetJointIndicesPrimvar().GetElementSize() == 4
    w = np.asarray(b.GetJointWeightsPrimvar().Get()).reshape(-1, 4)
    assert np.allclose(w.sum(1), 1, atol=1e-6)
    # the tangent frame's handedness travels as a primvar (the costume's rotation reads it)
    tw = np.asarray(UsdGeom.PrimvarsAPI(um).GetPrimvar(TANGENT_W).Get())
    assert np.array_equal(tw, np.sign(accessor_array(pg, garment.attributes.TANGENT)[:, 3]))
    assert set(np.unique(tw)) == {-1.0, 1.0}


def test_skeleton_and_animation(stage, bundle, clip):
    doc = json.loads((bundle / "bundle.json").read_text())
    root = stage.GetPrimAtPath("/takigi/performer/performer")
    assert root.IsA(UsdSkel.Root)
    cache = UsdSkel.Cache()
    cache.Populate(UsdSkel.Root(root), Usd.TraverseInstanceProxies())
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/takigi/performer/performer/Skeleton"))
    sq = cache.GetSkelQuery(skel)
    joints = [str(j).split("/")[-1] for j in sq.GetJointOrder()]
    assert set(doc["performer"]["skeleton"]["joints"]) <= set(joints)
    assert {"fan", "fan_rib_0"} <= set(joints)                         # rigid parts follow their node
    # the bind transforms (inverse IBMs) equal the rest pose composed (bind pose = rest pose)
    rest_world = np.asarray(sq.ComputeJointSkelTransforms(Usd.TimeCode.Default(), atRest=True))
    bind = np.asarray(skel.GetBindTransformsAttr().Get())
    assert np.allclose(rest_world, bind, atol=1e-6)
    anim = sq.GetAnimQuery()
    fps = stage.GetTimeCodesPerSecond()
    times = anim.GetJointTransformTimeSamples()
    assert len(times) == clip.frame_count and times[-1] == pytest.approx(clip.duration * fps)
    assert times == [float(k) for k in range(clip.frame_count)]         # whole frames (float32 keys snapped)
    a = UsdSkel.Animation(anim.GetPrim())
    ajoints = [str(j).split("/")[-1] for j in a.GetJointsAttr().Get()]
    _, fk_rot = fk.forward_kinematics(clip)
    fk_pos, _ = fk.forward_kinematics(clip)
    for f in (0, 7, clip.frame_count - 1):
        tc = Usd.TimeCode(times[f])
        q = a.GetRotationsAttr().Get(tc)
        for jn in ("LeftUpLeg", "RightArm", "Head"):
            uq = q[ajoints.index(jn)]
            got = np.array([*uq.GetImaginary(), uq.GetReal()])
            want = clip.rotations[f, clip.joints.index(jn)]
            assert abs(abs(float(got @ want)) - 1) < 1e-6, (f, jn)
        # skel-space joint positions (UsdSkel's own FK) = takigi.motion.fk
        xf = np.asarray(sq.ComputeJointSkelTransforms(tc))
        for jn in ("LeftHand", "RightFoot", "Head"):
            pos = xf[joints.index(jn)][3, :3]
            assert np.allclose(pos, fk_pos[f, clip.joints.index(jn)], atol=1e-5), (f, jn)
    assert quat is not None and fk_rot.shape[0] == clip.frame_count


def test_costume_materials_and_binding(stage, bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    mat = UsdShade.Material(stage.GetPrimAtPath("/takigi/Looks/takigi_costume"))
    for name in doc["performer"]["fabric_meshes"]:
        prim = stage.GetPrimAtPath(f"/takigi/performer/performer/{name}")
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        assert bound.GetPath() == mat.GetPath()
    body = stage.GetPrimAtPath("/takigi/performer/performer/body")
    assert all(UsdShade.MaterialBindingAPI(p).ComputeBoundMaterial()[0].GetPath() != mat.GetPath()
               for p in Usd.PrimRange(body))
    ps = mat.ComputeSurfaceSource()[0]
    assert ps.GetIdAttr().Get() == "UsdPreviewSurface"
    assert ps.GetInput("useSpecularWorkflow").Get() == 1
    assert ps.GetInput("roughness").HasConnectedSource()
    mx = mat.ComputeSurfaceSource("mtlx")[0]
    assert mx.GetIdAttr().Get() == "ND_standard_surface_surfaceshader"
    for k in ("specular_anisotropy", "specular_rotation", "specular_roughness", "base_color", "normal"):
        assert mx.GetInput(k).HasConnectedSource(), k
    # textures lie beside the layer and are PNGs
    tex = mx.GetInput("base_color").GetConnectedSources()[0][0].source.GetInput("file").Get()
    p = Path(tex.resolvedPath)
    assert p.parent == texture_dir(Path(stage.GetRootLayer().realPath)) and p.read_bytes()[:4] == b"\x89PNG"


def test_standard_surface_roughness_inverts_materialx():
    """specular_roughness / anisotropy give back the fallback's alphas through MaterialX's
    mx_roughness_anisotropy; the rotation turns T onto the fallback direction with
    mx_rotate_vector3 (Rodrigues with cross(in, axis)) by 360 x rotation degrees."""
    rng = np.random.default_rng(3)
    n = 50
    p = PbrMaps(base_color=np.zeros((1, n, 3)), specular_color=np.zeros((1, n, 3)),
                roughness=rng.uniform(0.1, 0.9, (1, n)), anisotropy=rng.uniform(0, 0.9, (1, n)),
                direction=rng.uniform(0, np.pi, (1, n)), normal=np.tile([0, 0, 1.0], (1, n, 1)))
    r = usd_roughness(p)
    ab = p.roughness ** 2
    at = ab + (1 - ab) * p.anisotropy ** 2
    aspect = np.sqrt(1 - r["anisotropy"])
    assert np.allclose(r["roughness"] ** 2 / aspect, at) and np.allclose(r["roughness"] ** 2 * aspect, ab)
    ang = np.radians(360 * r["rotation"])[0]
    t, axis = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    rot = np.array([t * np.cos(a) + np.cross(t, axis) * np.sin(a) for a in ang])
    want = np.stack([np.cos(p.direction[0]), np.sin(p.direction[0]), 0 * ang], -1)
    assert np.allclose(np.abs(np.sum(rot * want, -1)), 1, atol=1e-9)      # the same axis (mod 180 deg)
    # a mirrored frame (w = -1, dP/dv = -N x T): the graph's (w x rotation) mod 0.5 gives the
    # direction cos T + sin dP/dv = cos T - sin (N x T)
    ang = np.radians(360 * np.mod(-r["rotation"], 0.5))[0]
    rot = np.array([t * np.cos(a) + np.cross(t, axis) * np.sin(a) for a in ang])
    want = np.stack([np.cos(p.direction[0]), -np.sin(p.direction[0]), 0 * ang], -1)
    assert np.allclose(np.abs(np.sum(rot * want, -1)), 1, atol=1e-9)


def test_lights(stage, bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    lights = [UsdLux.SphereLight(p) for p in stage.Traverse() if p.IsA(UsdLux.SphereLight)]
    assert len(lights) == len(doc["bonfires"]["fires"])
    fire = json.loads((bundle / doc["lights"]["fire"]["path"]).read_text())
    by = {f["name"]: f for f in fire["fires"]}
    for f in doc["bonfires"]["fires"]:
        li = UsdLux.SphereLight(stage.GetPrimAtPath(f"/takigi/fire_lights/light_{f['name']}"))
        pos = li.ComputeLocalToWorldTransform(Usd.TimeCode.Default()).ExtractTranslation()
        assert np.allclose(pos, f["flame_center_m"])
        r = li.GetRadiusAttr().Get()
        c = np.asarray(li.GetColorAttr().Get())
        # luminous intensity pi r^2 L = 683 x luminance(intensity_w_sr), as the glTF export's candela
        lum = 683 * np.asarray(by[f["name"]]["intensity_w_sr"]) @ [0.2126, 0.7152, 0.0722]
        assert np.pi * r * r * li.GetIntensityAttr().Get() * (c @ [0.2126, 0.7152, 0.0722]) == pytest.approx(lum, rel=1e-5)
        # the flicker: I(t) = mean x s(t), s by lights.md's binding, also between samples
        sig, rate, loop = np.asarray(by[f["name"]]["signal"]), fire["sample_rate_hz"], fire["loop_s"]
        fps = stage.GetTimeCodesPerSecond()
        for t in (0.0, 0.5 / rate + 1.0, 1.9):
            x = (t % loop) * rate
            i = int(np.floor(x))
            s = (1 - (x - i)) * sig[i % len(sig)] + (x - i) * sig[(i + 1) % len(sig)]
            got = li.GetIntensityAttr().Get(Usd.TimeCode(t * fps))
            assert got == pytest.approx(li.GetIntensityAttr().Get() * s, rel=1e-5), (f["name"], t)
        assert len(li.GetIntensityAttr().GetTimeSamples()) == int(round(2.0 * rate)) + 1


def test_usdz_and_cli(bundle, tmp_path):
    from takigi.cli import main
    out = tmp_path / "scene.usdz"
    assert main(["export", "usd", str(bundle), "-o", str(out)]) == 0
    assert out.read_bytes()[:2] == b"PK"
    # the package validators too (UsdzPackageValidator: alignment, no compression, file types)
    assert [m for s, m in check_usd(out) if s != "info" and "MissingShaderIdInRegistry" not in m] == []
    st = Usd.Stage.Open(str(out))
    assert st.GetPrimAtPath("/takigi/performer/performer/Skeleton").IsA(UsdSkel.Skeleton)
    files = [UsdShade.Shader(p).GetInput("file").Get() for p in st.Traverse()
             if p.IsA(UsdShade.Shader) and UsdShade.Shader(p).GetInput("file")]
    assert len(files) > 10 and all(f.resolvedPath.startswith(str(out) + "[") for f in files)   # inside the package
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.usdz"]      # nothing beside it


def test_foreign_texture_folder_is_kept(bundle, tmp_path):
    keep = tmp_path / "scene_textures" / "notes.txt"
    keep.parent.mkdir()
    keep.write_text("mine")
    with pytest.raises(InputError, match="texture folder"):
        export_usd(bundle, tmp_path / "scene.usda")
    assert keep.read_text() == "mine" and not (tmp_path / "scene.usda").exists()


@pytest.mark.parametrize("damage", ["missing_part", "truncated", "bad_slot", "bad_suffix"])
def test_damaged_bundle_writes_nothing(bundle, tmp_path, damage):
    root = tmp_path / "b"
    shutil.copytree(bundle, root)
    out = tmp_path / "o" / "scene.usda"
    if damage == "missing_part":
        (root / "geometry" / "bonfires.glb").unlink()
    elif damage == "truncated":
        p = root / "geometry" / "performer.glb"
        p.write_bytes(p.read_bytes()[:1000])
    elif damage == "bad_slot":
        doc = json.loads((root / "bundle.json").read_text())
        doc["fabric"]["slots"][0]["material"] = "no_such_weave"
        (root / "bundle.json").write_text(json.dumps(doc))
    else:
        out = tmp_path / "o" / "scene.fbx"
    with pytest.raises(InputError):
        export_usd(root, out)
    assert not out.exists() and not texture_dir(out).exists()
    assert not (tmp_path / "o").exists() or list((tmp_path / "o").iterdir()) == []


_MX_SDF = {"color3": "color3f", "float": "float", "vector3": "float3", "vector2": "float2", "filename": "asset",
           "string": "string", "surfaceshader": "token", "integer": "int", "boolean": "bool"}


def test_materialx_network_against_materialx_definitions(stage):
    """What usd-core's Sdr cannot check (it has no MaterialX plugin), checked against
    MaterialX 1.39's own standard library: every shader id of the costume's network is a
    nodedef, every authored input is one of its inputs with the matching USD type (the
    ShaderSdrCompliance rule), and the network rebuilt as a MaterialX document validates."""
    mx = pytest.importorskip("MaterialX")
    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    graph = stage.GetPrimAtPath("/takigi/Looks/takigi_costume/mtlx")
    shaders = [UsdShade.Shader(p) for p in graph.GetChildren() if p.IsA(UsdShade.Shader)]
    assert {s.GetIdAttr().Get() for s in shaders} == MTLX_IDS
    doc = mx.createDocument()
    doc.importLibrary(lib)
    nodes = {}
    for s in shaders:
        nd = lib.getNodeDef(s.GetIdAttr().Get())
        assert nd is not None, s.GetIdAttr().Get()
        nodes[s.GetPrim().GetName()] = doc.addNodeInstance(nd, s.GetPrim().GetName())
    for s in shaders:
        nd = lib.getNodeDef(s.GetIdAttr().Get())
        node = nodes[s.GetPrim().GetName()]
        for inp in s.GetInputs():
            want = nd.getActiveInput(inp.GetBaseName())
            assert want is not None, (s.GetPath(), inp.GetBaseName())
            assert str(inp.GetTypeName()) == _MX_SDF[want.getType()], (s.GetPath(), inp.GetBaseName())
            mi = node.addInput(inp.GetBaseName(), want.getType())
            src = inp.GetConnectedSources()[0]
            if src:
                mi.setNodeName(src[0].source.GetPrim().GetName())
            else:
                v = inp.Get()
                mi.setValueString(v.path if want.getType() == "filename" else str(v))
    ok, msg = doc.validate()
    assert ok, msg


BPY = bpy_python()
BLENDER_SCRIPT = r"""
import sys, json, bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
result = bpy.ops.wm.usd_import(filepath=sys.argv[1])
c = bpy.data.materials.get("takigi_costume")
p = next((n for n in c.node_tree.nodes if n.type == "BSDF_PRINCIPLED"), None) if c and c.node_tree else None
arm = [o for o in bpy.data.objects if o.type == "ARMATURE"]
act = arm[0].animation_data.action if arm and arm[0].animation_data else None
print("TAKIGI" + json.dumps({
    "result": sorted(result), "n_meshes": sum(1 for o in bpy.data.objects if o.type == "MESH"),
    "materials": sorted(m.name for m in bpy.data.materials),
    "action_range": list(act.frame_range) if act else None,
    "lights": sorted(l.type for l in bpy.data.lights),
    "bones": len(arm[0].data.bones) if arm else 0,
    "costume_users": sum(1 for o in bpy.data.objects if o.type == "MESH"
                         and any(s.material == c for s in o.material_slots)) if c else 0,
    "rough_linked": bool(p and p.inputs["Roughness"].is_linked),
    "normal_linked": bool(p and p.inputs["Normal"].is_linked)}))
"""


@pytest.mark.skipif(not BPY, reason=SKIP_REASON)
def test_blender_imports_the_stage(exported, stage, bundle, clip):
    """Blender 4.5's USD importer (bpy, a separate interpreter as in test_blender.py) finds
    every mesh, the materials, the skeleton as an armature with the performance as an action
    over the clip's frames, a point light per fire and the costume's textures wired."""
    doc = json.loads((bundle / "bundle.json").read_text())
    run = subprocess.run([BPY, "-c", BLENDER_SCRIPT, str(exported)], capture_output=True, text=True, check=True)
    info = json.loads(next(x for x in run.stdout.splitlines() if x.startswith("TAKIGI"))[len("TAKIGI"):])
    assert info["result"] == ["FINISHED"]
    assert info["n_meshes"] == sum(1 for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    looks = {p.GetName() for p in stage.GetPrimAtPath("/takigi/Looks").GetChildren()}
    assert looks <= set(info["materials"])
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/takigi/performer/performer/Skeleton"))
    assert info["bones"] == len(skel.GetJointsAttr().Get())
    assert info["action_range"] == [0.0, float(clip.frame_count - 1)]
    assert info["lights"] == ["POINT"] * len(doc["bonfires"]["fires"])
    assert info["costume_users"] == len(doc["performer"]["fabric_meshes"])
    assert info["rough_linked"] and info["normal_linked"]


@pytest.fixture(scope="module")
def musicians_stage(tmp_path_factory):
    """The fixture bundle with the musicians as scene build writes them (tests/browser/
    test_musicians.py's _with_musicians), exported as .usdc."""
    from tests.browser.test_musicians import _with_musicians
    b = _with_musicians(build_fixture_bundle(tmp_path_factory.mktemp("uxm") / "bundle", swatch=16))
    out = export_usd(b, tmp_path_factory.mktemp("uxmo") / "musicians.usdc")
    return b, Usd.Stage.Open(str(out)), out


def test_musicians_move_as_in_the_glb(musicians_stage):
    """The hayashi, chorus and koken (issue 27): every figure and joint is a prim; the joints'
    world transforms at clip keys (UsdGeom's own xformOp evaluation) equal the glb's node
    transforms composed by an independent reader (tests/scene/musicians_gltf.py) to 1e-5 m;
    the drummer's striking hand moves; the figures' colours come through as displayColor; the
    stage's time range covers the music."""
    from tests.scene.musicians_gltf import MusiciansGltf
    b, stage, out = musicians_stage
    doc = json.loads((b / "bundle.json").read_text())
    ref = MusiciansGltf(b / doc["musicians"]["gltf"])
    fps = stage.GetTimeCodesPerSecond()
    assert stage.GetEndTimeCode() >= ref.times[-1] * fps - 1e-3
    paths = {p.GetName(): p for p in stage.Traverse() if str(p.GetPath()).startswith("/takigi/musicians/")}
    for fig in doc["musicians"]["figures"]:
        assert fig["node"] in paths and all(j in paths for j in fig["joints"]), fig["node"]
    cache = lambda t: UsdGeom.XformCache(Usd.TimeCode(t))   # noqa: E731
    from takigi.music import score as scorelib
    from takigi.music.default import default_score
    tk = next(e["t"] for e in scorelib.timed_events(default_score()) if e["instrument"] == "taiko" and e["t"] > 80)
    lifted, struck = (int(np.argmin(np.abs(ref.times - t))) for t in (tk - 0.2, tk))   # a stroke in the kyu
    moved = []
    for k in (0, lifted, struck, len(ref.times) - 1):
        xc = cache(float(ref.times[k]) * fps)
        for name in ("taiko_RightHand", "taiko_LeftHand", "kotsuzumi_RightHand", "fue_Head", "jiutai_6_Chest",
                     "koken_1_Head"):
            got = np.asarray(xc.GetLocalToWorldTransform(paths[name])).T      # USD row vectors
            want = ref.world(ref.index[name], k)
            assert np.allclose(got, want, atol=1e-5), (name, k)
        moved.append([np.asarray(xc.GetLocalToWorldTransform(paths[f"taiko_{h}Hand"])).T[:3, 3] for h in ("Right", "Left")])
    moved = np.asarray(moved)                                                  # (key, hand, xyz)
    assert np.linalg.norm(moved - moved[0], axis=-1).max() > 0.01             # a stick hand strikes
    colours = [np.asarray(UsdGeom.Mesh(p).GetDisplayColorPrimvar().Get()) for p in paths.values()
               if p.IsA(UsdGeom.Mesh) and UsdGeom.Mesh(p).GetDisplayColorPrimvar().HasValue()]
    assert colours and len({tuple(np.round(c.mean(0), 3)) for c in colours}) > 1   # dark robes, skin, drums
    errors = [m for s, m in check_usd(out) if s == "error" and "MissingShaderIdInRegistry" not in m]
    assert errors == []
