"""Offline rendering: frames of a bundle through headless Chromium (docs/viewer.md, "Render").

`render_frames(bundle, times, paths)` serves the bundle, opens the viewer in render mode
(`?mode=render`: no animation loop, a fixed size, the clock set per frame) and writes one PNG
per time. A frame depends only on (bundle, time, seed, size, camera, options): the viewer's
clock, flicker signal, flame noise, shadow/reflection sampling patterns and the performer's
animation are all functions of those, and nothing reads the wall clock or Math.random.
Sequences resume: frames already written into `<out>.partial/` are kept. Options that cannot
apply to the bundle (takigi.view.options) fail before the browser starts.
"""

from __future__ import annotations

import json
import math
import urllib.parse
from pathlib import Path

from takigi.atomic import (FRAMES, RENDER_FRAME, check_output, check_output_file, commit_dir, partial_dir,
                           write_text_atomic)
from takigi.errors import InputError
from takigi.pngtext import mark_png
from takigi.progress import progress
from takigi.view.browser import console_errors, run_job
from takigi.view.options import check_options
from takigi.view.server import ViewerServer, check_bundle_dir

TONE_MAPPINGS = ("agx", "neutral", "aces", "none")
FIRE_MODES = ("near_field", "paper_frames", "off")
STATIC_MODES = ("panorama", "sky")
BATCH = 24   # frames per browser session (a crash loses at most one batch)


def viewer_query(width: int, height: int, seed: int | None = None, camera: str | None = None,
                 tonemap: str = "agx", exposure: float = 1.0, fire: str | None = None,
                 static: str | None = None, mode: str = "render", extra: dict | None = None,
                 sky_time: float | None = None, still: bool = False, sky_rate: float | None = None,
                 cloth: str | None = None) -> str:
    """The viewer URL query for these options (docs/viewer.md, "URL parameters")."""
    if tonemap not in TONE_MAPPINGS:
        raise InputError(f"unknown tone mapping {tonemap!r}; use one of {', '.join(TONE_MAPPINGS)}", entry="--tonemap")
    if fire is not None and fire not in FIRE_MODES:
        raise InputError(f"unknown bonfire light {fire!r}; use one of {', '.join(FIRE_MODES)}", entry="--fire")
    if static is not None and static not in STATIC_MODES:
        raise InputError(f"unknown static light {static!r}; use one of {', '.join(STATIC_MODES)}", entry="--static")
    for name, v in (("--width", width), ("--height", height)):
        if not (isinstance(v, int) and 16 <= v <= 8192):
            raise InputError(f"must be an integer in 16..8192, got {v!r}", entry=name)
    if not (math.isfinite(exposure) and exposure > 0):
        raise InputError(f"must be a positive number, got {exposure!r}", entry="--exposure")
    q = {"mode": mode, "w": width, "h": height, "tonemap": tonemap, "exposure": repr(float(exposure)), "gui": 0}
    if seed is not None:
        q["seed"] = int(seed)
    if camera:
        q["camera"] = camera
    if fire:
        q["fire"] = fire
    if static:
        q["static"] = static
    if sky_time is not None:
        if not (math.isfinite(sky_time) and sky_time >= 0):
            raise InputError(f"must be a time >= 0 s into the sky series, got {sky_time!r}", entry="--sky-time")
        q["skytime"] = repr(float(sky_time))
    if sky_rate is not None:
        if not (math.isfinite(sky_rate) and 0 <= sky_rate <= 3600):
            raise InputError(f"must be 0..3600 sky seconds per second of the clock, got {sky_rate!r}",
                             entry="--sky-rate")
        q["skyrate"] = repr(float(sky_rate))
    if still:
        q["motion"] = "off"          # the performer in its bind pose at every t
    if cloth is not None:
        q["cloth"] = cloth           # live (the default where the bundle has one) or off: the skinned robe
    q.update(extra or {})
    return urllib.parse.urlencode(q)


def _check_time(t: float) -> float:
    t = float(t)
    if not math.isfinite(t) or t < 0:
        raise InputError(f"must be a finite time >= 0 s, got {t!r}", entry="--time")
    return t


