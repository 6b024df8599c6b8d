"""`takigi exhibit BUNDLE --layout L`: one page per screen of an N-screen layout, all on one
shared clock (docs/exhibit.md), and `takigi render BUNDLE --layout L` (one PNG per screen).

The server is the viewer's (takigi.view.server.ViewerServer) with four dynamic answers:

- `/exhibit/layout.json`: the checked layout (takigi.view.exhibit_layout).
- `/exhibit/clock`: `{"server_ms", "epoch_ms", "t0", "speed", "loop"}`. The performance time
  at server wall time S (ms) is t = t0 + speed (S - epoch_ms) / 1000 (wrapped by the
  performance's duration when loop). A page estimates its offset to the server clock by
  Cristian's algorithm (Cristian, "Probabilistic clock synchronization", Distributed
  Computing 3, 1989): of several requests it keeps the one with the shortest round trip,
  offset = server_ms - (sent + received) / 2, error <= round trip / 2. So every screen,
  on one machine or six on a LAN, draws the same t at the same instant (within its frame
  time and that error).
- `/exhibit/report?screen=..&t=..&server_ms=..&flicker=..&hips=..&rtt_ms=..`: a page's
  reported clock (each second, and on request); `/exhibit/reports` lists the last of each
  screen as JSON. What the tests and an operator read to see the screens agree.
"""

from __future__ import annotations

import json
import math
import threading
import time
import urllib.parse
from pathlib import Path

from takigi.atomic import commit_dir, partial_dir
from takigi.errors import InputError
from takigi.view.exhibit_layout import Layout, load_layout
from takigi.view.server import HOST, ViewerServer

JSON = "application/json"


class ExhibitClock:
    """The shared clock: performance time t0 at server wall time epoch_ms, advancing at `speed`."""

    def __init__(self, t0: float = 0.0, speed: float = 1.0, loop: bool = True, start_delay_s: float = 0.0):
        if not (math.isfinite(t0) and t0 >= 0):
            raise InputError(f"must be a time >= 0 s, got {t0!r}", entry="--time")
        if not (math.isfinite(speed) and 0 <= speed <= 4):
            raise InputError(f"must be 0..4 (0 holds the clock at --time), got {speed!r}", entry="--speed")
        self.t0, self.speed, self.loop = float(t0), float(speed), bool(loop)
        self.epoch_ms = time.time() * 1000.0 + start_delay_s * 1000.0

    def state(self) -> dict:
        return {"server_ms": time.time() * 1000.0, "epoch_ms": self.epoch_ms, "t0": self.t0, "speed": self.speed,
                "loop": self.loop}

    def time_at(self, server_ms: float) -> float:
        """Performance time at server wall time `server_ms` (before any wrap by the duration)."""
        return self.t0 + self.speed * (server_ms - self.epoch_ms) / 1000.0


