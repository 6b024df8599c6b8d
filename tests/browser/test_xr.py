"""WebXR immersive-vr with an emulated headset (iwer's Meta Quest 3, viewer/xr-emulate.html)
in headless Chromium (docs/exhibit.md, "Tests"): a session starts from the page's API, both
eyes are drawn with the device's projection matrices (three.js's XR camera array against the
device's XRView.projectionMatrix), the visitor stands at an audience position 1:1 on
`local-floor`, turning the emulated head changes the image, the loop runs, exiting restores
the desktop camera; mono at the stereo eye size is one view; the shadow maps and the mirror are
drawn once a frame for both eyes, the mirror from a camera that sees what both eyes see. The
stereo / mono frame-time ratio is bench/xr_stereo.py's (a timed test would not hold on a loaded
machine)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer
from tests.browser.conftest import png_array
from tests.browser.fixture_bundle import build_fixture_bundle

pytestmark = pytest.mark.browser

W, H = 160, 90
FRAMES = ("new Promise(res => { const n0 = window.takigi.xr.state().frames; const f = () => "
          "{ const s = window.takigi.xr.state(); if (s.frames >= n0 + {n}) res(JSON.stringify(s)); "
          "else setTimeout(f, 20); }; f(); })")


def frames(n: int) -> str:
    return FRAMES.replace("{n}", str(n))


@pytest.fixture(scope="module")
def xr_run(tmp_path_factory):
    bundle = build_fixture_bundle(tmp_path_factory.mktemp("xr") / "bundle")
    d = tmp_path_factory.mktemp("xr_frames")
    desk = "JSON.stringify(window.takigi.xr.state())"
    steps = [
        {"expr": "window.takigi.xr.supported()"},
        {"expr": "document.getElementById('takigi-enter-vr')?.textContent ?? null"},
        {"expr": desk},
        {"expr": "window.takigi.xr.enter().then(() => 'entered')"},
        {"expr": frames(2)},
        {"expr": "window.takigi.xr.capture()", "save_data_url": str(d / "front.png")},
        {"expr": "(() => { const q = window.takigiXrDevice.quaternion; q.set(0, Math.sin(0.35), 0, Math.cos(0.35)); return 1; })()"},
        {"expr": frames(1)},
        {"expr": "window.takigi.xr.capture()", "save_data_url": str(d / "turned.png")},
        {"expr": "(() => { window.dispatchEvent(new KeyboardEvent('keydown', {key: '2'})); return 1; })()"},
        {"expr": frames(1)},
        # back to shomen (the floor's mirror in view), then one stereo frame's passes counted
        {"expr": "(() => { window.takigiXrDevice.quaternion.set(0, 0, 0, 1); window.dispatchEvent(new KeyboardEvent('keydown', {key: '1'})); return 1; })()"},
        {"expr": frames(1)},
        {"expr": "window.takigi.xr.countPasses(1).then(JSON.stringify)"},
        {"expr": "window.takigi.xr.exit().then(() => JSON.stringify(window.takigi.xr.state()))"},
        # the mirror: each eye of the last stereo frame with its own mirror image against the shared one
        {"expr": "JSON.stringify(window.takigi.xr.reflectionDifference())"},
        # mono at the same per-eye size: exactly one view of W/2 x H (xrEmulate.ts setEyes)
        {"expr": f"(async () => {{ window.takigiXrEmulate.setEyes(1, {W // 2}, {H}); await window.takigi.xr.enter(); "
                 f"await {frames(2)}; const st = window.takigi.xr.state(); const passes = await window.takigi.xr.countPasses(1); "
                 f"await window.takigi.xr.exit(); window.takigiXrEmulate.setEyes(2); "
                 f"return JSON.stringify({{st, passes}}); }})()"},
        {"expr": desk},
        # a quality tier (quality.ts): recompiled programs, a smaller reflection, fewer fires
        {"expr": "(() => { const a = window.takigi.app; window.takigi.quality.set('low'); window.takigi.timeFrames(1); "
                 "return JSON.stringify({tier: window.takigi.quality.tier, refl: a.floor?.reflector?.getRenderTarget().width ?? null, "
                 "fires: a.rig.uniforms.uNumFires.value, errors: a.shaderErrors.length}); })()"},
        # the governor on synthetic frame times against a 10 ms budget: 40 slow frames, 300 fast
        {"expr": "JSON.stringify(window.takigi.quality.simulate(10, [...Array(40).fill(25), ...Array(300).fill(3)]))"},
    ]
    with ViewerServer(bundle) as srv:
        out = run_job({"url": f"{srv.url}xr-emulate.html?w={W}&h={H}&gui=0&paused=1&t=2",
                       "width": W, "height": H, "wait": "window.takigi.ready", "steps": steps}, timeout_s=900)
    assert not out.get("wait_error") and not out.get("page_text"), out
    return out, d


def test_session_draws_both_eyes_with_the_device_projections(xr_run):
    out, _ = xr_run
    r = out["results"]
    assert r[0] is True and r[1] == "Enter VR" and r[3] == "entered"
    st = json.loads(r[4])
    assert st["presenting"] and st["frames"] >= 2 and st["seat"] == "shomen"
    cams, views = st["cameras"], st["views"]
    assert len(cams) == 2 and len(views) == 2
    for c, v in zip(cams, views):
        assert np.allclose(c["projection"], v, atol=1e-6)      # three's eye camera = the device's view
    # the headset's projection (iwer's Quest 3: symmetric, 90 degrees vertical), not the desktop camera's
    desk = json.loads(r[2])["camera"]["projection"]
    assert not np.allclose(views[0], desk, atol=1e-3)
    # side-by-side viewports, each half the canvas
    assert [c["viewport"] for c in cams] == [[0, 0, W // 2, H], [W // 2, 0, W // 2, H]]
    # 1:1 local-floor at the shomen seat (floor (0, 0, 7.5) facing the stage): the eyes sit at
    # the emulated head's height above that floor, an interpupillary distance apart
    p0, p1 = np.array(cams[0]["position"]), np.array(cams[1]["position"])
    mid = (p0 + p1) / 2
    assert abs(mid[0]) < 0.05 and abs(mid[2] - 7.5) < 0.05 and 1.2 < mid[1] < 2.0
    assert 0.05 < np.linalg.norm(p1 - p0) < 0.08


def test_both_eyes_are_drawn_and_the_head_pose_moves_the_view(xr_run):
    _, d = xr_run
    front, turned = png_array(d / "front.png").astype(float), png_array(d / "turned.png").astype(float)
    left, right = front[:, : W // 2], front[:, W // 2:]
    assert left.mean() > 8 and right.mean() > 8                     # both eyes drawn, not black
    assert np.abs(left - right).mean() > 0.5                         # parallax: not the same image
    assert np.abs(front - turned).mean() > 5                         # the head turned: the view moved


def test_seat_keys_loop_and_exit_restore_the_desktop_camera(xr_run):
    out, _ = xr_run
    r = out["results"]
    after_key = json.loads(r[10])
    assert after_key["seat"] == "waki_shomen"
    p = (np.array(after_key["cameras"][0]["position"]) + np.array(after_key["cameras"][1]["position"])) / 2
    assert abs(p[0] + 7.5) < 0.05 and abs(p[2] - 0.5) < 0.05         # moved to the west side
    assert json.loads(r[4])["frames"] < after_key["frames"]          # the loop ran on
    ended, desk_after, desk_before = json.loads(r[14]), json.loads(r[17]), json.loads(r[2])
    assert not ended["presenting"]
    assert np.allclose(desk_after["camera"]["matrixWorld"], desk_before["camera"]["matrixWorld"], atol=1e-6)
    assert np.allclose(desk_after["camera"]["projection"], desk_before["camera"]["projection"], atol=1e-6)
    assert not console_errors(out)


def test_mono_is_one_view_at_the_stereo_eye_size(xr_run):
    """The mono side of the stereo / mono ratio (bench/xr_stereo.py measures the ratio): one XR
    view of W/2 x H in a W/2 x H drawing buffer, the projection of a stereo eye; read back."""
    out, _ = xr_run
    r = out["results"]
    stereo, mono = json.loads(r[12]), json.loads(r[16])["st"]
    assert [c["viewport"] for c in stereo["cameras"]] == [[0, 0, W // 2, H], [W // 2, 0, W // 2, H]]
    assert stereo["drawingBuffer"] == [W, H] and len(stereo["views"]) == 2
    assert [c["viewport"] for c in mono["cameras"]] == [[0, 0, W // 2, H]]
    assert mono["drawingBuffer"] == [W // 2, H] and len(mono["views"]) == 1
    assert np.allclose(mono["cameras"][0]["projection"], stereo["cameras"][0]["projection"], atol=1e-6)


def test_per_frame_passes_are_drawn_once_for_both_eyes(xr_run):
    """Counted in one stereo and one mono XR frame (viewer/src/framePasses.ts): every shadow map
    is rendered once a frame and the mirror once, as in mono; only the eyes' draws double."""
    out, _ = xr_run
    r = out["results"]
    (st,), (mo,) = json.loads(r[13]), json.loads(r[16])["passes"]
    assert st["shadowLights"] >= 1
    assert st["shadowMaps"] == st["binds"]["shadow"] == st["shadowLights"]      # each map once, not per eye
    assert st["binds"]["mirror"] == 1
    for k in ("shadow", "mirror", "sky"):
        assert st["draws"][k] == mo["draws"][k], k
        assert st["binds"][k] == mo["binds"][k], k
    assert st["draws"]["eyes"] == 2 * mo["draws"]["eyes"] > 0
    assert st["draws"]["other"] == mo["draws"]["other"] == 0


