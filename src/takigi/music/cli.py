"""`takigi render BUNDLE --audio out.wav [--start S] [--duration D] [--score FILE]` and
`takigi render BUNDLE --video out.mp4 --start S --duration D --fps F` (docs/music.md): the
options and the calls, hooked into takigi.view.cli's render parser."""

from __future__ import annotations

import argparse

from takigi.errors import InputError


def add_audio_args(r) -> None:
    r.add_argument("--audio", default=None, metavar="WAV",
                   help="write the hayashi's audio (16-bit stereo 48 kHz WAV) instead of frames (docs/music.md)")
    r.add_argument("--video", default=None, metavar="MP4",
                   help="write a video with sound (H.264 + AAC MP4, muxed by ffmpeg) of --duration s from --start at "
                        "--fps, --width x --height (docs/music.md); with --audio also that WAV")
    r.add_argument("--start", type=float, default=None,
                   help="with --audio/--video: performance time of the first sample / frame (s, default 0)")
    r.add_argument("--duration", type=float, default=None,
                   help="with --audio: seconds to render (default: to the score's end); with --video: seconds "
                        "(default 10)")
    r.add_argument("--score", default=None,
                   help="with --audio: score file (docs/formats/score.md; default: the bundle's score.json, "
                        "else the built-in default score)")
    r.add_argument("--lufs", type=float, default=-23.0,
                   help="with --audio: integrated loudness of the WAV (EBU R128, default -23 LUFS; -16 for web), "
                        "peak kept at -1 dBFS")
    r.add_argument("--solo", default=None,
                   help="with --audio: comma-separated instruments to render alone (e.g. kotsuzumi,otsuzumi; "
                        "jiutai: the chorus; crackle: the fires)")
    r.add_argument("--stereo", action="store_true",
                   help="with --audio: the stereo stand-in (a pan per instrument) instead of HRTF sources heard "
                        "from the camera")


def render_audio_args(args: argparse.Namespace) -> int:
    from takigi.music import score as scorelib
    from takigi.music.render import DEFAULT_SEED, render_audio
    if args.out is not None or args.frames != 1 or args.layout is not None:
        raise InputError("--audio writes a WAV only; drop --out/--frames/--layout (--video writes frames with "
                         "sound)", entry="--audio")
    score = scorelib.load(args.score) if args.score else None
    only = [s.strip() for s in args.solo.split(",") if s.strip()] if args.solo else None
    out = render_audio(args.bundle, args.audio, start=args.start or 0.0, duration=args.duration, score=score,
                       seed=DEFAULT_SEED if args.seed is None else args.seed, only=only,
                       lufs=args.lufs, spatial=not args.stereo, camera=args.camera)
    print(f"takigi render: {out}")
    return 0


def render_video_args(args: argparse.Namespace, frame_kw: dict) -> int:
    from takigi.music import score as scorelib
    from takigi.music.video import render_video
    if args.out is not None or args.frames != 1 or args.layout is not None:
        raise InputError("--video writes one MP4; drop --out/--frames/--layout", entry="--video")
    for flag in ("solo", "stereo"):
        if getattr(args, flag):
            raise InputError("does not apply to --video (its sound is the whole piece, HRTF-placed)",
                             entry=f"--{flag}")
    kw = {k: v for k, v in frame_kw.items() if k not in ("width", "height", "camera", "seed", "quiet")}
    score = scorelib.load(args.score) if args.score else None
    out = render_video(args.bundle, args.video, start=args.start or 0.0,
                       duration=10.0 if args.duration is None else args.duration, fps=args.fps,
                       width=args.width, height=args.height, camera=args.camera, seed=args.seed, lufs=args.lufs,
                       score=score, wav_out=args.audio, quiet=args.quiet, **kw)
    print(f"takigi render: {out}" + (f" and {args.audio}" if args.audio else ""))
    return 0
