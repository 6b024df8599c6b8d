"""Offline hayashi audio (takigi.music.render through viewer/audio.html in headless Chromium):
the same bytes twice, and the drum strokes heard where the score puts them.

The onset detector is this test's own (an energy-flux detector, independent of the synthesis):
log energy in 10 ms windows every 1 ms; an onset where the energy rises by more than 9 dB
over 5 ms (the spectral-flux idea of Bello et al., "A tutorial on onset detection in music
signals", IEEE TSAP 2005, on the energy envelope), refined on the samples to the first one
above a tenth of the stroke's peak and 1.5x the previous 10 ms's peak (a ring still
sounding); 50 ms refractory. The window is longer than the lowest
drum period (the taiko body, ~6 ms) so a low tone's phase does not read as a new onset."""

from __future__ import annotations

import hashlib
import wave

import numpy as np
import pytest

from takigi.errors import InputError
from takigi.music import score as S
from takigi.music.default import default_score
from takigi.music.render import SAMPLE_RATE, render_audio, render_samples

TOL_S = 0.005


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """The audio page needs no scene: a bundle directory with a bundle.json is enough."""
    b = tmp_path_factory.mktemp("music") / "bundle"
    b.mkdir()
    (b / "bundle.json").write_text('{"format": "takigi-bundle"}')
    return b


@pytest.fixture(scope="module")
def score():
    return default_score()


def onsets(x: np.ndarray, sr: int, hop: int = 48, win: int = 480, rise_db: float = 9.0, lag: int = 5,
           floor_db: float = -50.0, refractory_s: float = 0.05) -> np.ndarray:
    """Onset times (s) of `x` ((frames, channels) or (frames,)); see the module docstring."""
    m = x.mean(axis=1) if x.ndim == 2 else x
    m = np.concatenate([np.zeros(win), m])                 # an onset at sample 0 still rises from silence
    n = (len(m) - win) // hop
    idx = np.arange(n)[:, None] * hop + np.arange(win)[None, :]
    e = 10 * np.log10(np.mean(m[idx] ** 2, axis=1) + 1e-12)
    flux = np.zeros(n)
    flux[lag:] = e[lag:] - e[:-lag]
    out, k = [], lag
    while k < n:
        if flux[k] > rise_db and e[k] > floor_db:
            a0, a1 = max(0, (k - lag) * hop), min(len(m), k * hop + win + int(0.01 * sr))
            seg = np.abs(m[a0:a1])
            prior = np.abs(m[max(0, a0 - int(0.01 * sr)):a0]).max(initial=0.0)   # the last stroke's ring
            out.append((a0 + int(np.argmax(seg > max(0.1 * seg.max(), 1.5 * prior))) - win) / sr)
            k += int(refractory_s * sr / hop)
        else:
            k += 1
    return np.array(out)


def test_onset_detector_finds_synthetic_clicks():
    """The detector itself, on decaying 160 Hz bursts at known times (no browser)."""
    sr, t = SAMPLE_RATE, np.arange(SAMPLE_RATE * 2) / SAMPLE_RATE
    x = np.zeros_like(t)
    for t0 in (0.0, 0.3137, 0.9, 1.25):
        d = np.clip(t - t0, 0, None)
        x += (t >= t0) * np.sin(2 * np.pi * 160 * d) * np.exp(-d / 0.08)
    got = onsets(x, sr)
    assert len(got) == 4 and np.max(np.abs(got - [0.0, 0.3137, 0.9, 1.25])) < 0.001


def test_same_bytes_twice(bundle, tmp_path, score):
    """All five instruments from the last bar of the ha into the kyu: bit-identical files."""
    start = S.beat_time(score, 12 * 8 + 4)
    a = render_audio(bundle, tmp_path / "a.wav", start, 3.0, score=score)
    b = render_audio(bundle, tmp_path / "b.wav", start, 3.0, score=score)
    assert hashlib.sha256(a.read_bytes()).digest() == hashlib.sha256(b.read_bytes()).digest()
    with wave.open(str(a)) as w:
        assert (w.getnchannels(), w.getframerate(), w.getsampwidth()) == (2, SAMPLE_RATE, 2)
        assert w.getnframes() == 3 * SAMPLE_RATE
        x = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
    assert np.sqrt(np.mean((x / 32768.0) ** 2)) > 0.01          # not silence
    # loudness normalised to EBU R128's -23 LUFS (measured by pyloudnorm on the file read back)
    from takigi.music.loudness import integrated_lufs
    assert abs(integrated_lufs(x.reshape(-1, 2) / 32768.0, SAMPLE_RATE) - (-23.0)) < 1.0
    assert np.abs(x).max() / 32768.0 <= 10 ** (-1 / 20) + 1e-4    # peak <= -1 dBFS
    # a rerun replaces takigi's own WAV; a file takigi did not write is refused
    other = tmp_path / "mine.wav"
    other.write_bytes(b"RIFF....WAVEsomeone else's")
    with pytest.raises(InputError, match="not a rendered WAV takigi wrote"):
        render_audio(bundle, other, start, 1.0, score=score)


