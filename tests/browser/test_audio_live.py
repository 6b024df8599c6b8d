"""Live sound in the viewer (viewer/src/audio/live.ts, docs/music.md "Live playback"): it starts
only on a user gesture; while it plays the picture follows it (each frame's t is the heard
sound's time at the frame's instant) within one frame over 60 s; and the sound follows the
playback speed and stops on a pause.

Clock span: LIVE_S = 60 s of real playback at speed 1 (the audio device's clock and
performance.now() are two real clocks; a virtual clock driving both would compare a clock with
itself). The test's page script, not the viewer's clock code, measures both sides for every
frame drawn in the span: it wraps app.setTime (the loop sets each frame's t there, at the
frame's instant), and at that call reads the frame's t, performance.now() and the context's
getOutputTimestamp(), the context time heard at that instant being contextTime + (now -
performanceTime). What score time that context time sounds is read off the strokes as they were
started (schedule.ts's start time of each stroke's voice, plus the HRTF panner's delay): a
stroke of score time t_e started at context time a is heard at a + lag, so at one anchor the
score time heard at context time c is t_e + (c - a - lag). Asserted: every frame within 1/60 s
of the score time heard at its instant; t never steps back; its span within 1 % of the heard
span (LIVE_S: the picture runs at speed 1 of the sound, it does not freeze); one anchor through
the span (no re-anchoring while the sound leads). The sampling runs until the heard time has
advanced LIVE_S; nothing here waits on a deadline.

Starvation: a loaded machine starves the audio device now and then, and the sound falls
behind (heard later by the time lost, in steps of the device's 10 ms buffers; 50-700 ms a
minute were seen here). So that every run meets it, the test starves it itself: every
STALL_EVERY_S it stops chromium's audio service process (SIGSTOP, a child of this test's
browser) for STALL_S. While stopped the device does not report, and a report carried forward
claims sound that is not being played: a frame whose report is older than STALE_MS (the device
reports every 10 ms) is inside a stall, where the heard time lies between the report's context
time and the report carried forward; there the frame is asserted within 1/60 s of that interval.

Speed: at speed 2 the sound goes on (the master bus is not silent), re-anchored for the new rate; a line
fitted to (context time heard, performance time) has slope 2; the strokes scheduled then are
heard (their context time plus the HRTF delay, put through that line) at their score times
within a frame (median; every one within 3 frames). Paused, the master bus falls silent; played
again at speed 1, sound returns.

The chromium flag --autoplay-policy=user-gesture-required makes headless chromium refuse to
start audio without a gesture as a desktop browser does."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer

# under make test after the background build, which starves the audio device in a cold run's
# first minutes (tests/conftest.py, runs_in_real_time)
pytestmark = pytest.mark.realtime

LIVE_S = 60
STALL_S, STALL_EVERY_S, STALE_MS = 0.1, 3.0, 20.0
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


class _StarveAudio:
    """While open, every STALL_EVERY_S: chromium's audio service (a descendant of this process
    whose command line names audio.mojom.AudioService) stopped for STALL_S (SIGSTOP, SIGCONT)."""

    def __enter__(self):
        self.done, self.stops = threading.Event(), 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.thread.join()

    @staticmethod
    def _audio_services() -> list[int]:
        children: dict[int, list[int]] = {}
        for p in os.listdir("/proc"):
            try:
                stat = Path(f"/proc/{p}/stat").read_text()
                children.setdefault(int(stat[stat.rindex(")") + 2:].split()[1]), []).append(int(p))
            except (OSError, ValueError):
                continue
        found, todo = [], list(children.get(os.getpid(), []))
        while todo:
            p = todo.pop()
            todo += children.get(p, [])
            try:
                if b"audio.mojom.AudioService" in Path(f"/proc/{p}/cmdline").read_bytes():
                    found.append(p)
            except OSError:
                continue
        return found

    def _run(self):
        while not self.done.wait(STALL_EVERY_S):
            for pid in self._audio_services():
                try:
                    os.kill(pid, signal.SIGSTOP)
                    time.sleep(STALL_S)
                finally:
                    os.kill(pid, signal.SIGCONT)
                self.stops += 1


def _record_js(seconds: float) -> str:
    """Every frame's (t, performance.now(), contextTime, performanceTime), read at the loop's
    app.setTime call, from the first frame on the audio clock until the heard context time has
    advanced `seconds`; the strokes started; the re-anchorings before and after."""
    return ("(async () => { const A = window.takigi.audio, app = window.takigi.app, ctx = A.live.ctx;"
            " while (!A.state().last) await A.nextFrame();"
            " const rec = [], set = app.setTime;"
            " app.setTime = function (t) { const ms = performance.now(), ts = ctx.getOutputTimestamp();"
            "   rec.push([t, ms, ts.contextTime, ts.performanceTime]); return set.call(this, t); };"
            " const heard = () => { const ts = ctx.getOutputTimestamp(); return ts.contextTime + (performance.now() - ts.performanceTime) / 1000; };"
            " const h0 = heard(), r0 = A.state().resyncs;"
            f" while (heard() - h0 < {seconds}) await new Promise((r) => setTimeout(r, 250));"
            " delete app.setTime;"
            " return { rec, r0, r1: A.state().resyncs, scheduled: A.scheduled(), lag: A.state().lag }; })()")


def test_sound_starts_on_a_click_and_the_picture_follows_it(small_bundle):
    with ViewerServer(small_bundle) as srv, _StarveAudio() as starve:
        out = run_job({"url": _url(srv), "width": 160, "height": 90,
                       "args": ["--autoplay-policy=user-gesture-required"], "wait": "window.takigi.ready",
                       "steps": _start_steps() + [
                           {"expr": _record_js(LIVE_S)},
                           # a seek re-anchors the audio clock on the next frame
                           {"expr": "(window.takigi.app.setTime(30), window.takigi.audio.nextFrame())"},
                           {"expr": "window.takigi.audio.nextFrame()"}]},
                      timeout_s=600)
    assert not console_errors(out), console_errors(out)
    before, _, first, rec, _, seeked = out["results"]
    assert before["ctx"] == "none" and not before["running"]        # nothing sounds before the gesture
    assert first["state"] == "running"
    a = np.array(rec["rec"], dtype=float)
    t, ms, ctx_t, out_ms = a.T
    heard = ctx_t + (ms - out_ms) / 1000                            # context time heard at each frame's instant
    span_heard, span_wall = heard[-1] - heard[0], (ms[-1] - ms[0]) / 1000
    assert span_heard >= LIVE_S - 0.5 and len(a) >= 60, (span_heard, len(a))
    # the strokes started in the span: one anchor, so one offset between score and context time
    lag = rec["lag"]
    strokes = [e for e in rec["scheduled"] if heard[0] <= e["at"] + lag <= heard[-1]]
    assert len(strokes) >= 20, f"only {len(strokes)} strokes heard in {span_heard:.1f} s"
    assert rec["r1"] == rec["r0"] and len({e["seg"] for e in strokes}) == 1, \
        f"re-anchored while the sound led: resyncs {rec['r0']} -> {rec['r1']}"
    assert all(e["rate"] == 1 for e in strokes)
    shift = np.array([e["t"] - e["at"] - lag for e in strokes])    # score time - context time heard
    assert np.ptp(shift) < 1e-6, f"strokes of one anchor {np.ptp(shift) * 1000:.3f} ms apart"
    age = ms - out_ms                                               # ms since the device's report
    stale = age > STALE_MS                                          # the frame is inside a device stall
    d = t - (heard + shift[0])                                      # the frame's t - the score time heard
    # inside a stall the heard time lies in [the report's context time, the report carried forward]
    d_stale = np.where(stale, np.maximum(d, 0) + np.minimum(t - (ctx_t + shift[0]), 0), d)
    steps = np.diff((ctx_t - out_ms / 1000)) * 1000                 # the device's timestamp offset (ms)
    assert starve.stops >= LIVE_S / STALL_EVERY_S / 2, f"the audio service was stopped {starve.stops} times"
    print(f"\npicture vs sound over {span_heard:.1f} s heard ({span_wall:.1f} s wall, {len(a)} frames): "
          f"median |t - heard| {np.median(np.abs(d[~stale])) * 1000:.2f} ms, p99 {np.percentile(np.abs(d[~stale]), 99) * 1000:.2f} ms, "
          f"max {np.max(np.abs(d[~stale])) * 1000:.2f} ms; {int(np.sum(stale))} frames inside a stall, there "
          f"max {np.max(np.abs(d_stale[stale]), initial=0) * 1000:.2f} ms off the interval "
          f"({np.max(np.abs(d[stale]), initial=0) * 1000:.2f} ms off the report carried forward); "
          f"t span / heard span {(t[-1] - t[0]) / span_heard:.4f}, / wall span {(t[-1] - t[0]) / span_wall:.4f}; "
          f"frames held {int(np.sum(np.diff(t) == 0))}; device lost {-np.sum(steps[steps < -5]):.0f} ms in "
          f"{int(np.sum(steps < -5))} steps, {int(np.sum(steps > 5))} steps up ({starve.stops} stops); resyncs {rec['r1']}; "
          f"HRTF lag {lag * 1000:.2f} ms; {len(strokes)} strokes")
    assert np.all(np.diff(t) >= 0), f"t stepped back by {-np.min(np.diff(t)) * 1000:.3f} ms"
    assert np.max(np.abs(d_stale)) < FRAME_S, \
        f"a frame {np.max(np.abs(d_stale)) * 1000:.2f} ms off the sound heard at its instant ({np.mean(np.abs(d_stale) >= FRAME_S) * 100:.1f} % of frames)"
    assert abs((t[-1] - t[0]) / span_heard - 1) < 0.01, f"t ran {t[-1] - t[0]:.2f} s in {span_heard:.2f} s of sound"
    assert seeked["resyncs"] >= rec["r1"] + 1 and abs(seeked["audio"] - seeked["t"]) < FRAME_S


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
