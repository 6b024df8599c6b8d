"""Drum onsets of the whole default score, rendered offline (docs/music.md, "What is measured").

    .venv/bin/python bench/bench_music_onsets.py > bench/results/music_onsets.md

Renders the default score's drums alone (kotsuzumi, otsuzumi, taiko) from 0 to its end
through viewer/audio.html, finds the onsets with the detector of tests/music/test_audio.py,
and prints the matching against the score's stroke times, the render's wall time, and the
determinism check (a second render, compared sample for sample)."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from takigi.music import score as S  # noqa: E402
from takigi.music.default import default_score  # noqa: E402
from takigi.music.render import SAMPLE_RATE, render_samples  # noqa: E402
from tests.music.test_audio import onsets  # noqa: E402


def main() -> None:
    sc = default_score()
    dur = S.duration_s(sc)
    with tempfile.TemporaryDirectory() as d:
        b = Path(d) / "bundle"
        b.mkdir()
        (b / "bundle.json").write_text('{"format": "takigi-bundle"}')
        t0 = time.perf_counter()
        x = render_samples(b, 0.0, dur, score=sc, only=list(S.DRUMS))
        wall = time.perf_counter() - t0
        y = render_samples(b, 0.0, dur, score=sc, only=list(S.DRUMS))
    want = np.array(sorted({round(e["t"], 9) for e in S.timed_events(sc) if e["instrument"] in S.DRUMS}))
    want = want[want < dur - 0.05]
    got = onsets(x, SAMPLE_RATE)
    got = got[got < dur - 0.05]
    err = np.array([np.min(np.abs(got - t)) for t in want])
    spur = [g for g in got if np.min(np.abs(want - g)) >= 0.005]
    print("# Drum onsets of the default score (bench/bench_music_onsets.py)\n")
    print(f"score: {dur:.3f} s, {len(want)} distinct drum stroke times; rendered {len(x)} frames at {SAMPLE_RATE} Hz "
          f"in {wall:.1f} s wall (headless Chromium, OfflineAudioContext, this 2-core shared machine)\n")
    print(f"- onsets detected: {len(got)}; strokes matched within 5 ms: {int(np.sum(err < 0.005))} / {len(want)}")
    print(f"- |onset - score time|: median {1000 * np.median(err):.2f} ms, max {1000 * err.max():.2f} ms")
    print(f"- onsets off the score (>= 5 ms from every stroke): {len(spur)}")
    for t in want[err >= 0.005]:
        print(f"  - stroke at {t:.4f} s: nearest onset {1000 * np.min(np.abs(got - t)):.2f} ms away")
    print(f"- second render identical sample for sample: {bool(np.array_equal(x, y))}")


if __name__ == "__main__":
    main()
