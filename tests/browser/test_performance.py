"""The performer plays its motion in the viewer (issue 19, item 6, "must show"):

- Python forward kinematics and the browser's pose agree: three.js's world positions of the
  hands, feet and head (and of skinned vertices, as three.js skins them) at several times
  match takigi.motion.fk of the same clip (plus the performer node's offset) to 1 mm;
- two frames rendered 3 s apart with the fire off differ where the performer is (inside
  its projected bounding box, from the ID pass) and hardly elsewhere;
- the follow camera keeps the performer in view while it walks;
- no console errors.

The bundle is the small fixture bundle (tests/browser/fixture_bundle.py, ~3 s) with the
performer rebuilt carrying a test walk (tests/browser/walk_clip.py) and bundle.json given
its `performance` entry and a follow camera, as build_bundle writes them."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pygltflib
import pytest

from takigi.motion import fk, quat
from takigi.scene import fabric_mask as fm
from takigi.scene.animation import performance_entry
from takigi.scene.bundle import FOLLOW_EYE_M, FOLLOW_TARGET_M, validate_bundle
from takigi.scene.gltf import accessor_array
from takigi.scene.performer import build_performer
from takigi.view.browser import console_errors, run_job
from takigi.view.render import viewer_query
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_READY, png_array
from tests.browser.fixture_bundle import build_fixture_bundle
from tests.browser.walk_clip import walk_clip

pytestmark = [pytest.mark.browser]

JOINTS = ["LeftHand", "RightHand", "LeftFoot", "RightFoot", "LeftToeBase", "Head"]
TIMES = [0.0, 1.3, 3.025, 6.7, 8.0, 9.5]      # between keys, on keys, past the end (the last pose holds)
W, H = 320, 180


def _with_performance(bundle, clip):
    """Rebuild performer.glb with the clip's animation; add bundle.json `performance` and
    a follow camera; refresh `files`."""
    doc = json.loads((bundle / "bundle.json").read_text())
    pos = doc["performer"]["position_m"]
    H_, W_ = doc["fabric"]["mask"]["height"], doc["fabric"]["mask"]["width"]
    _, colour = fm.default_mask((W_, H_))
    gb, _ = build_performer(colour, position=pos, clip=clip)
    gb.write(bundle / "geometry" / "performer.glb")
    doc["performance"] = performance_entry(clip, "geometry/performer.glb", "user", None)
    doc["cameras"].append({"name": "follow", "position_m": [pos[k] + FOLLOW_EYE_M[k] for k in range(3)],
                           "target_m": [pos[k] + FOLLOW_TARGET_M[k] for k in range(3)], "fov_deg": 40.0,
                           "near_m": 0.05, "far_m": 200.0, "kind": "follow", "follow_joint": "Hips"})
    for rel in list(doc["files"]):
        data = (bundle / rel).read_bytes()
        doc["files"][rel] = {"bytes": len(data), "crc32": f"{zlib.crc32(data) & 0xFFFFFFFF:08x}"}
    (bundle / "bundle.json").write_text(json.dumps(doc, indent=1))
    return bundle


@pytest.fixture(scope="module")
def perf(tmp_path_factory):
    clip = walk_clip()
    bundle = _with_performance(build_fixture_bundle(tmp_path_factory.mktemp("perf") / "bundle"), clip)
    doc = json.loads((bundle / "bundle.json").read_text())
    g = pygltflib.GLTF2().load(str(bundle / "geometry" / "performer.glb"))
    node = next(n for n in g.nodes if n.name == "body")
    prim = g.meshes[node.mesh].primitives[0]
    pos = accessor_array(g, prim.attributes.POSITION).astype(np.float64)
    rng = np.random.default_rng(1)
    vids = np.sort(rng.choice(len(pos), 40, replace=False)).tolist()
    q_ids = viewer_query(W, H, camera="orbit", fire="off")
    q_follow = viewer_query(W, H, camera="follow", fire="off")
    names = json.dumps(JOINTS)
    steps = [{"expr": f"window.takigi.jointWorldPositions({names}, {t!r})"} for t in TIMES]
    steps += [{"expr": f"window.takigi.skinnedVertices('body', 0, {json.dumps(vids)}, {t!r})"} for t in (1.3, 6.7)]
    steps += [{"expr": "window.takigi.renderAt(1.0)"}, {"expr": "window.takigi.renderAt(4.0)"},
              {"expr": "window.takigi.renderIdsAt(1.0)"}, {"expr": "window.takigi.renderIdsAt(4.0)"},
              {"expr": "window.takigi.renderAt(1.0)"},
              {"goto": f"{srv_placeholder}index.html?{q_follow}", "wait": WAIT_READY},
              {"expr": "window.takigi.renderIdsAt(1.0)"}, {"expr": "window.takigi.renderIdsAt(7.0)"}]
    with ViewerServer(bundle) as srv:
        for s in steps:
            if "goto" in s:
                s["goto"] = s["goto"].replace(srv_placeholder, srv.url)
        out = run_job({"url": f"{srv.url}index.html?{q_ids}", "width": W, "height": H, "wait": WAIT_READY,
                       "steps": steps}, timeout_s=600)
    r = out["results"]
    n = len(TIMES)
    return {"clip": clip, "doc": doc, "bundle": bundle, "out": out, "gltf": g, "prim": prim, "vids": vids,
            "joints": r[:n], "verts": {1.3: r[n], 6.7: r[n + 1]},
            "frames": [png_array(r[n + 2]), png_array(r[n + 3])], "ids": [png_array(r[n + 4]), png_array(r[n + 5])],
            "again": r[n + 6], "first": r[n + 2], "nav": r[n + 7],
            "follow_ids": [png_array(r[n + 8]), png_array(r[n + 9])]}


srv_placeholder = "@SERVER@/"


def test_bundle_with_the_performance_validates(perf):
    doc = validate_bundle(perf["bundle"])
    pe = doc["performance"]
    assert pe["duration_s"] == pytest.approx(8.0) and pe["frames"] == 161 and pe["animation"] == "performance"
    assert pe["fan"]["open_keys"][1] == [2.0, 1.0]


def test_no_console_errors(perf):
    out = perf["out"]
    assert out.get("wait_error") is None and out["page_text"] == ""
    assert not perf["nav"].get("wait_error")
    assert console_errors(out) == []


def test_browser_joints_match_python_fk_to_1mm(perf):
    clip, doc = perf["clip"], perf["doc"]
    offset = np.asarray(doc["performer"]["position_m"])
    pos, _ = fk.forward_kinematics(clip, times=np.array(TIMES))
    worst = 0.0
    for k, t in enumerate(TIMES):
        got = perf["joints"][k]
        for name in JOINTS:
            want = pos[k, clip.index(name)] + offset
            err = float(np.linalg.norm(np.asarray(got[name]) - want))
            worst = max(worst, err)
            assert err < 1e-3, (name, t, err, got[name], want.tolist())
    print(f"joints: worst |three.js - Python FK| = {worst * 1000:.4f} mm")
    # the motion is real: the hands and the root travel between the times checked
    travel = np.linalg.norm(np.asarray(perf["joints"][4]["RightHand"]) - np.asarray(perf["joints"][0]["RightHand"]))
    assert travel > 0.5, travel


def test_browser_skinned_vertices_match_python_lbs_to_1mm(perf):
    """three.js's skinning of body vertices against LBS in Python from the glb's own
    POSITION / JOINTS_0 / WEIGHTS_0 and inverse bind matrices, read back with pygltflib."""
    clip, g, prim = perf["clip"], perf["gltf"], perf["prim"]
    skin = g.skins[0]
    names = [g.nodes[j].name for j in skin.joints]
    ibm = accessor_array(g, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
    v = accessor_array(g, prim.attributes.POSITION).astype(np.float64)[perf["vids"]]
    jj = accessor_array(g, prim.attributes.JOINTS_0).astype(int)[perf["vids"]]
    ww = accessor_array(g, prim.attributes.WEIGHTS_0).astype(np.float64)[perf["vids"]]
    ww /= ww.sum(axis=1, keepdims=True)
    offset = np.asarray(perf["doc"]["performer"]["position_m"])
    for t, got in perf["verts"].items():
        p, r = fk.forward_kinematics(clip, times=np.array([t]))
        world = np.zeros((len(names), 4, 4))
        for i, n in enumerate(names):
            c = clip.index(n)
            world[i] = np.eye(4)
            world[i, :3, :3] = quat.to_matrix(r[0, c])
            world[i, :3, 3] = p[0, c] + offset
        M = world @ ibm                                    # (J, 4, 4): joint world x inverse bind
        vh = np.concatenate([v, np.ones((len(v), 1))], axis=1)
        want = np.einsum("nk,nkab,nb->na", ww, M[jj], vh)[:, :3]
        err = np.linalg.norm(np.asarray(got) - want, axis=1)
        assert err.max() < 1e-3, (t, err.max())
        print(f"skinned vertices at t = {t}: worst |three.js - Python LBS| = {err.max() * 1000:.4f} mm")


def _performer_pixels(ids):
    r, g_, b = (ids[..., i].astype(int) for i in range(3))
    return (r > 200) & (b < 60) | ((r > 200) & (g_ > 200) & (b > 200))   # costume (red ids) or other parts (white)


def _box(mask, pad=3):
    ys, xs = np.nonzero(mask)
    return max(ys.min() - pad, 0), ys.max() + pad + 1, max(xs.min() - pad, 0), xs.max() + pad + 1


def test_frames_three_seconds_apart_differ_where_the_performer_is(perf):
    a, b = (f.astype(np.float64) for f in perf["frames"])
    m0, m1 = (_performer_pixels(x) for x in perf["ids"])
    assert m0.sum() > 100 and m1.sum() > 100, (m0.sum(), m1.sum())
    y0, y1, x0, x1 = _box(m0 | m1)
    inside = np.zeros(a.shape[:2], bool)
    inside[y0:y1, x0:x1] = True
    diff = np.abs(a - b).max(axis=2)
    changed_in = np.mean(diff[inside] > 8)
    changed_out = np.mean(diff[~inside] > 8)
    assert changed_in > 0.15, changed_in
    assert changed_out < 0.05 and changed_out < changed_in / 4, (changed_in, changed_out)
    # the same t renders the same frame after another t, bit for bit (the pose is exact, and the
    # floor mirror's shadows are this instant's: tests/browser/test_render_repeat.py)
    again = np.abs(png_array(perf["again"]).astype(int) - png_array(perf["first"]).astype(int)).max(axis=2)
    assert again.max() == 0, (again.max(), np.mean(again > 0))
    print(f"changed pixels: {changed_in:.3f} inside the performer's box, {changed_out:.4f} outside")


def test_follow_camera_keeps_the_performer_in_view(perf):
    c = [np.argwhere(_performer_pixels(x)).mean(axis=0) for x in perf["follow_ids"]]
    s = [np.argwhere(_performer_pixels(x)).mean(axis=0) for x in perf["ids"]]
    moved_static = np.linalg.norm(s[1] - s[0])      # 3 s on the static camera
    moved_follow = np.linalg.norm(c[1] - c[0])      # 6 s, 2 m of walking, on the follow camera
    print(f"performer centroid moved {moved_follow:.1f} px (follow, 6 s), {moved_static:.1f} px (static, 3 s)")
    assert moved_follow < 0.08 * W, (moved_follow, moved_static)
    assert moved_static > 2 * moved_follow, (moved_follow, moved_static)