def _frustum_corners(proj, world, depths=(0.2, 3.0, 40.0)):
    """World points on the edges of a camera's frustum at the given view depths (metres)."""
    e = np.asarray(proj, dtype=float)                 # three.js elements, column-major
    tl, tr = (e[8] - 1) / e[0], (e[8] + 1) / e[0]
    tb, tt = (e[9] - 1) / e[5], (e[9] + 1) / e[5]
    m = np.array(world).reshape(4, 4).T
    pts = [m @ np.array([x * d, y * d, -d, 1.0]) for d in depths for x in (tl, tr) for y in (tb, tt)]
    return np.array(pts)


def _inside(proj, world, pts, tol=1e-4):
    clip = (np.array(proj).reshape(4, 4).T @ np.linalg.inv(np.array(world).reshape(4, 4).T) @ pts.T).T
    return np.all(np.abs(clip[:, :2]) <= clip[:, 3:4] * (1 + tol))


def test_the_shared_mirror_is_drawn_from_a_camera_that_sees_both_eyes(xr_run):
    """The mirror is rendered once from the eyes' union camera (viewer/src/eyeUnion.ts): every
    edge of both eyes' frusta lies inside its frustum, which three's XR camera (the left eye in
    three 0.187) does not manage for the right eye; its images differ from a mirror per eye
    by a few levels where the reflection shows."""
    out, _ = xr_run
    r = out["results"]
    st = json.loads(r[12])
    u = st["union"]
    left = st["cameras"][0]
    for c in st["cameras"]:
        assert _inside(u["projection"], u["matrixWorld"], _frustum_corners(c["projection"], c["matrixWorld"]))
    assert not _inside(left["projection"], left["matrixWorld"], _frustum_corners(st["cameras"][1]["projection"], st["cameras"][1]["matrixWorld"]))
    for d in json.loads(r[15]):
        print(f"eye {d['eye']}: {d['pixels']} reflection pixels, per-eye vs shared mirror mean {d['meanAB']:.2f} "
              f"p99 {d['p99AB']} levels; the reflection itself {d['meanAC']:.1f}")
        assert d["pixels"] > 30
        assert d["meanAB"] < 0.25 * d["meanAC"]


