"""Video with sound: `takigi render BUNDLE --video out.mp4 --start S --duration D --fps F`
(docs/music.md, "Video with sound").

The frames are takigi's frame path (takigi.view.render.render_frames: headless Chromium, a
frame a pure function of its time), the sound the offline audio path
(takigi.music.render.render_samples: the same OfflineAudioContext render as `--audio`, heard
from the same camera preset), normalised to `lufs` (EBU R128 -23 LUFS integrated by default)
over the span, muxed by Debian's ffmpeg into MP4: H.264 (libx264, CRF 20, preset medium,
yuv420p, one thread) and AAC-LC (ffmpeg's native encoder, 160 kb/s, 48 kHz stereo), with
`-fflags +bitexact` / `-flags +bitexact` so that no encoder version string or time stamp
enters the file and `+faststart` (the index first, for the web). With one encoder thread and
no wall-clock metadata two runs write the same bytes (tests/music/test_video.py).

Frame i is the scene at start + i / fps; the audio covers exactly n / fps seconds from start.
The file carries the comment "takigi render", so a rerun may replace it and any other file is
refused (takigi.atomic.check_output_file).
"""

from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
from pathlib import Path

from takigi.atomic import FileKind, check_output_file, write_bytes_atomic
from takigi.errors import InputError, TakigiError

MARK = b"takigi render"
X264 = ["-c:v", "libx264", "-preset", "medium", "-crf", "20", "-pix_fmt", "yuv420p", "-threads", "1",
        "-x264-params", "threads=1:lookahead-threads=1:sliced-threads=0"]
AAC = ["-c:a", "aac", "-b:a", "160k", "-ar", "48000", "-ac", "2"]
BITEXACT = ["-fflags", "+bitexact", "-flags:v", "+bitexact", "-flags:a", "+bitexact", "-map_metadata", "-1",
            "-metadata", "comment=takigi render", "-movflags", "+faststart"]


def _is_ours(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            head = f.read(1 << 20)
    except OSError:
        return False
    return head[4:8] == b"ftyp" and MARK in head


VIDEO_FILE = FileKind("rendered video", _is_ours)


def ffmpeg_path() -> str:
    exe = shutil.which("ffmpeg")
    if exe is None:
        raise InputError("Debian ffmpeg is not installed; `apt-get install -y ffmpeg` (`make test` does it)",
                         path="ffmpeg")
    return exe


def mux(frames_pattern: str, fps: float, wav: Path, out_tmp: Path) -> None:
    """ffmpeg: PNG frames + WAV -> MP4 (H.264 + AAC), deterministic settings (module docstring)."""
    cmd = [ffmpeg_path(), "-nostdin", "-y", "-loglevel", "error", "-framerate", repr(float(fps)), "-i", frames_pattern,
           "-i", str(wav), "-map", "0:v:0", "-map", "1:a:0", *X264, *AAC, *BITEXACT, "-f", "mp4", str(out_tmp)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise TakigiError(f"ffmpeg failed (exit {proc.returncode}): {proc.stderr.strip()[-1500:]}")


def render_video(bundle, out, start: float = 0.0, duration: float = 10.0, fps: float = 24.0, *,
                 width: int = 640, height: int = 360, camera: str | None = None, seed: int | None = None,
                 audio_seed: int | None = None, lufs: float = -23.0, score: dict | None = None,
                 wav_out=None, quiet: bool = False, **frame_kw) -> Path:
    """Write the MP4 of `duration` s from `start` at `fps` (see the module docstring); with
    `wav_out`, also the WAV of the same audio. `frame_kw` goes to render_frames."""
    from takigi.music import score as scorelib
    from takigi.music.loudness import normalise
    from takigi.music.render import DEFAULT_SEED, SAMPLE_RATE, bundle_score, render_samples
    from takigi.music.wav import AUDIO_FILE, write_wav
    from takigi.view.render import render_frames
    from takigi.view.server import check_bundle_dir

    bundle = check_bundle_dir(bundle)
    for name, v in (("--start", start), ("--duration", duration), ("--fps", fps)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise InputError(f"must be a finite number >= 0, got {v!r}", entry=name)
    if not 0 < fps <= 120:
        raise InputError(f"must be in (0, 120] frames per second, got {fps!r}", entry="--fps")
    n = int(round(duration * fps))
    if n < 1 or duration > 3600:
        raise InputError(f"must give at least one frame and at most an hour at --fps {fps:g}, got {duration!r} s",
                         entry="--duration")
    for name, v in (("--width", width), ("--height", height)):
        if not (isinstance(v, int) and v >= 16 and v % 2 == 0):
            raise InputError(f"must be an even integer >= 16 for H.264 4:2:0, got {v!r}", entry=name)
    ffmpeg_path()                                          # before the browser, not after the frames
    out = Path(out)
    if out.suffix.lower() != ".mp4":
        raise InputError("the video is written as MP4: name the file *.mp4", path=out)
    check_output_file(out, VIDEO_FILE, inputs=[bundle])
    if wav_out is not None:
        check_output_file(wav_out, AUDIO_FILE, inputs=[bundle])
    score = score if score is not None else bundle_score(bundle)
    if start >= scorelib.duration_s(score):
        # past the score's end the audio is silence, which cannot be normalised: say so
        raise InputError(f"starts after the score's end ({scorelib.duration_s(score):.3f} s)", entry="--start")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=out.parent) as tmp:
        tmp = Path(tmp)
        x = render_samples(bundle, float(start), n / fps, score=score,
                           seed=DEFAULT_SEED if audio_seed is None else audio_seed, camera=camera)
        x, _ = normalise(x, SAMPLE_RATE, float(lufs))
        wav = write_wav(tmp / "audio.wav", x, SAMPLE_RATE)
        times = [float(start) + i / fps for i in range(n)]
        paths = [tmp / f"frame_{i:05d}.png" for i in range(n)]
        render_frames(bundle, times, paths, width=width, height=height, camera=camera, seed=seed, quiet=quiet,
                      **frame_kw)
        mux(str(tmp / "frame_%05d.png"), fps, wav, tmp / "video.mp4")
        write_bytes_atomic(out, (tmp / "video.mp4").read_bytes())
        if wav_out is not None:
            Path(wav_out).parent.mkdir(parents=True, exist_ok=True)
            write_bytes_atomic(wav_out, wav.read_bytes())
    return out