def test_drum_onsets_on_the_score_grid(bundle, score):
    """Drums alone across the ha -> kyu change (tempo 82.9 -> 100.1 bpm, strokes on every
    half-beat): every stroke heard within 5 ms of its score time, and nothing else heard."""
    start, dur = S.beat_time(score, 12 * 8 + 4), 4.0
    x = render_samples(bundle, start, dur, score=score, only=list(S.DRUMS))
    want = np.array(sorted({round(e["t"] - start, 9) for e in S.timed_events(score)
                            if e["instrument"] in S.DRUMS and start <= e["t"] < start + dur - 0.05}))
    got = onsets(x, SAMPLE_RATE)
    got = got[got < dur - 0.05]
    assert len(want) >= 8
    err = np.array([np.min(np.abs(got - t)) for t in want])
    assert err.max() < TOL_S, f"strokes not heard within 5 ms: {want[err >= TOL_S]}"
    spurious = [g for g in got if np.min(np.abs(want - g)) >= TOL_S]
    assert not spurious, f"onsets heard off the score: {spurious}"


# where 90% of each voice's energy lies (5th..95th percentile of the power spectrum), as
# docs/music.md ("Synthesis") and viewer/src/audio/instruments.ts (SPECTRA) state them
SPECTRA = {("kotsuzumi", "pon"): (150, 600), ("kotsuzumi", "ta"): (400, 6000), ("otsuzumi", "kan"): (800, 8000),
           ("taiko", "ten"): (100, 8000), ("nohkan", "phrase"): (600, 5000), ("nohkan", "hishigi"): (2500, 4000),
           ("kakegoe", "yo"): (100, 4000), ("kakegoe", "ho"): (100, 4000), ("kakegoe", "iya"): (100, 4000),
           ("jiutai", "yowagin"): (90, 1200), ("jiutai", "tsuyogin"): (90, 1200)}


def _solo_score(inst: str, stroke: str) -> dict:
    ev = [{"instrument": inst, "stroke": stroke, "bar": 0, "beat": b,
           **({"duration_beats": 3.0} if inst in S.SUSTAINED else {})} for b in (1.0, 5.0)]
    return S.validate({"format": "takigi-score", "version": 1, "bars": 1, "grid": {"beats_per_bar": 8},
                       "tempo": [{"bar": 0, "bpm": 120}], "events": ev})


def test_each_voice_in_its_documented_spectrum(bundle):
    """Each voice alone (two strokes / phrases, one browser session): 90% of its energy inside
    its documented range, the drums ordered as the instruments are (pon low, kan high), the
    chorus's fundamental in its low register."""
    from takigi.music.render import render_many
    voices = list(SPECTRA)
    xs = render_many(bundle, [{"score": _solo_score(i, s), "start": 0.0, "duration": 4.0, "spatial": False}
                              for i, s in voices])
    bands = {}
    for v, x in zip(voices, xs):
        m = x.astype(np.float64).mean(axis=1)
        p = np.abs(np.fft.rfft(m)) ** 2
        f = np.fft.rfftfreq(len(m), 1 / SAMPLE_RATE)
        c = np.cumsum(p) / p.sum()
        bands[v] = (f[np.searchsorted(c, 0.05)], f[np.searchsorted(c, 0.95)], float(np.sum(f * p) / p.sum()))
        lo, hi = SPECTRA[v]
        assert lo <= bands[v][0] and bands[v][1] <= hi, f"{v}: 90% of the energy in {bands[v][:2]} Hz, not {lo}-{hi}"
    assert bands[("kotsuzumi", "pon")][2] < bands[("kotsuzumi", "ta")][2] < bands[("otsuzumi", "kan")][2]
    # the chorus chants in a male chorus's low register: its fundamental (autocorrelation, this
    # test's own) within the documented 98-196 Hz tones, widened by the vibrato's +-45 cents
    print("\n90% of the energy: " + "; ".join(f"{i} {s} {lo:.0f}-{hi:.0f} Hz" for (i, s), (lo, hi, _) in bands.items()))
    for stroke in ("yowagin", "tsuyogin"):
        f0 = median_f0(xs[voices.index(("jiutai", stroke))], SAMPLE_RATE)
        print(f"jiutai {stroke}: median fundamental {f0:.1f} Hz")
        assert 95 <= f0 <= 205, f"jiutai {stroke}: median fundamental {f0:.1f} Hz"


def median_f0(x: np.ndarray, sr: int, frame_s: float = 0.05, fmin: float = 85.0, fmax: float = 300.0) -> float:
    """The median fundamental (Hz) over the voiced 50 ms frames of `x`: the lag of the largest
    normalised autocorrelation in [1/fmax, 1/fmin] s, in frames above a tenth of the loudest's
    energy."""
    m = x.astype(np.float64).mean(axis=1) if x.ndim == 2 else x.astype(np.float64)
    n = int(frame_s * sr)
    frames = m[: len(m) // n * n].reshape(-1, n)
    e = (frames ** 2).sum(axis=1)
    lo, hi = int(sr / fmax), int(sr / fmin)
    f0 = []
    for fr in frames[e > 0.1 * e.max()]:
        fr = fr - fr.mean()
        ac = np.correlate(fr, fr, "full")[n - 1:]
        ac = ac / ac[0]
        f0.append(sr / (lo + int(np.argmax(ac[lo:hi + 1]))))
    return float(np.median(f0))