def test_a_quality_tier_applies(xr_run):
    out, _ = xr_run
    q = json.loads(out["results"][18])
    assert q == {"tier": "low", "refl": 256, "fires": 2, "errors": 0}


def _governor(budget, frames, tiers=("high", "medium", "low", "minimal")):
    """The rule of docs/exhibit.md ("Frame budget"), written out: EMA alpha 0.05 (restarted at
    a change); 30 frames in a row over the budget -> a tier down; 240 under 0.6 x -> a tier up."""
    tier, ema, over, under, out = 0, 0.0, 0, 0, []
    for i, ms in enumerate(frames, 1):
        ema = 0.95 * ema + 0.05 * ms if ema else ms
        over, under = (over + 1, 0) if ema > budget else ((0, under + 1) if ema < 0.6 * budget else (0, 0))
        nxt = tier + 1 if over >= 30 and tier < 3 else (tier - 1 if under >= 240 and tier > 0 else tier)
        if nxt != tier:
            tier, over, under, ema = nxt, 0, 0, 0.0
            out.append((i, tiers[tier]))
    return out


def test_the_governor_steps_down_fast_and_up_slowly(xr_run):
    out, _ = xr_run
    got = [(c["frame"], c["tier"]) for c in json.loads(out["results"][19])]
    expect = _governor(10, [25] * 40 + [3] * 300)
    assert got == expect
    # down within 30 frames of going over; the lagging average takes one more tier down
    # before the fast frames show; up only after 240 fast frames
    assert expect == [(30, "medium"), (60, "low"), (300, "medium")]
