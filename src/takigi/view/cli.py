"""`takigi view BUNDLE` and `takigi render BUNDLE` (docs/viewer.md): thin layers over
takigi.view.server and takigi.view.render."""

from __future__ import annotations

import argparse
import webbrowser

from takigi.errors import InputError
from takigi.view.render import FIRE_MODES, STATIC_MODES, TONE_MAPPINGS, render_frame, render_sequence
from takigi.view.server import ViewerServer


def register(sub) -> None:
    p = sub.add_parser("view", help="serve a scene bundle and the browser viewer on 127.0.0.1",
                       description="Serve BUNDLE and the built viewer on 127.0.0.1 only and print the URL. "
                                   "Paths outside the bundle and the viewer are refused.")
    p.add_argument("bundle", help="scene bundle directory (holds bundle.json)")
    p.add_argument("--port", type=int, default=8765, help="port on 127.0.0.1 (0 = any free port; default 8765)")
    p.add_argument("--open", action="store_true", help="also open the URL in the default browser")
    p.add_argument("--verbose", action="store_true", help="log every request")
    p.set_defaults(func=_view)

    r = sub.add_parser("render", help="render PNG frames of a scene bundle in headless Chromium",
                       description="Render frame(s) of BUNDLE through headless Chromium (SwiftShader WebGL2). "
                                   "Deterministic for a given time, seed, size, camera and options.")
    r.add_argument("bundle", help="scene bundle directory (holds bundle.json)")
    r.add_argument("--time", type=float, default=0.0, help="viewer time in seconds (first frame of a sequence)")
    r.add_argument("--out", default=None, help="PNG file, or the output directory when --frames > 1")
    r.add_argument("--frames", type=int, default=1, help="number of frames (> 1: a sequence into --out as a directory)")
    r.add_argument("--fps", type=float, default=30.0, help="frames per second of a sequence (default 30)")
    r.add_argument("--seed", type=int, default=None, help="seed of the flame noise (default: the bundle's fire seed)")
    r.add_argument("--width", type=int, default=1280)
    r.add_argument("--height", type=int, default=720)
    r.add_argument("--camera", default=None, help="camera preset name (default: the bundle's default_camera)")
    r.add_argument("--tonemap", choices=TONE_MAPPINGS, default="agx", help="tone mapping (default agx)")
    r.add_argument("--exposure", type=float, default=1.0, help="exposure multiplier before tone mapping")
    r.add_argument("--fire", choices=FIRE_MODES, default=None, help="bonfire light form (default near_field)")
    r.add_argument("--static", choices=STATIC_MODES, default=None, help="static light: panorama set or sky series")
    r.add_argument("--sky-time", type=float, default=None,
                   help="seconds into the sky series at time 0 (default: its last frame, night)")
    r.add_argument("--sky-rate", type=float, default=None,
                   help="sky-series seconds per second of --time (default 1; 0 holds the sky at --sky-time)")
    r.add_argument("--still", action="store_true",
                   help="the performer in its bind pose (kamae) at every time: no motion")
    r.add_argument("--cloth", choices=("live", "off"), default=None,
                   help="the outer robe as live cloth (default where the bundle has one, bundle.json cloth) or "
                        "off: the skinned robe")
    r.add_argument("--layout", default=None,
                   help="N-screen layout JSON (docs/exhibit.md): writes OUT/<screen name>.png, one per screen")
    r.add_argument("--quiet", action="store_true")
    from takigi.music.cli import add_audio_args
    add_audio_args(r)                  # --audio WAV --start --duration --score --solo (docs/music.md)
    r.set_defaults(func=_render)

    from takigi.view.exhibit_cli import register as register_exhibit
    register_exhibit(sub)


def _view(args: argparse.Namespace) -> int:
    srv = ViewerServer(args.bundle, port=args.port, verbose=args.verbose)
    print(f"takigi view: serving {srv.bundle_dir} at {srv.url}  (Ctrl-C to stop)", flush=True)
    return serve(srv, open_browser=args.open)


def serve(srv: ViewerServer, open_browser: bool = False) -> int:
    """Serve until Ctrl-C, then close the socket (also used by `takigi demo`)."""
    if open_browser:
        webbrowser.open(srv.url)
    try:
        srv.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        srv.close()
    return 0


def _render(args: argparse.Namespace) -> int:
    if args.video is None and args.audio is not None:
        from takigi.music.cli import render_audio_args
        return render_audio_args(args)
    if args.out is None and args.video is None:
        raise InputError("give --out (a PNG file or a frames directory), --audio WAV or --video MP4", entry="--out")
    kw = dict(width=args.width, height=args.height, seed=args.seed, camera=args.camera, tonemap=args.tonemap,
              exposure=args.exposure, fire=args.fire, static=args.static, sky_time=args.sky_time,
              sky_rate=args.sky_rate,
              still=args.still, cloth=args.cloth,
              quiet=args.quiet)
    if args.video is not None:         # frames and sound muxed into one MP4 (takigi.music.video, docs/music.md)
        from takigi.music.cli import render_video_args
        return render_video_args(args, kw)
    if args.layout is not None:
        from takigi.view.exhibit_cli import render_layout_args
        if args.cloth is not None:     # the exhibit's render does not pass it on yet: refuse, never ignore
            raise InputError("does not apply with --layout yet (the screens show the bundle's default: live "
                             "cloth where it has one)", entry="--cloth")
        return render_layout_args(args, kw)
    if args.frames != 1:
        out = render_sequence(args.bundle, args.out, args.time, args.frames, args.fps, **kw)
        print(f"takigi render: {args.frames} frames in {out}")
    else:
        out = render_frame(args.bundle, args.time, args.out, **kw)
        print(f"takigi render: {out}")
    return 0
