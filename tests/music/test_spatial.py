"""The fire's crackle and the HRTF placement (viewer/src/audio/crackle.ts, spatial.ts, through
takigi.music.render in headless Chromium; docs/music.md "Fire crackle", "Spatial sound").

- crackle: its spectrum in its documented range; its pop rate follows the fire's flicker
  (pops counted from the rendered samples by this test's own peak picker, against a flicker
  that steps from 0.5 to 1.5 half-way: the rate lambda = 5 s^-1 * s^2 gives 9x as many pops);
- placement: the listener at an audience seat facing the stage, a fire on the listener's left
  is louder in the left channel (ILD > 3 dB), turned round (facing away) it is louder in the
  right; the taiko (the audience's left end of the ato-za) reaches the left ear first (the
  interaural delay's sign, by cross-correlation of the two channels) from a seat in front,
  and the right ear first from a seat west of it.
- the viewer's port of timed_events (score.ts) gives Python's times, and its default score
  is takigi.music.default's."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from takigi.errors import InputError
from takigi.music import score as S
from takigi.music.default import default_score
from takigi.music.render import SAMPLE_RATE, render_many, scene_audio

ROOT = Path(__file__).resolve().parents[2]
FIRE = [-4.0, 1.36, 6.0]        # on the left of a listener at (0, 1.2, 10) facing the stage (-Z)
SEAT = {"eye": [0.0, 1.2, 10.0], "target": [0.0, 1.5, 0.0]}


def _ts_const(name: str):
    src = (ROOT / "viewer/src/audio/crackle.ts").read_text()
    m = re.search(rf"export const {name}(?::[^=]+)? = ([^;]+);", src)
    return json.loads(m.group(1))


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """bundle.json with the default stage's dimensions, one bonfire, and its flicker: 0.5 for
    5 s, then 1.5 for 5 s (lights/fire.json, the documented format)."""
    b = tmp_path_factory.mktemp("spatial") / "bundle"
    (b / "lights").mkdir(parents=True)
    sig = [0.5] * 300 + [1.5] * 300
    (b / "lights/fire.json").write_text(json.dumps({"format": "takigi.fire", "version": 1, "sample_rate_hz": 60.0,
                                                    "loop_s": 10.0, "n_samples": 600,
                                                    "fires": [{"name": "left", "position_m": FIRE, "signal": sig}]}))
    (b / "bundle.json").write_text(json.dumps({
        "format": "takigi-bundle",
        "stage": {"span_m": 5.91, "floor_height_m": 0.9, "dimensions": {"span_m": 5.91, "floor_height_m": 0.9,
                                                                          "atoza_depth_m": 2.4}},
        "bonfires": {"fires": [{"name": "left", "flame_center_m": FIRE, "fire_index": 0}]},
        "lights": {"fire": {"path": "lights/fire.json"}},
        "cameras": [{"name": "seat", "position_m": SEAT["eye"], "target_m": SEAT["target"]}],
        "default_camera": "seat"}))
    return b


def _empty_score():
    return S.validate({"format": "takigi-score", "version": 1, "bars": 8, "grid": {"beats_per_bar": 8},
                       "tempo": [{"bar": 0, "bpm": 60}], "events": []})


def _scene(bundle, eye, target):
    sc = scene_audio(bundle)
    sc["spatial"] = {**sc["spatial"], "eye": eye, "target": target}
    return sc


def pop_times(x: np.ndarray, sr: int, win_s: float = 0.001, thresh: float = 0.012, refractory_s: float = 0.006):
    """Onsets of short bursts: 1 ms peak envelope above `thresh` (the smallest pop after the
    mix gains peaks near 0.018, the hiss at s = 1.5 below 0.01), rising from below it."""
    m = np.abs(x.mean(axis=1) if x.ndim == 2 else x)
    w = int(win_s * sr)
    env = m[: len(m) // w * w].reshape(-1, w).max(axis=1)
    out, last = [], -1e9
    for k in range(1, len(env)):
        if env[k] > thresh >= env[k - 1] and (k * w) / sr - last > refractory_s:
            last = k * w / sr
            out.append(last)
    return np.array(out)


def test_crackle_spectrum_and_rate_follow_the_flicker(bundle):
    sc = scene_audio(bundle)
    steady = {**sc, "flicker": {**sc["flicker"], "signals": [[1.0] * 600]}}
    x_step, x_one = render_many(bundle, [
        {"score": _empty_score(), "start": 0.0, "duration": 10.0, "only": ["crackle"], "spatial": False, "scene": sc},
        {"score": _empty_score(), "start": 0.0, "duration": 4.0, "only": ["crackle"], "spatial": False,
         "scene": steady}])
    # spectrum: 90 % of the energy inside CRACKLE_SPECTRUM (the crackle alone, flicker 1)
    m = x_one.astype(np.float64).mean(axis=1)
    p = np.abs(np.fft.rfft(m)) ** 2
    f = np.fft.rfftfreq(len(m), 1 / SAMPLE_RATE)
    c = np.cumsum(p) / p.sum()
    lo, hi = f[np.searchsorted(c, 0.05)], f[np.searchsorted(c, 0.95)]
    want = _ts_const("CRACKLE_SPECTRUM")
    assert want[0] <= lo and hi <= want[1], f"crackle: 90% of the energy in {lo:.0f}-{hi:.0f} Hz, not {want}"
    # rate: lambda = CRACKLE_RATE_HZ * s^2 -> 1.25 / s at s = 0.5, 11.25 / s at s = 1.5
    pt = pop_times(x_step, SAMPLE_RATE)
    n0, n1 = np.sum(pt < 5.0), np.sum(pt >= 5.0)
    rate = _ts_const("CRACKLE_RATE_HZ")
    assert n1 > 4 * max(n0, 1), f"pops {n0} at s = 0.5 vs {n1} at s = 1.5 (expected ~1:9)"
    assert 0.4 * rate * 1.5 ** 2 * 5 < n1 < 1.3 * rate * 1.5 ** 2 * 5, f"{n1} pops in 5 s at s = 1.5"
    print(f"\ncrackle: 90% energy {lo:.0f}-{hi:.0f} Hz; pops heard {n0} (s = 0.5) / {n1} (s = 1.5) in 5 s each")


def _lag_samples(x: np.ndarray, max_lag: int = 40) -> int:
    """The lag (samples) of the right channel behind the left maximising their correlation:
    > 0: the left ear hears it first."""
    a, b = x[:, 0].astype(np.float64), x[:, 1].astype(np.float64)
    lags = np.arange(-max_lag, max_lag + 1)
    cc = [np.dot(a[max_lag:-max_lag], np.roll(b, -k)[max_lag:-max_lag]) for k in lags]
    return int(lags[int(np.argmax(cc))])


def _chorus_score():
    return S.validate({"format": "takigi-score", "version": 1, "bars": 1, "grid": {"beats_per_bar": 8},
                       "tempo": [{"bar": 0, "bpm": 120}],
                       "events": [{"instrument": "jiutai", "stroke": "yowagin", "bar": 0, "beat": 1.0,
                                   "duration_beats": 6.0}]})


def test_chorus_heard_from_the_jiutai_za(bundle):
    """The chorus at the jiutai-za (east of the main stage, x > span/2), heard from the main
    stage's centre at a standing performer's head: on the right facing the ato-za (-Z), on the
    left turned round to the audience (+Z) (interaural level differences of the rendered
    samples; the chant's energy lies mostly below 1 kHz, where the head shadows little, so the
    test listens from where the chorus is at 90 degrees, not from an audience seat at 20-50)."""
    sc = _chorus_score()
    eye = [0.0, 1.9, 0.5]
    rear, audience = render_many(bundle, [
        {"score": sc, "start": 0.0, "duration": 3.0, "only": ["jiutai"], "scene": _scene(bundle, eye, [0.0, 1.9, -5.0])},
        {"score": sc, "start": 0.0, "duration": 3.0, "only": ["jiutai"], "scene": _scene(bundle, eye, [0.0, 1.9, 6.0])}])
    rms = lambda x: np.sqrt(np.mean(x.astype(np.float64) ** 2, axis=0))  # noqa: E731
    ild_rear, ild_aud = (20 * np.log10(rms(x)[0] / rms(x)[1]) for x in (rear, audience))
    assert rms(rear).mean() > 1e-3
    assert ild_rear < -2.0, f"facing the ato-za, the jiutai-za is on the right: L - R = {ild_rear:.1f} dB"
    assert ild_aud > 2.0, f"facing the audience, the jiutai-za is on the left: L - R = {ild_aud:.1f} dB"
    print(f"\nchorus ILD L - R from the stage centre: {ild_rear:+.1f} dB facing the ato-za, "
          f"{ild_aud:+.1f} dB facing the audience")


def test_left_fire_louder_left_and_drums_delay_by_side(bundle):
    score = default_score()
    t_ha = S.beat_time(score, 10 * 8)                      # the taiko plays in the ha
    left = [r for r in ({"score": _empty_score(), "start": 6.0, "duration": 3.0, "only": ["crackle"],
                         "scene": _scene(bundle, SEAT["eye"], SEAT["target"])},
                        {"score": _empty_score(), "start": 6.0, "duration": 3.0, "only": ["crackle"],
                         "scene": _scene(bundle, SEAT["eye"], [0.0, 1.5, 20.0])},     # turned round
                        {"score": score, "start": t_ha, "duration": 4.0, "only": ["taiko"],
                         "scene": _scene(bundle, [0.0, 1.5, 2.0], [0.0, 1.5, -4.0])},
                        {"score": score, "start": t_ha, "duration": 4.0, "only": ["taiko"],
                         "scene": _scene(bundle, [-5.0, 1.5, 2.0], [-5.0, 1.5, -4.0])})]
    facing, away, taiko_front, taiko_west = render_many(bundle, left)
    ild = lambda x: 20 * np.log10(np.sqrt(np.mean(x[:, 0] ** 2)) / np.sqrt(np.mean(x[:, 1] ** 2)))  # noqa: E731
    assert ild(facing) > 3.0, f"the fire on the left: L - R = {ild(facing):.1f} dB"
    assert ild(away) < -3.0, f"turned round, the fire is on the right: L - R = {ild(away):.1f} dB"
    lf, lw = _lag_samples(taiko_front), _lag_samples(taiko_west)
    assert np.sqrt(np.mean(taiko_front ** 2)) > 1e-3
    assert lf > 0, f"taiko on the left: the left ear should lead, lag {lf} samples"
    assert lw < 0, f"from west of the taiko the right ear should lead, lag {lw} samples"
    print(f"\nILD fire left {ild(facing):+.1f} dB, turned round {ild(away):+.1f} dB; "
          f"taiko ITD {lf / SAMPLE_RATE * 1e6:+.0f} us (front), {lw / SAMPLE_RATE * 1e6:+.0f} us (west)")


def test_viewer_score_port_matches_python(bundle):
    """score.ts's timed_events on the default score (default_score.json) = Python's."""
    from takigi.view.browser import run_job
    from takigi.view.server import ViewerServer
    shipped = json.loads((ROOT / "viewer/src/audio/default_score.json").read_text())
    assert shipped == json.loads(json.dumps(default_score())), "viewer/src/audio/default_score.json is stale"
    with ViewerServer(bundle) as srv:
        out = run_job({"url": f"{srv.url}audio.html", "wait": "window.takigiAudio.ready",
                       "steps": [{"expr": f"window.takigiAudio.timedEvents({json.dumps(shipped)})"}]})
    ts, py = out["results"][0], S.timed_events(default_score())
    assert [(e["instrument"], e["stroke"]) for e in ts] == [(e["instrument"], e["stroke"]) for e in py]
    assert np.max(np.abs([a["t"] - b["t"] for a, b in zip(ts, py)])) < 1e-12
    assert np.max(np.abs([a["dur"] - b["dur"] for a, b in zip(ts, py)])) < 1e-12


def test_unknown_solo_is_refused(bundle):
    with pytest.raises(InputError, match="crackle"):
        render_many(bundle, [{"score": _empty_score(), "start": 0.0, "duration": 1.0, "only": ["sho"]}])
