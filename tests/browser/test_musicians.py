"""The musicians and the chorus in the viewer (issue 27, item 1, "must show"):

- a render from the audience seat with the musicians and one without differ inside the ato-za's
  and the jiutai-za's figures (their world boxes from musicians.glb projected to pixels with the
  camera preset) and not where the ID pass sees only background (the sky);
- the ID pass draws them in their own colour (128, 0, 128), inside those projected boxes;
- two frames around a taiko stroke (the arm lifted 0.2 s before, the stick on the head at the
  stroke) differ at the drummer and hardly anywhere else;
- three.js's joint positions match the glb's own node transforms (Python) at clip keys, to 1 mm;
- no console errors.

The bundle is the small fixture bundle (tests/browser/fixture_bundle.py) with musicians.glb and
bundle.json `musicians` added as build_bundle writes them (takigi.scene.musicians), timed to the
default score, and a close camera on the taiko."""

from __future__ import annotations

import json
import math
import zlib

import numpy as np
import pytest

from takigi.music import score as scorelib
from takigi.music.default import default_score
from takigi.scene.bundle import validate_bundle
from takigi.scene.musicians import write_musicians
from takigi.scene.stage import StageParams
from takigi.view.browser import console_errors, run_job
from takigi.view.render import viewer_query
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_READY, png_array
from tests.browser.fixture_bundle import build_fixture_bundle
from tests.scene.musicians_gltf import MusiciansGltf

pytestmark = [pytest.mark.browser]

W, H = 320, 180
T_SEAT = 60.0
CLOSE = {"name": "taiko_close", "position_m": [-0.8, 1.75, -2.2], "target_m": [-1.12, 1.15, -3.6], "fov_deg": 45.0,
         "near_m": 0.05, "far_m": 200.0, "kind": "seat"}
JOINTS = ["taiko_RightHand", "taiko_LeftHand", "kotsuzumi_RightHand", "otsuzumi_RightForeArm", "fue_Head",
          "jiutai_6_Chest", "koken_1_Head"]


def _with_musicians(bundle):
    doc = json.loads((bundle / "bundle.json").read_text())
    doc["musicians"] = write_musicians(bundle, StageParams(), default_score(), "default")
    doc["cameras"].append(CLOSE)
    for p in sorted(bundle.rglob("*")):
        if p.is_file() and p.name != "bundle.json":
            data = p.read_bytes()
            doc["files"][str(p.relative_to(bundle))] = {"bytes": len(data),
                                                        "crc32": f"{zlib.crc32(data) & 0xFFFFFFFF:08x}"}
    (bundle / "bundle.json").write_text(json.dumps(doc, indent=1))
    return bundle


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    bundle = _with_musicians(build_fixture_bundle(tmp_path_factory.mktemp("mus") / "bundle"))
    doc = validate_bundle(bundle)
    g = MusiciansGltf(bundle / doc["musicians"]["gltf"])
    taiko = [e["t"] for e in scorelib.timed_events(default_score()) if e["instrument"] == "taiko"]
    tk = next(t for t in taiko if t > 80.0)          # a stroke in the kyu
    keys = [int(np.argmin(np.abs(g.times - t))) for t in (tk - 0.2, tk, 95.0)]
    names = json.dumps(JOINTS)
    steps = [{"expr": f"window.takigi.renderIdsAt({T_SEAT})"}, {"expr": f"window.takigi.renderAt({T_SEAT})"},
             {"expr": "window.takigi.setOption('musicians', false)"},
             {"expr": f"window.takigi.renderAt({T_SEAT})"},
             {"expr": "window.takigi.setOption('musicians', true)"},
             {"expr": "window.takigi.setOption('fireMode', 'off')"},
             {"expr": f"window.takigi.setOption('camera', '{CLOSE['name']}')"},
             {"expr": f"window.takigi.renderAt({tk - 0.2!r})"}, {"expr": f"window.takigi.renderAt({tk!r})"}]
    steps += [{"expr": f"(() => {{ const a = window.takigi.app; a.setTime({float(g.times[k])!r}); "
                       f"return {names}.map((n) => a.musicians.nodeWorld(n)); }})()"} for k in keys]
    with ViewerServer(bundle) as srv:
        out = run_job({"url": f"{srv.url}index.html?{viewer_query(W, H)}", "width": W, "height": H,
                       "wait": WAIT_READY, "steps": steps}, timeout_s=600)
    r = out["results"]
    return {"doc": doc, "g": g, "out": out, "tk": tk, "keys": keys,
            "ids_on": png_array(r[0]), "on": png_array(r[1]), "off": png_array(r[3]),
            "before": png_array(r[7]), "stroke": png_array(r[8]), "joints": r[9:12]}