class Reports:
    """The last clock report of each screen page (thread-safe: the server's pool writes)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._last: dict[str, dict] = {}
        self._all: list[dict] = []

    def add(self, q: dict) -> dict:
        rec = {"screen": str(q.get("screen", "?"))[:64], "received_ms": time.time() * 1000.0}
        for k in ("t", "server_ms", "flicker", "rtt_ms", "offset_ms", "frame"):
            if k in q:
                try:
                    rec[k] = float(q[k])
                except ValueError:
                    pass
        if "hips" in q:
            try:
                rec["hips"] = [float(x) for x in str(q["hips"]).split(",")][:3]
            except ValueError:
                pass
        with self._lock:
            self._last[rec["screen"]] = rec
            self._all.append(rec)
            del self._all[:-2000]
        return rec

    def last(self) -> dict[str, dict]:
        with self._lock:
            return dict(self._last)

    def all(self) -> list[dict]:
        with self._lock:
            return list(self._all)


def exhibit_routes(layout: Layout, clock: ExhibitClock, reports: Reports) -> dict:
    """The dynamic answers of the module docstring, for ViewerServer(routes=...)."""
    layout_bytes = json.dumps(layout.to_json()).encode()

    def ok(obj) -> tuple[int, str, bytes]:
        return 200, JSON, json.dumps(obj).encode()

    def report(q):
        return ok(reports.add(q))

    return {"/exhibit/layout.json": lambda q: (200, JSON, layout_bytes),
            "/exhibit/clock": lambda q: ok(clock.state()),
            "/exhibit/report": report,
            "/exhibit/reports": lambda q: ok(reports.last())}


def screen_urls(base_url: str, layout: Layout, extra: dict | None = None) -> dict[str, str]:
    """The page URL of each screen (`index.html?layout=exhibit/layout.json&screen=NAME&clock=exhibit/clock`)."""
    out = {}
    for s in layout.screens:
        q = {"layout": "exhibit/layout.json", "screen": s.name, "clock": "exhibit/clock", "gui": 0}
        q.update(extra or {})
        out[s.name] = f"{base_url}index.html?{urllib.parse.urlencode(q)}"
    return out


def exhibit_server(bundle, layout: Layout, *, port: int = 0, host: str = HOST, t0: float = 0.0, speed: float = 1.0,
                   loop: bool = True, verbose: bool = False) -> tuple[ViewerServer, ExhibitClock, Reports]:
    """The viewer's server with the exhibit's clock, layout and report answers."""
    clock, reports = ExhibitClock(t0, speed, loop), Reports()
    srv = ViewerServer(bundle, port=port, verbose=verbose, routes=exhibit_routes(layout, clock, reports), host=host)
    return srv, clock, reports


def render_layout(bundle, layout_path, time_s: float, out_dir, *, quiet: bool = False, **kw) -> Path:
    """`takigi render BUNDLE --layout L --time T --out DIR`: DIR/<screen name>.png for every
    screen of the layout, each the off-axis view of its rectangle from the eye, in one browser
    session (one page; window.takigi.renderScreenAt). Built in DIR.partial/, renamed when done."""
    from takigi.view.browser import console_errors, run_job
    from takigi.view.options import check_options
    from takigi.view.render import _check_time, viewer_query
    from takigi.view.server import check_bundle_dir

    bundle = check_bundle_dir(bundle)
    layout = load_layout(layout_path)
    t = _check_time(time_s)
    first = layout.screens[0]
    opts = {k: kw.get(k) for k in ("seed", "tonemap", "exposure", "fire", "static", "sky_time", "sky_rate", "still")
            if kw.get(k) is not None}
    check_options(bundle, fire=opts.get("fire"), static=opts.get("static"), sky_time=opts.get("sky_time"),
                  sky_rate=opts.get("sky_rate"), still=bool(opts.get("still")))
    maxh = max(s.pixels[1] for s in layout.screens)
    query = viewer_query(first.pixels[0], maxh, opts.get("seed"), None, opts.get("tonemap", "agx"),
                         opts.get("exposure", 1.0), opts.get("fire"), opts.get("static"),
                         extra={"layout": "exhibit/layout.json"}, sky_time=opts.get("sky_time"),
                         still=bool(opts.get("still")), sky_rate=opts.get("sky_rate"))
    out_dir = Path(out_dir)
    part = partial_dir(out_dir)
    part.mkdir(parents=True, exist_ok=True)
    srv, _, _ = exhibit_server(bundle, layout, t0=t, speed=0.0)
    with srv:
        steps = [{"expr": f"window.takigi.renderScreenAt({s.name!r}, {t!r})",
                  "save_data_url": str((part / f"{s.name}.png").resolve())} for s in layout.screens]
        out = run_job({"url": f"{srv.url}index.html?{query}", "width": first.pixels[0], "height": maxh,
                       "wait": "window.takigi.ready", "steps": steps}, timeout_s=kw.get("timeout_s", 1800.0))
    if out.get("wait_error") or out.get("page_text"):
        raise InputError((out.get("page_text") or out.get("wait_error") or "").strip().replace("\n", " "), path=bundle)
    errs = console_errors(out)
    if errs:
        raise InputError("the viewer reported errors while rendering: " + "; ".join(errs)[:1500], path=bundle)
    if not quiet:
        print(f"takigi render: {len(layout.screens)} screens of {layout_path}", flush=True)
    return commit_dir(out_dir)


def serve_exhibit(bundle, layout_path, *, port: int = 8766, host: str = HOST, t0: float = 0.0, speed: float = 1.0,
                  loop: bool = True, verbose: bool = False) -> int:
    """`takigi exhibit`: serve until Ctrl-C, printing each screen's URL."""
    from takigi.view.cli import serve

    layout = load_layout(layout_path)
    srv, clock, _ = exhibit_server(bundle, layout, port=port, host=host, t0=t0, speed=speed, loop=loop,
                                   verbose=verbose)
    print(f"takigi exhibit: serving {srv.bundle_dir} on {srv.url} with {len(layout.screens)} screens "
          f"(Ctrl-C to stop); open each page full-screen on its output:", flush=True)
    for name, url in screen_urls(srv.url, layout).items():
        print(f"  {name}: {url}", flush=True)
    print(f"  clock reports: {srv.url}exhibit/reports", flush=True)
    return serve(srv)
