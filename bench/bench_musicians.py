"""Frame cost of the musicians (issue 27, item 1): the same bundle and page, the figures shown
and hidden (viewer setOption('musicians')), in alternating rounds so the drift of the shared
machine hits both; the baseline is the same frame without them, measured in the same run.

    python bench/bench_musicians.py BUNDLE [--rounds 3] [--frames 3] [--width 320 --height 180]

BUNDLE must have a `musicians` entry (`takigi scene build`; the default). Prints ms per frame
(window.takigi.timeFrames: each frame finished by a 1-pixel readback) per round and the ratio
of the medians. Without a GPU Chromium draws on SwiftShader (CPU): absolute times are CPU times.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from takigi.view.browser import run_job
from takigi.view.render import viewer_query
from takigi.view.server import ViewerServer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--time", type=float, default=60.0)
    a = ap.parse_args()
    steps = [{"expr": "(() => { const gl = window.takigi.app.renderer.getContext(); "
                      "const x = gl.getExtension('WEBGL_debug_renderer_info'); "
                      "return gl.getParameter(x ? x.UNMASKED_RENDERER_WEBGL : gl.RENDERER); })()"}]
    for _ in range(a.rounds):
        for on in ("true", "false"):
            steps += [{"expr": f"window.takigi.setOption('musicians', {on})"},
                      {"expr": f"window.takigi.timeFrames({a.frames}, {a.time})"}]
    with ViewerServer(Path(a.bundle)) as srv:
        out = run_job({"url": f"{srv.url}index.html?{viewer_query(a.width, a.height)}", "width": a.width,
                       "height": a.height, "wait": "window.takigi.ready", "steps": steps}, timeout_s=1800)
    r = out["results"]
    on = [r[2 + 4 * k]["ms_per_frame"] for k in range(a.rounds)]
    off = [r[4 + 4 * k]["ms_per_frame"] for k in range(a.rounds)]
    print(f"renderer: {r[0]}; {a.width} x {a.height}, t = {a.time} s, {a.frames} frames per round")
    print("with musicians    ms/frame: " + ", ".join(f"{x:.0f}" for x in on))
    print("without (baseline) ms/frame: " + ", ".join(f"{x:.0f}" for x in off))
    print(f"ratio of the medians: {statistics.median(on) / statistics.median(off):.2f}")


if __name__ == "__main__":
    main()
