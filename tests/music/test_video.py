"""`takigi render BUNDLE --video out.mp4` (takigi.music.video, docs/music.md "Video with sound"):
a tiny span (1 s at 8 fps, 160 x 90) of the small fixture bundle: ffprobe sees one H.264 and
one AAC stream of the right durations, the decoded audio is the WAV path's audio (the same
span rendered by `--audio` on its own: correlation > 0.98, level within 0.5 dB, no lag; AAC is
lossy), loudness at the target, and ffmpeg with takigi's settings writes the same bytes twice
from the same frames and WAV. Skipped where ffmpeg is missing (scripts/test-setup.sh installs it)."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import wave

import numpy as np
import pytest

from takigi.errors import InputError

pytestmark = pytest.mark.skipif(shutil.which("ffmpeg") is None or shutil.which("ffprobe") is None,
                                reason="Debian ffmpeg is not installed (scripts/test-setup.sh installs it)")
START, DUR, FPS, W, H = 60.0, 1.0, 8.0, 160, 90


@pytest.fixture(scope="module")
def small_bundle(tmp_path_factory):
    from tests.browser.fixture_bundle import build_fixture_bundle
    return build_fixture_bundle(tmp_path_factory.mktemp("video") / "bundle")


def _decode(mp4, sr=48000) -> np.ndarray:
    raw = subprocess.run(["ffmpeg", "-nostdin", "-loglevel", "error", "-i", str(mp4), "-map", "0:a:0", "-f", "f32le",
                          "-ac", "2", "-ar", str(sr), "-"], capture_output=True, check=True).stdout
    return np.frombuffer(raw, dtype="<f4").reshape(-1, 2)


def _wav(path) -> np.ndarray:
    with wave.open(str(path)) as w:
        return np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").reshape(-1, 2) / 32768.0


def test_video_with_sound(small_bundle, tmp_path):
    from takigi.music.loudness import integrated_lufs
    from takigi.music.render import render_audio
    from takigi.music.video import render_video
    out = render_video(small_bundle, tmp_path / "v.mp4", START, DUR, FPS, width=W, height=H, quiet=True)
    probe = json.loads(subprocess.run(["ffprobe", "-v", "error", "-show_streams", "-show_format", "-of", "json",
                                       str(out)], capture_output=True, text=True, check=True).stdout)
    streams = probe["streams"]
    assert sorted(s["codec_type"] for s in streams) == ["audio", "video"]
    v = next(s for s in streams if s["codec_type"] == "video")
    a = next(s for s in streams if s["codec_type"] == "audio")
    assert (v["codec_name"], v["width"], v["height"], int(v["nb_frames"])) == ("h264", W, H, int(DUR * FPS))
    assert abs(float(v["duration"]) - DUR) < 1e-6
    assert a["codec_name"] == "aac" and int(a["sample_rate"]) == 48000 and a["channels"] == 2
    assert abs(float(a["duration"]) - DUR) < 0.025             # AAC frames of 1024 samples (21 ms)
    assert probe["format"]["tags"].get("comment") == "takigi render"
    # the decoded sound is the WAV path's sound
    wav = render_audio(small_bundle, tmp_path / "a.wav", START, DUR)
    x, y = _wav(wav), _decode(out)
    n = min(len(x), len(y))
    assert n > 0.97 * DUR * 48000
    x, y = x[:n].mean(axis=1), y[:n].mean(axis=1)
    lags = np.arange(-48, 49)
    cc = [np.dot(x[48:-48], np.roll(y, -k)[48:-48]) for k in lags]
    assert lags[int(np.argmax(cc))] == 0, "the video's sound is shifted against the WAV"
    corr = np.dot(x, y) / np.sqrt(np.dot(x, x) * np.dot(y, y))
    assert corr > 0.98, f"decoded AAC vs WAV: correlation {corr:.4f}"
    assert abs(20 * np.log10(np.std(y) / np.std(x))) < 0.5
    assert abs(integrated_lufs(_decode(out)[:n], 48000) - (-23.0)) < 1.0
    # a rerun replaces takigi's own MP4; any other file is refused
    other = tmp_path / "home.mp4"
    other.write_bytes(b"\0\0\0\x18ftypisomsomeone else's")
    with pytest.raises(InputError, match="not a rendered video takigi wrote"):
        render_video(small_bundle, other, START, DUR, FPS, width=W, height=H, quiet=True)


def test_mux_same_bytes_twice(tmp_path):
    """ffmpeg with takigi's pinned settings (one x264 thread, bitexact flags, no metadata but the
    mark): the same frames and WAV give the same MP4 bytes."""
    from PIL import Image
    from takigi.music.video import mux
    from takigi.music.wav import write_wav
    rng = np.random.default_rng(0)
    for i in range(6):
        Image.fromarray(rng.integers(0, 255, (90, 160, 3), dtype=np.uint8)).save(tmp_path / f"f_{i:05d}.png")
    write_wav(tmp_path / "a.wav", 0.1 * rng.standard_normal((36000, 2)), 48000)
    digests = []
    for k in range(2):
        mux(str(tmp_path / "f_%05d.png"), 8.0, tmp_path / "a.wav", tmp_path / f"m{k}.mp4")
        digests.append(hashlib.sha256((tmp_path / f"m{k}.mp4").read_bytes()).hexdigest())
    assert digests[0] == digests[1]


@pytest.mark.parametrize("kw, match", [({"width": 161}, "even integer"), ({"fps": 0.0}, "frames per second"),
                                       ({"duration": 0.01}, "at least one frame"), ({"start": 500.0}, "score's end")])
def test_bad_video_options_fail_before_the_browser(tmp_path, kw, match):
    from takigi.music.video import render_video
    b = tmp_path / "b"
    b.mkdir()
    (b / "bundle.json").write_text('{"format": "takigi-bundle"}')
    args = {"start": 0.0, "duration": 1.0, "fps": 8.0, "width": 160, "height": 90, **kw}
    with pytest.raises(InputError, match=match):
        render_video(b, tmp_path / "v.mp4", args.pop("start"), args.pop("duration"), args.pop("fps"), quiet=True,
                     **args)
    with pytest.raises(InputError, match="mp4"):
        render_video(b, tmp_path / "v.avi", 0.0, 1.0, 8.0, width=160, height=90)
