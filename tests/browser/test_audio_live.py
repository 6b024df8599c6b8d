"""Live sound in the viewer (viewer/src/audio/live.ts, docs/music.md "Live playback"): it starts
only on a user gesture; the audio clock (the AudioContext's heard time mapped to performance
time) agrees with the performance clock (the viewer's t, advanced by the frames'
performance.now() steps) within one frame over 60 s; and the sound follows the playback speed
and stops on a pause.

Clock span: LIVE_S = 60 s of real playback at speed 1 (the audio device's clock and
performance.now() are two real clocks, so their drift needs real seconds; a virtual clock
driving both would compare a clock with itself), both clocks sampled every SAMPLE_S
(window.takigi.audio.sample(): the viewer's clock is the last frame's t carried forward at its
rate, so a sample need not wait for a frame, which SwiftShader draws at seconds each on a
loaded machine). Asserted: the median difference within 1/60 s, three quarters of the samples
within 1/60 s, every sample within 6 frames (a gross error: the mapping broken), and, where
the span ran on one anchor, the drift of a line fitted to the differences within 1/60 s over
the span. On the loaded 2-core build machine (load 12-18 with three busy loops beside) the
samples were 0.2-0.8 ms apart but for stretches where the audio thread starved: the context's
time falls behind the performance clock, by 5-47 ms before the 20 ms
re-anchoring takes over, 4-12 times a minute; over such a span a fitted line measures the
starvation (-0.27 ms/s once), not the clocks, so the drift is asserted only without
re-anchoring, and the re-anchorings are bounded only against a loop (one per 2 s). The
sampling runs a fixed number of samples; nothing here waits on a deadline.

Speed: at speed 2 the sound goes on (the master bus is not silent), re-anchored for the new rate; a line
fitted to (context time heard, performance time) has slope 2; the strokes scheduled then are
heard (their context time plus the HRTF delay, put through that line) at their score times
within a frame (median; every one within 3 frames: a starved audio thread lags until the
re-anchoring, 31 ms once on the loaded machine). Paused, the master bus falls silent; played
again at speed 1, sound returns.

The chromium flag --autoplay-policy=user-gesture-required makes headless chromium refuse to
start audio without a gesture as a desktop browser does."""

from __future__ import annotations

import numpy as np
import pytest

from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer

LIVE_S, SAMPLE_S = 60, 0.5
FAST_S, FAST_SAMPLE_S, SPEED = 6, 0.25, 2.0
FRAME_S = 1 / 60


@pytest.fixture(scope="module")
def small_bundle(tmp_path_factory):
    from tests.browser.fixture_bundle import build_fixture_bundle
    return build_fixture_bundle(tmp_path_factory.mktemp("audio_live") / "bundle")


def _sample_js(n: int, every_ms: int) -> str:
    """n samples of both clocks and the master bus's level, every_ms apart."""
    return (f"(async () => {{ const a = window.takigi.audio, out = [];"
            f" for (let i = 0; i < {n}; i++) {{ await new Promise((r) => setTimeout(r, {every_ms}));"
            f" const s = a.sample(); if (s) out.push({{...s, level: a.level()}}); }} return out; }})()")


def _frames(k: int) -> str:
    """Wait for k frames of the viewer (k ticks of the live audio)."""
    return f"(async () => {{ let s; for (let i = 0; i < {k}; i++) s = await window.takigi.audio.nextFrame(); return s; }})()"


def _start_steps() -> list[dict]:
    return [{"expr": "new Promise((r) => setTimeout(r, 500)).then(() => window.takigi.audio.state())"},
            {"click": "#takigi-sound"},
            {"expr": "window.takigi.audio.live.start().then(() => window.takigi.audio.nextFrame())"}]


def _url(srv) -> str:
    return f"{srv.url}index.html?w=160&h=90&gui=0&xr=0&quality=minimal"


