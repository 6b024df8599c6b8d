"""Offline audio of a score through the viewer's Web Audio synthesis (docs/music.md).

`render_audio(bundle, out, start, duration)` serves the viewer, opens its audio page
(viewer/audio.html: no scene, only the audio graph) in headless Chromium, renders the score's
events in [start, start + duration) with an OfflineAudioContext and writes a 16-bit stereo
WAV. The samples depend only on (score, start, duration, seed, sample rate): the graph's noise
comes from a seeded generator (viewer/src/audio/rng.ts) and nothing reads a clock.

The score is `score` (a validated dict, takigi.music.score.load), else the bundle's
`score.json` where it has one, else the default score (takigi.music.default).

Placement (docs/music.md, "Spatial sound"): by default each instrument and each fire's crackle
is an HRTF source where it is in the bundle (viewer/src/audio/spatial.ts places them from
bundle.json's stage and bonfires), heard from a camera preset (`camera`, default the bundle's
default_camera; LISTENER where the bundle has none); `spatial=False` gives the stereo stand-in.
"""

from __future__ import annotations

import base64
import json
import logging
import math
from pathlib import Path

import numpy as np

from takigi.atomic import check_output_file
from takigi.errors import InputError, TakigiError
from takigi.music import score as scorelib
from takigi.music.loudness import TARGET_LUFS, normalise
from takigi.music.wav import AUDIO_FILE, write_wav
from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer, check_bundle_dir

SAMPLE_RATE = 48000
CHUNK_FRAMES = 1 << 19          # frames per read-back (4 MiB of float32 stereo)
STALL_S = 120.0                 # no progress for this long (page.ts: no step, no second of audio): a stall
ATTEMPTS = 3                    # browsers tried before a stall is reported
# the page loads the HRTF database with a realtime AudioContext first (page.ts hrtfReady), which
# needs the autoplay policy to let it start without a user gesture
PAGE_ARGS = ["--autoplay-policy=no-user-gesture-required"]
DEFAULT_SEED = 27
# the listener where the bundle has no camera presets: the default bundle's Shiro-shoin seat
LISTENER = {"eye": [0.0, 1.7, 13.0], "target": [0.0, 2.5, 0.0]}
SOURCES = tuple(scorelib.INSTRUMENTS) + ("crackle",)     # what --solo may name
log = logging.getLogger(__name__)


def _bundle_json(bundle: Path) -> dict:
    try:
        return json.loads((Path(bundle) / "bundle.json").read_text())
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read bundle.json: {e}", path=Path(bundle) / "bundle.json") from None


def listener_of(bundle: Path, camera: str | None = None) -> dict:
    """{"eye", "target"} of the camera preset `camera` (default: the bundle's default_camera);
    LISTENER where the bundle has no presets."""
    j = _bundle_json(bundle)
    cams = {c.get("name"): c for c in j.get("cameras", []) if isinstance(c, dict)}
    name = camera or j.get("default_camera")
    if camera is not None and camera not in cams:
        raise InputError(f"no camera preset {camera!r} in the bundle; presets: {', '.join(map(str, cams)) or 'none'}",
                         entry="--camera")
    c = cams.get(name)
    if c is None:
        return dict(LISTENER)
    return {"eye": [float(x) for x in c["position_m"]], "target": [float(x) for x in c["target_m"]]}


def scene_audio(bundle: Path, camera: str | None = None) -> dict:
    """What the audio page needs to place the sounds: bundle.json's stage and bonfires parts,
    the listener, and each bonfire's flicker signal (lights/fire.json, in bonfires order)."""
    j = _bundle_json(bundle)
    spatial = {"bundle": {"stage": j.get("stage", {}), "bonfires": j.get("bonfires", {})}, **listener_of(bundle, camera)}
    fires = (j.get("bonfires") or {}).get("fires") or []
    rel = ((j.get("lights") or {}).get("fire") or {}).get("path")
    flicker = None
    if fires and rel:
        p = Path(bundle) / rel
        try:
            fj = json.loads(p.read_text())
            sig = [fj["fires"][int(f["fire_index"])]["signal"] for f in fires]
            flicker = {"sampleRateHz": float(fj["sample_rate_hz"]), "loopS": float(fj["loop_s"]), "signals": sig}
        except (OSError, ValueError, KeyError, IndexError, TypeError) as e:
            raise InputError(f"cannot read the fires' flicker signals for the crackle: {e!r}", path=p) from None
    return {"spatial": spatial, "flicker": flicker}


def bundle_score(bundle: Path) -> dict:
    """The bundle's score.json where it has one, else the default score."""
    p = Path(bundle) / "score.json"
    if p.is_file():
        return scorelib.load(p)
    from takigi.music.default import default_score
    return default_score()


