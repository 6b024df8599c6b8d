"""WebXR immersive-vr with an emulated headset (iwer's Meta Quest 3, viewer/xr-emulate.html)
in headless Chromium (docs/exhibit.md, "Tests"): a session starts from the page's API, both
eyes are drawn with the device's projection matrices (three.js's XR camera array against the
device's XRView.projectionMatrix), the visitor stands at an audience position 1:1 on
`local-floor`, turning the emulated head changes the image, the loop runs, exiting restores
the desktop camera; and the stereo / mono frame-time ratio at one per-eye resolution."""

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
        {"expr": "window.takigi.xr.timeFrames(6)"},
        {"expr": "window.takigi.xr.exit().then(() => JSON.stringify(window.takigi.xr.state()))"},
        # mono at the same per-eye size: a session of the same device with stereo off on a W/2 x H canvas
        {"expr": f"(async () => {{ const d = window.takigiXrDevice; d.stereoEnabled = false; "
                 f"window.takigi.app.setSize({W // 2}, {H}); await window.takigi.xr.enter(); await {frames(2)}; "
                 f"const views = window.takigi.xr.state().cameras.map(c => c.viewport[2]); const ms = await window.takigi.xr.timeFrames(6); "
                 f"await window.takigi.xr.exit(); d.stereoEnabled = true; window.takigi.app.setSize({W}, {H}); "
                 f"return {{ms, views}}; }})()"},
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
    ended, desk_after, desk_before = json.loads(r[12]), json.loads(r[14]), json.loads(r[2])
    assert not ended["presenting"]
    assert np.allclose(desk_after["camera"]["matrixWorld"], desk_before["camera"]["matrixWorld"], atol=1e-6)
    assert np.allclose(desk_after["camera"]["projection"], desk_before["camera"]["projection"], atol=1e-6)
    assert not console_errors(out)


def test_stereo_to_mono_frame_time(xr_run):
    """Stereo and mono sessions of one emulated device at the same per-eye size, timed on the
    XR loop's frames. Printed for the record (bench/xr_stereo.py is the measurement); the bound
    only catches per-frame work done twice or more (shadows, reflection per eye): 2.5x."""
    out, _ = xr_run
    stereo = float(np.median(out["results"][11]))
    # iwer's mono keeps a right view of zero width: its draw calls and vertex work remain, its
    # pixels do not; and its left view came out at the canvas width of the first session, not
    # the W/2 asked for (docs/exhibit.md, "Measured results"): printed, not a per-eye ratio
    views = out["results"][13]["views"]
    assert len(views) == 2 and views[1] == 0
    mono = float(np.median(out["results"][13]["ms"]))
    print(f"stereo {stereo:.1f} ms (2 x {W // 2}x{H}), mono session {mono:.1f} ms (one {views[0]}x{H} view): "
          f"ratio {stereo / mono:.2f}")
    assert stereo / mono < 2.5


def test_a_quality_tier_applies(xr_run):
    out, _ = xr_run
    q = json.loads(out["results"][15])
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
    got = [(c["frame"], c["tier"]) for c in json.loads(out["results"][16])]
    expect = _governor(10, [25] * 40 + [3] * 300)
    assert got == expect
    # down within 30 frames of going over; the lagging average takes one more tier down
    # before the fast frames show; up only after 240 fast frames
    assert expect == [(30, "medium"), (60, "low"), (300, "medium")]
