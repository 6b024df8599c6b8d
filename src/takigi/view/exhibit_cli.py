"""`takigi exhibit BUNDLE --layout L` and `takigi render ... --layout L` (docs/exhibit.md):
the argument layer over takigi.view.exhibit."""

from __future__ import annotations

import argparse

from takigi.errors import InputError
from takigi.view.server import HOST


def register(sub) -> None:
    p = sub.add_parser("exhibit", help="serve an N-screen exhibit: one viewer page per screen, one shared clock",
                       description="Serve BUNDLE and one viewer page per screen of the layout (docs/exhibit.md), "
                                   "every page on the server's clock so all screens show the same instant. "
                                   "Binds 127.0.0.1 unless --host names a LAN address.")
    p.add_argument("bundle", help="scene bundle directory (holds bundle.json)")
    p.add_argument("--layout", required=True, help="layout JSON: the eye and each screen's rectangle (world frame)")
    p.add_argument("--port", type=int, default=8766, help="TCP port (0 = any free port; default 8766)")
    p.add_argument("--host", default=HOST,
                   help="address to bind (default 127.0.0.1: screens on this machine); a LAN address serves "
                        "screen machines on the network, and anyone who can reach it can read the bundle")
    p.add_argument("--time", type=float, default=0.0, help="performance time when the clock starts (s)")
    p.add_argument("--speed", type=float, default=1.0, help="clock rate (0..4; 0 holds --time)")
    p.add_argument("--no-loop", action="store_true", help="do not start the performance again at its end")
    p.add_argument("--verbose", action="store_true", help="log every request")
    p.set_defaults(func=_exhibit)


def _exhibit(args: argparse.Namespace) -> int:
    from takigi.view.exhibit import serve_exhibit
    return serve_exhibit(args.bundle, args.layout, port=args.port, host=args.host, t0=args.time, speed=args.speed,
                         loop=not args.no_loop, verbose=args.verbose)


def render_layout_args(args: argparse.Namespace, kw: dict) -> int:
    """`takigi render --layout`: refuses the options that a layout replaces, then renders."""
    from takigi.view.exhibit import render_layout
    for flag, bad in (("--frames", args.frames != 1), ("--camera", args.camera is not None),
                      ("--width", args.width != 1280), ("--height", args.height != 720)):
        if bad:
            raise InputError("does not apply with --layout: each screen's view and size come from the layout "
                             "(its eye, rectangle and pixels)", entry=flag)
    render_layout(args.bundle, args.layout, args.time, args.out, **{k: v for k, v in kw.items()
                                                                    if k not in ("width", "height", "camera")})
    return 0
