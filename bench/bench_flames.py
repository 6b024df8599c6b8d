"""Cost of the flames in headless Chromium (issue 21 item 6, "Cost"): ms per frame with the
fires' flames, sparks and smoke drawn vs all of them hidden, in the audience view (the
bundle's default camera) and in a close-up (1.3 m in front of the nearest fire,
tests/browser/flames_job.py), for the viewer build given (this tree's viewer/dist, or an older
build through --viewer to compare before/after). The performer holds still (--still) and the
robe is skinned (cloth=off) so the fire is the only thing that changes between the runs.

    python bench/bench_flames.py BUNDLE [--viewer DIST] [--size 640x360] [--frames 12]

Prints one line per view: ms/frame with and without the fire, and the difference. SwiftShader
(CPU) timings: relative numbers only, and noisy on a loaded machine.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from takigi.view.browser import run_job  # noqa: E402
from takigi.view.render import viewer_query  # noqa: E402
from takigi.view.server import ViewerServer  # noqa: E402
from tests.browser.flames_job import PLACE_JS  # noqa: E402

SHOW = ("(() => {{ const a = window.takigi.app; a.flames.forEach((x, i) => {{ x.mesh.visible = {v}; "
        "if (a.sparks) a.sparks[i].points.visible = {v}; if (a.smoke) a.smoke[i].mesh.visible = {v}; }}); }})()")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--viewer", type=Path, default=None, help="a built viewer (dist) to time instead of this tree's")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--frames", type=int, default=12)
    a = ap.parse_args(argv)
    w, h = (int(x) for x in a.size.split("x"))
    n = a.frames
    tf = f"window.takigi.timeFrames({n}, 2.0)"
    steps = []
    for view in ("audience", "closeup"):
        if view == "closeup":
            steps.append({"expr": PLACE_JS % {"dist": 1.3, "w": w, "h": h}})
        else:
            steps.append({"expr": "0"})
        # with, without, with again (the best of the two "with" runs)
        steps += [{"expr": f"({SHOW.format(v='true')}, {tf})"}, {"expr": f"({SHOW.format(v='false')}, {tf})"},
                  {"expr": f"({SHOW.format(v='true')}, {tf})"}]
    with ViewerServer(a.bundle, viewer_dir=a.viewer) as srv:
        out = run_job({"url": f"{srv.url}index.html?{viewer_query(w, h, still=True, cloth='off')}", "width": w,
                       "height": h, "wait": "window.takigi.ready", "steps": steps}, timeout_s=900)
    r = out["results"]
    print(f"viewer {a.viewer or 'viewer/dist'}, {w} x {h}, {n} frames a run")
    for i, view in enumerate(("audience", "closeup")):
        on1, off, on2 = (r[4 * i + 1 + j]["ms_per_frame"] for j in range(3))
        on = min(on1, on2)
        print(f"{view:9s}: with fire {on:7.1f} ms/frame, without {off:7.1f} ms/frame, fire {on - off:+7.1f} ms "
              f"({json.dumps([round(on1, 1), round(off, 1), round(on2, 1)])})")


if __name__ == "__main__":
    main()