def render_frames(bundle, times, paths, *, width: int = 1280, height: int = 720, seed: int | None = None,
                  camera: str | None = None, tonemap: str = "agx", exposure: float = 1.0,
                  fire: str | None = None, static: str | None = None, sky_time: float | None = None,
                  sky_rate: float | None = None, still: bool = False, cloth: str | None = None, quiet: bool = False,
                  timeout_s: float = 1800.0) -> list[Path]:
    """Render PNG frames of `bundle` at `times` (seconds) into `paths` (same length).

    Each file is written atomically. Raises InputError with the viewer's own message when a
    bundle part is missing or malformed (the same text the page shows)."""
    bundle = check_bundle_dir(bundle)
    times = [_check_time(t) for t in times]
    query = viewer_query(width, height, seed, camera, tonemap, exposure, fire, static, sky_time=sky_time, still=still,
                         sky_rate=sky_rate, cloth=cloth)
    # an option that cannot apply to this bundle fails here, before the browser (docs/viewer.md)
    check_options(bundle, camera=camera, fire=fire, static=static, sky_time=sky_time, sky_rate=sky_rate, still=still,
                  cloth=cloth)
    paths = [Path(p) for p in paths]
    if len(times) != len(paths):
        raise ValueError("times and paths differ in length")
    for p in paths:
        p.parent.mkdir(parents=True, exist_ok=True)
    done: list[Path] = []
    with ViewerServer(bundle) as srv, progress("rendering frames", total=len(times), quiet=quiet) as advance:
        for b0 in range(0, len(times), BATCH):
            chunk = list(zip(times[b0:b0 + BATCH], paths[b0:b0 + BATCH]))
            steps = []
            if camera:
                steps.append({"expr": f"(window.takigi.app.cameraPresets().some(c => c.name === {camera!r}) ? 'ok' : 'missing')"})
            steps += [{"expr": f"window.takigi.renderAt({t!r})", "save_data_url": str(p.resolve())} for t, p in chunk]
            out = run_job({"url": f"{srv.url}index.html?{query}", "width": width, "height": height,
                           "wait": "window.takigi.ready", "steps": steps}, timeout_s=timeout_s)
            if out.get("wait_error") or out.get("page_text"):
                raise InputError((out.get("page_text") or out.get("wait_error") or "").strip().replace("\n", " "),
                                 path=bundle)
            if camera and out["results"][0] != "ok":
                names = ", ".join(c["name"] for c in _cameras(bundle))
                raise InputError(f"no camera preset {camera!r} in the bundle; presets: {names}", entry="--camera")
            errs = console_errors(out)
            if errs:
                raise InputError("the viewer reported errors while rendering: " + "; ".join(errs)[:1500], path=bundle)
            for _, p in chunk:
                mark_png(p, "takigi render")      # so that a rerun knows the file is takigi's (takigi.pngtext)
            done += [p for _, p in chunk]
            advance(len(chunk))
    return done


def _cameras(bundle: Path) -> list[dict]:
    import json
    try:
        return list(json.loads((bundle / "bundle.json").read_text()).get("cameras", []))
    except (OSError, ValueError):
        return []


def render_frame(bundle, time: float, out, **kw) -> Path:
    """One PNG frame at `time` seconds (see render_frames). An existing file at `out` is
    replaced only if it is a frame takigi rendered (takigi.atomic.check_output_file)."""
    check_output_file(out, RENDER_FRAME, inputs=[bundle])
    return render_frames(bundle, [time], [out], **kw)[0]


def render_sequence(bundle, out_dir, start: float, frames: int, fps: float, **kw) -> Path:
    """`frames` PNGs `frame_00000.png`... at start + i / fps into `out_dir` (built as
    `<out_dir>.partial/`, resumed from the frames already there, renamed when complete)."""
    if not (isinstance(frames, int) and frames >= 1):
        raise InputError(f"must be an integer >= 1, got {frames!r}", entry="--frames")
    if not (math.isfinite(fps) and fps > 0):
        raise InputError(f"must be a positive number, got {fps!r}", entry="--fps")
    start = _check_time(start)
    out_dir = Path(out_dir)
    check_output(out_dir, FRAMES, inputs=[bundle])      # never a user's folder, never the bundle (takigi.atomic)
    part = partial_dir(out_dir)
    part.mkdir(parents=True, exist_ok=True)
    todo_t, todo_p = [], []
    for i in range(frames):
        p = part / f"frame_{i:05d}.png"
        if not p.exists():            # resume: a frame file exists only once complete (atomic rename)
            todo_t.append(start + i / fps)
            todo_p.append(p)
    if todo_t:
        render_frames(bundle, todo_t, todo_p, **kw)
    write_text_atomic(part / FRAMES.marker, json.dumps({"format": FRAMES.tag, "frames": frames, "start_s": start,
                                                         "fps": fps}))
    return commit_dir(out_dir, FRAMES)