def _project(points: np.ndarray, cam: dict) -> np.ndarray:
    """Pixel (x, y) of world points seen by a camera preset, as three.js's PerspectiveCamera with
    lookAt(target) and up +Y projects them (vertical fov, aspect W / H; y down in the image)."""
    eye, tgt = np.asarray(cam["position_m"], float), np.asarray(cam["target_m"], float)
    f = (tgt - eye) / np.linalg.norm(tgt - eye)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = points - eye
    x, y, z = d @ r, d @ u, d @ f
    t = math.tan(math.radians(cam["fov_deg"]) / 2)
    ndc_x, ndc_y = x / (z * t * W / H), y / (z * t)
    return np.stack([(ndc_x + 1) / 2 * W, (1 - ndc_y) / 2 * H], -1)


def _figure_rects(run, cam: dict, names=None) -> dict[str, tuple[int, int, int, int]]:
    out = {}
    for f in run["doc"]["musicians"]["figures"]:
        if names and f["name"] not in names:
            continue
        v = run["g"].figure_vertices(f["node"])
        lo, hi = v.min(axis=0), v.max(axis=0)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        px = _project(corners, cam)
        x0, y0 = np.floor(px.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(px.max(axis=0)).astype(int) + 1
        out[f["name"]] = (max(x0, 0), min(x1, W), max(y0, 0), min(y1, H))
    return out


def _mask(rects) -> np.ndarray:
    m = np.zeros((H, W), bool)
    for x0, x1, y0, y1 in rects:
        m[y0:y1, x0:x1] = True
    return m


def _musician_ids(ids: np.ndarray) -> np.ndarray:
    r, g, b = (ids[..., i].astype(int) for i in range(3))
    return (np.abs(r - 128) < 12) & (g < 12) & (np.abs(b - 128) < 12)   # flat sRGB (0.5, 0, 0.5) = (128, 0, 128)


def test_no_console_errors(run):
    out = run["out"]
    assert out.get("wait_error") is None and out["page_text"] == ""
    assert console_errors(out) == []


def test_id_pass_draws_them_inside_their_projected_boxes(run):
    cam = next(c for c in run["doc"]["cameras"] if c["name"] == run["doc"]["default_camera"])
    inside = _mask(_figure_rects(run, cam).values())
    ids = _musician_ids(run["ids_on"])
    assert ids.sum() > 150, ids.sum()
    assert np.mean(inside[ids]) > 0.97, np.mean(inside[ids])


def test_with_and_without_differ_at_the_atoza_and_the_jiutaiza_not_in_the_sky(run):
    cam = next(c for c in run["doc"]["cameras"] if c["name"] == run["doc"]["default_camera"])
    rects = _figure_rects(run, cam)
    diff = np.abs(run["on"].astype(int) - run["off"].astype(int)).max(axis=2) > 8
    for area in ("atoza", "jiutai_za"):
        names = [f["name"] for f in run["doc"]["musicians"]["figures"] if f["area"] == area]
        m = _mask(rects[n] for n in names)
        frac = diff[m].mean()
        print(f"{area}: {frac:.3f} of the pixels of its figures' boxes changed")
        assert frac > 0.15, (area, frac)
    # the sky: background in the ID pass (with them; without, the background only grows) and
    # away from every figure's box
    bg = (run["ids_on"].max(axis=2) < 8) & ~_mask(rects.values())
    assert bg.sum() > 0.2 * W * H, bg.sum()
    assert diff[bg].mean() < 0.002, diff[bg].mean()


def test_two_frames_around_a_taiko_stroke_differ_at_the_drummer(run):
    rects = _figure_rects(run, CLOSE)
    drummer = _mask([rects["taiko"]])
    assert drummer.sum() > 0.1 * W * H, drummer.sum()          # the close camera frames the drummer
    diff = np.abs(run["before"].astype(int) - run["stroke"].astype(int)).max(axis=2) > 8
    at, share = int(diff[drummer].sum()), diff[drummer].sum() / max(diff.sum(), 1)
    elsewhere = diff[~_mask(rects.values())].mean()
    print(f"taiko stroke at {run['tk']:.3f} s: {at} pixels of the drummer's box changed ({share:.2f} of all "
          f"changed pixels), {elsewhere:.4f} of the pixels outside the figures")
    # the arm and stick sweep through the drummer's box (the tsuzumi players may strike too)
    assert at > 150 and share > 0.5 and elsewhere < 0.002, (at, share, elsewhere)


def test_browser_joints_match_the_glb_node_transforms(run):
    g = run["g"]
    worst = 0.0
    for k, got in zip(run["keys"], run["joints"]):
        for name, p in zip(JOINTS, got):
            want = g.node_world_position(name, k)
            err = float(np.linalg.norm(np.asarray(p) - want))
            worst = max(worst, err)
            assert err < 1e-3, (name, float(g.times[k]), p, want.tolist())
    print(f"musicians' joints: worst |three.js - glTF node transforms| = {worst * 1000:.4f} mm")
    # the taiko's striking hand moved between the two stroke frames
    lift = np.linalg.norm(np.asarray(run["joints"][0][0]) - np.asarray(run["joints"][1][0])) + \
        np.linalg.norm(np.asarray(run["joints"][0][1]) - np.asarray(run["joints"][1][1]))
    assert lift > 0.04, lift
