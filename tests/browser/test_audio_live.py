"""Live sound in the viewer (viewer/src/audio/live.ts, docs/music.md "Live playback"): it starts
only on a user gesture, and the audio clock (the AudioContext's heard time mapped to
performance time) agrees with the performance clock (the viewer's t, advanced by the frames'
performance.now() steps) within one frame.

Span: a live run of LIVE_S seconds, both clocks sampled every SAMPLE_S (window.takigi.audio.
sample(): the viewer's clock is the last frame's t carried forward at speed 1, so a sample
need not wait for a frame, which SwiftShader draws at seconds each on a loaded machine); the
test asserts the median difference within 1/60 s and, fitting a line to the differences (the
drift rate of the device's audio clock against performance.now()), that the drift
extrapolated to 60 s is still within 1/60 s. On the loaded 2-core build machine isolated
samples reached 9-19 ms (the audio thread starved, so the heard time really lagged), so every
sample is held only within 3 frames and at most one re-anchoring is allowed. The chromium flag
--autoplay-policy=user-gesture-required makes headless chromium refuse to start audio
without a gesture as a desktop browser does."""

from __future__ import annotations

import numpy as np
import pytest

from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer

LIVE_S, SAMPLE_S = 10, 0.5
FRAME_S = 1 / 60


@pytest.fixture(scope="module")
def small_bundle(tmp_path_factory):
    from tests.browser.fixture_bundle import build_fixture_bundle
    return build_fixture_bundle(tmp_path_factory.mktemp("audio_live") / "bundle")


def _sample_js(n: int, every_ms: int) -> str:
    return (f"(async () => {{ const a = window.takigi.audio, out = [];"
            f" for (let i = 0; i < {n}; i++) {{ await new Promise((r) => setTimeout(r, {every_ms}));"
            f" const s = a.sample(); if (s) out.push(s); }} return out; }})()")


def test_sound_starts_on_a_click_and_follows_the_clock(small_bundle):
    n = int(LIVE_S / SAMPLE_S)
    with ViewerServer(small_bundle) as srv:
        out = run_job({"url": f"{srv.url}index.html?w=160&h=90&gui=0&xr=0&quality=minimal", "width": 160, "height": 90,
                       "args": ["--autoplay-policy=user-gesture-required"], "wait": "window.takigi.ready",
                       "steps": [{"expr": "new Promise((r) => setTimeout(r, 500)).then(() => window.takigi.audio.state())"},
                                 {"click": "#takigi-sound"},
                                 {"expr": "window.takigi.audio.live.start().then(() => window.takigi.audio.nextFrame())"},
                                 {"expr": _sample_js(n, int(SAMPLE_S * 1000))},
                                 {"expr": "window.takigi.audio.state()"},
                                 # a seek re-anchors the audio clock on the next frame
                                 {"expr": "(window.takigi.app.setTime(30), window.takigi.audio.nextFrame())"},
                                 {"expr": "window.takigi.audio.nextFrame()"}]},
                      timeout_s=300)
    assert not console_errors(out), console_errors(out)
    before, _, first, samples, after, _, seeked = out["results"]
    assert before["ctx"] == "none" and not before["running"]        # nothing sounds before the gesture
    assert first["state"] == "running"
    t = np.array([s["t"] for s in samples])
    d = np.array([s["audio"] - s["t"] for s in samples])
    w = np.array([s["wallMs"] for s in samples]) / 1000
    assert len(samples) >= n - 1 and t[-1] - t[0] > 0.8 * (LIVE_S - SAMPLE_S), "the performance clock did not run"
    # typical agreement within a frame; isolated excursions (the audio thread starved on a loaded
    # machine: the heard time really lags) bounded by the 20 ms re-anchoring plus a frame
    assert np.median(np.abs(d)) < FRAME_S, f"clocks apart by {np.median(np.abs(d)) * 1000:.2f} ms (median)"
    assert np.max(np.abs(d)) < 3 * FRAME_S, f"clocks apart by {np.max(np.abs(d)) * 1000:.2f} ms at worst"
    assert after["resyncs"] <= 1, f"the audio was re-anchored {after['resyncs']} times during steady play"
    rate, c0 = np.polyfit(w - w[0], d, 1)
    assert abs(c0 + rate * 60) < FRAME_S, f"drift {rate * 1e6:.1f} us/s: {abs(c0 + rate * 60) * 1000:.2f} ms at 60 s"
    print(f"\nlive clocks over {w[-1] - w[0]:.1f} s: max |audio - t| {np.max(np.abs(d)) * 1000:.2f} ms, "
          f"{np.mean(np.abs(d) < FRAME_S) * 100:.0f} % of samples within a frame, resyncs {after['resyncs']}, "
          f"drift {rate * 1e6:.1f} us/s (extrapolated to 60 s: {(c0 + rate * 60) * 1000:.2f} ms), "
          f"HRTF lag {after['lag'] * 1000:.2f} ms at {after['sampleRate']} Hz")
    assert seeked["resyncs"] == 1 and abs(seeked["audio"] - seeked["t"]) < FRAME_S
