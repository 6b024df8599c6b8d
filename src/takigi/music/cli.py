"""`takigi render BUNDLE --audio out.wav [--start S] [--duration D] [--score FILE]` (docs/music.md):
the options and the call, hooked into takigi.view.cli's render parser."""

from __future__ import annotations

import argparse

from takigi.errors import InputError


def add_audio_args(r) -> None:
    r.add_argument("--audio", default=None, metavar="WAV",
                   help="write the hayashi's audio (16-bit stereo 48 kHz WAV) instead of frames (docs/music.md)")
    r.add_argument("--start", type=float, default=None, help="with --audio: score time of the first sample (s, default 0)")
    r.add_argument("--duration", type=float, default=None,
                   help="with --audio: seconds to render (default: to the score's end)")
    r.add_argument("--score", default=None,
                   help="with --audio: score file (docs/formats/score.md; default: the bundle's score.json, "
                        "else the built-in default score)")
    r.add_argument("--lufs", type=float, default=-23.0,
                   help="with --audio: integrated loudness of the WAV (EBU R128, default -23 LUFS; -16 for web), "
                        "peak kept at -1 dBFS")
    r.add_argument("--solo", default=None,
                   help="with --audio: comma-separated instruments to render alone (e.g. kotsuzumi,otsuzumi)")


def render_audio_args(args: argparse.Namespace) -> int:
    from takigi.music import score as scorelib
    from takigi.music.render import DEFAULT_SEED, render_audio
    if args.out is not None or args.frames != 1 or args.layout is not None:
        raise InputError("--audio writes a WAV only; drop --out/--frames/--layout (the video with sound is not "
                         "built yet)", entry="--audio")
    score = scorelib.load(args.score) if args.score else None
    only = [s.strip() for s in args.solo.split(",") if s.strip()] if args.solo else None
    out = render_audio(args.bundle, args.audio, start=args.start or 0.0, duration=args.duration, score=score,
                       seed=DEFAULT_SEED if args.seed is None else args.seed, only=only,
                       lufs=args.lufs)
    print(f"takigi render: {out}")
    return 0