def test_sound_starts_on_a_click_and_follows_the_clock(small_bundle):
    n = int(LIVE_S / SAMPLE_S)
    with ViewerServer(small_bundle) as srv:
        out = run_job({"url": _url(srv), "width": 160, "height": 90,
                       "args": ["--autoplay-policy=user-gesture-required"], "wait": "window.takigi.ready",
                       "steps": _start_steps() + [
                           {"expr": _sample_js(n, int(SAMPLE_S * 1000))},
                           {"expr": "window.takigi.audio.state()"},
                           # a seek re-anchors the audio clock on the next frame
                           {"expr": "(window.takigi.app.setTime(30), window.takigi.audio.nextFrame())"},
                           {"expr": "window.takigi.audio.nextFrame()"}]},
                      timeout_s=600)
    assert not console_errors(out), console_errors(out)
    before, _, first, samples, after, _, seeked = out["results"]
    assert before["ctx"] == "none" and not before["running"]        # nothing sounds before the gesture
    assert first["state"] == "running"
    t = np.array([s["t"] for s in samples])
    d = np.array([s["audio"] - s["t"] for s in samples])
    w = np.array([s["wallMs"] for s in samples]) / 1000
    assert len(samples) >= n - 1 and t[-1] - t[0] > 0.8 * (LIVE_S - SAMPLE_S), "the performance clock did not run"
    assert w[-1] - w[0] > 0.95 * (LIVE_S - SAMPLE_S), f"sampled over {w[-1] - w[0]:.1f} s only"
    rate, c0 = np.polyfit(w - w[0], d, 1)
    span = w[-1] - w[0]
    print(f"\nlive clocks over {span:.1f} s: median |audio - t| {np.median(np.abs(d)) * 1000:.2f} ms, p90 "
          f"{np.percentile(np.abs(d), 90) * 1000:.2f} ms, max {np.max(np.abs(d)) * 1000:.2f} ms, "
          f"{np.mean(np.abs(d) < FRAME_S) * 100:.0f} % of samples within a frame, resyncs {after['resyncs']}, "
          f"drift {rate * 1e6:.1f} us/s ({rate * span * 1000:.2f} ms over the span), "
          f"HRTF lag {after['lag'] * 1000:.2f} ms at {after['sampleRate']} Hz")
    # typical agreement within a frame; isolated excursions (the audio thread starved on a loaded
    # machine: the heard time really lags) bounded by the 20 ms re-anchoring plus a frame
    assert np.median(np.abs(d)) < FRAME_S, f"clocks apart by {np.median(np.abs(d)) * 1000:.2f} ms (median)"
    assert np.mean(np.abs(d) < FRAME_S) >= 0.75, f"{np.mean(np.abs(d) < FRAME_S) * 100:.0f} % of samples within a frame"
    assert np.max(np.abs(d)) < 6 * FRAME_S, f"clocks apart by {np.max(np.abs(d)) * 1000:.2f} ms at worst"
    # a starved audio thread (the heard time really lagging by > 20 ms) re-anchors, by design: on
    # the loaded machine 4-12 times a minute; a re-anchoring loop (every frame or tick) is a bug
    assert after["resyncs"] <= LIVE_S / 2, f"the audio was re-anchored {after['resyncs']} times in {span:.0f} s"
    if after["resyncs"] == 0:         # one anchor for the whole span: its drift is the clocks' own
        assert abs(rate * span) < FRAME_S, f"drift {rate * 1e6:.1f} us/s: {rate * span * 1000:.2f} ms over {span:.0f} s"
    assert seeked["resyncs"] >= after["resyncs"] + 1 and abs(seeked["audio"] - seeked["t"]) < FRAME_S