def _check_span(start, duration) -> None:
    for name, v in (("--start", start), ("--duration", duration)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise InputError(f"must be a finite time >= 0 s, got {v!r}", entry=name)
    if duration <= 0 or duration > 3600:
        raise InputError(f"must be in (0, 3600] s, got {duration!r}", entry="--duration")


def render_many(bundle, renders: list[dict], *, seed: int = DEFAULT_SEED, sample_rate: int = SAMPLE_RATE,
                timeout_s: float = 900.0) -> list[np.ndarray]:
    """Several renders in one browser session: each of `renders` is {"score", "start",
    "duration", "only"} and optionally "spatial" (False: the stereo stand-in; default True),
    "camera" (the listener's preset), "scene" (scene_audio's dict, to override the bundle's:
    tests place a listener or a flicker of their own); returns their (frames, 2) float32 samples."""
    bundle = check_bundle_dir(bundle)
    if not (isinstance(sample_rate, int) and 8000 <= sample_rate <= 192000):
        raise InputError(f"must be an integer 8000..192000 Hz, got {sample_rate!r}", entry="--sample-rate")
    steps, counts, frames_of = [], [], []
    for r in renders:
        _check_span(r["start"], r["duration"])
        only = r.get("only")
        if only is not None:
            bad = [i for i in only if i not in SOURCES]
            if bad:
                raise InputError(f"unknown instrument(s) {', '.join(bad)}; use {', '.join(SOURCES)}", entry="--solo")
        events = scorelib.timed_events(r["score"])
        frames = int(round(r["duration"] * sample_rate))
        opts = {"start": float(r["start"]), "duration": float(r["duration"]), "seed": int(seed) & 0xFFFFFFFF,
                "sampleRate": sample_rate, "only": only}
        scene = r.get("scene") or scene_audio(bundle, r.get("camera"))
        opts["flicker"] = scene.get("flicker")                   # the crackle, placed or not
        if r.get("spatial", True):
            opts["spatial"] = scene["spatial"]
        steps.append({"expr": f"window.takigiAudio.render({json.dumps(events)}, {json.dumps(opts)}, {STALL_S!r})"})
        chunks = [{"expr": f"window.takigiAudio.chunk({i0}, {min(frames, i0 + CHUNK_FRAMES)})"}
                  for i0 in range(0, frames, CHUNK_FRAMES)]
        steps += chunks
        counts.append(len(chunks))
        frames_of.append(frames)
    with ViewerServer(bundle) as srv:
        # a stall (docs/music.md, "The offline stall") is retried in a fresh browser: a stalled
        # render thread keeps the HRTF loader's lock, so nothing more renders in that process
        for attempt in range(ATTEMPTS):
            try:
                out = run_job({"url": f"{srv.url}audio.html", "width": 64, "height": 64, "args": PAGE_ARGS,
                               "wait": "window.takigiAudio.ready", "steps": steps}, timeout_s=timeout_s)
                break
            except TakigiError as e:
                if attempt == ATTEMPTS - 1 or "made no progress" not in str(e):
                    raise
                log.warning("the offline audio render stalled (%s); retrying in a fresh browser, attempt %d of %d",
                            str(e)[:300], attempt + 2, ATTEMPTS)
    errs = console_errors(out)
    if out.get("wait_error") or errs:
        raise InputError("the audio page failed: " + (out.get("wait_error") or "; ".join(errs))[:1500], path=bundle)
    res, k, got = out["results"], 0, []
    for n, frames in zip(counts, frames_of):
        if res[k]["frames"] != frames:
            raise RuntimeError(f"the audio page rendered {res[k]['frames']} frames, not {frames}")
        data = b"".join(base64.b64decode(c) for c in res[k + 1:k + 1 + n])
        got.append(np.frombuffer(data, dtype="<f4").reshape(frames, 2))
        k += 1 + n
    return got


def render_samples(bundle, start: float, duration: float, *, score: dict | None = None, seed: int = DEFAULT_SEED,
                   sample_rate: int = SAMPLE_RATE, only: list[str] | None = None, spatial: bool = True,
                   camera: str | None = None, timeout_s: float = 900.0) -> np.ndarray:
    """(frames, 2) float32 samples of the score from `start` for `duration` seconds."""
    bundle = check_bundle_dir(bundle)
    _check_span(start, duration)
    score = score if score is not None else bundle_score(bundle)
    return render_many(bundle, [{"score": score, "start": start, "duration": duration, "only": only,
                                 "spatial": spatial, "camera": camera}], seed=seed,
                       sample_rate=sample_rate, timeout_s=timeout_s)[0]


def render_audio(bundle, out, start: float = 0.0, duration: float | None = None, *, score: dict | None = None,
                 seed: int = DEFAULT_SEED, sample_rate: int = SAMPLE_RATE, only: list[str] | None = None,
                 lufs: float | None = TARGET_LUFS, spatial: bool = True, camera: str | None = None) -> Path:
    """Write the WAV of the score from `start` for `duration` s (default: to the score's end),
    normalised to `lufs` integrated loudness (EBU R128 -23 LUFS; None: the synthesis's own
    level) over the rendered span (takigi.music.loudness)."""
    if lufs is not None and not (isinstance(lufs, (int, float)) and math.isfinite(lufs) and -70 < lufs < 0):
        raise InputError(f"must be a loudness in (-70, 0) LUFS, got {lufs!r}", entry="--lufs")
    bundle = check_bundle_dir(bundle)
    check_output_file(out, AUDIO_FILE, inputs=[bundle])
    score = score if score is not None else bundle_score(bundle)
    if duration is None:
        duration = scorelib.duration_s(score) - float(start)
        if duration <= 0:
            raise InputError(f"starts after the score's end ({scorelib.duration_s(score):.3f} s)", entry="--start")
    x = render_samples(bundle, start, duration, score=score, seed=seed, sample_rate=sample_rate, only=only,
                       spatial=spatial, camera=camera)
    if lufs is not None:
        x, _ = normalise(x, sample_rate, float(lufs))
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return write_wav(out, x, sample_rate)