def test_sound_follows_the_speed_and_stops_on_pause(small_bundle):
    n = int(FAST_S / FAST_SAMPLE_S)
    pb = "window.takigi.playback"
    with ViewerServer(small_bundle) as srv:
        out = run_job({"url": _url(srv), "width": 160, "height": 90,
                       "args": ["--autoplay-policy=user-gesture-required"], "wait": "window.takigi.ready",
                       "steps": _start_steps() + [
                           # from t = 30 s (the ha: strokes every half-beat); the first sync at speed 1
                           {"expr": f"(window.takigi.app.setTime(30), {_frames(3)})"},
                           {"expr": _sample_js(4, 250)},
                           {"expr": f"({pb}.speed = {SPEED}, {_frames(3)})"},
                           {"expr": _sample_js(n, int(FAST_SAMPLE_S * 1000))},
                           {"expr": "window.takigi.audio.scheduled()"},
                           {"expr": "window.takigi.audio.state()"},
                           {"expr": f"({pb}.paused = true, {_frames(3)}).then(() => new Promise((r) => setTimeout(r, 400)))"
                                    ".then(() => [window.takigi.audio.level(), window.takigi.audio.state()])"},
                           {"expr": f"({pb}.paused = false, {pb}.speed = 1, {_frames(3)})"},
                           {"expr": _sample_js(8, 250)}]},
                      timeout_s=600)
    assert not console_errors(out), console_errors(out)
    _, _, _, _, slow, _, fast, scheduled, state, (paused_level, paused_state), _, again = out["results"]
    assert slow and max(s["level"] for s in slow) > 1e-4, "no sound at speed 1"
    assert fast and all(s["rate"] == SPEED for s in fast)
    # the sound goes on at speed 2, re-anchored once for the new rate
    assert np.mean([s["level"] > 1e-4 for s in fast]) > 0.5, [s["level"] for s in fast]
    assert fast[-1]["resyncs"] >= slow[-1]["resyncs"] + 1, (slow[-1]["resyncs"], fast[-1]["resyncs"])
    # the performance clock runs twice as fast as the context's heard time, and the audio clock
    # follows it within a frame (median)
    heard = np.array([s["heard"] for s in fast])
    t = np.array([s["t"] for s in fast])
    slope, icpt = np.polyfit(heard, t, 1)
    assert abs(slope - SPEED) < 0.05 * SPEED, f"performance seconds per context second {slope:.3f}, not {SPEED}"
    d = np.array([s["audio"] - s["t"] for s in fast])
    assert np.median(np.abs(d)) < FRAME_S, f"clocks apart by {np.median(np.abs(d)) * 1000:.2f} ms (median) at speed 2"
    # every stroke scheduled inside the fast span is heard when the performance clock reaches it
    lag = state["lag"]
    inside = [e for e in scheduled if e["rate"] == SPEED and t[0] <= e["t"] <= t[-1]]
    assert len(inside) >= 8, f"only {len(inside)} strokes scheduled in {t[-1] - t[0]:.1f} s of performance"
    err = np.abs([icpt + slope * (e["at"] + lag) - e["t"] for e in inside])
    # typically within a frame; a starved audio thread lags until the 20 ms re-anchoring (as above)
    assert np.median(err) < FRAME_S, f"strokes heard {np.median(err) * 1000:.2f} ms off their score time (median)"
    assert np.max(err) < 3 * FRAME_S, f"strokes heard {np.max(err) * 1000:.2f} ms off their score time at worst"
    # paused: silence (the scheduled sounds faded out), the context itself still running
    assert paused_level < 1e-6 and paused_state["running"], (paused_level, paused_state)
    assert max(s["level"] for s in again) > 1e-4 and all(s["rate"] == 1 for s in again)
    print(f"\nspeed {SPEED}: {slope:.3f} performance s per context s, median |audio - t| "
          f"{np.median(np.abs(d)) * 1000:.2f} ms, {len(inside)} strokes heard within "
          f"{np.max(err) * 1000:.2f} ms (median {np.median(err) * 1000:.2f} ms) of their score time; "
          f"paused level {paused_level:.1e}")
