"""Cost of the live cloth per frame in headless Chromium (issue 20, "Where it runs";
docs/cloth.md), against the same frames with the skinned robe (cloth=off), in one run.

A small bundle with the live garment (tests/browser/cloth_bundle.py: the fixture bundle,
a test walk, checkpoints every 0.5 s) is opened twice in render mode: with the cloth and
with `cloth=off`. In each page `timeFrames(n, t0)` draws n frames at t0 + i/60 (each frame
then takes exactly one cloth step of 1/60 s) with a 1-pixel readback per frame; the page
also reports the mean ms of a cloth step (LiveCloth.stats) and of rewriting the drawn mesh
(positions, normals, weft tangents: LiveCloth.writeMesh). Prints both frame times and
their ratio; the 60 Hz frame budget is 16.7 ms. SwiftShader renders on the CPU, so the
frame's GPU part is CPU time here; the cloth's part is JavaScript (V8) either way.

    python bench/bench_cloth_live.py [--frames 20] [--width 320 --height 180]
    python bench/bench_cloth_live.py --sensitivity
    python bench/bench_cloth_live.py --worker [--frames 20]

--worker: the interactive viewer (clock running), the step in the Web Worker (cloth/worker.ts)
against the baseline, the step on the main thread (?clothworker=0, at most 2 steps a frame),
one page each in one run: the main thread's ms a frame in App.syncCloth (the cloth's share of
the frame: the steps, or the copy of the worker's result and the figure re-posed at its step)
and in the whole frame (App.render), the step's own ms, and the fraction of a 60 Hz frame
(16.7 ms) the cloth takes on the main thread.

--sensitivity (Python only): how far the cloth's state moves in 15 steps when its tracks
(the pins' targets and capsules) are perturbed by Gaussian noise of 1e-9, 1e-7 and 1e-6 m,
from the test walk's t = 0 state: why the bundle carries the reference's tracks (docs/cloth.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from takigi.view.browser import run_job  # noqa: E402
from takigi.view.render import viewer_query  # noqa: E402
from takigi.view.server import ViewerServer  # noqa: E402
from tests.browser.cloth_bundle import build_cloth_bundle  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--sensitivity", action="store_true")
    ap.add_argument("--worker", action="store_true")
    a = ap.parse_args()
    if a.sensitivity:
        return sensitivity()
    if a.worker:
        return worker(a)
    with tempfile.TemporaryDirectory() as tmp:
        bundle, _, _ = build_cloth_bundle(Path(tmp) / "bundle", 1.0, 0.5)
        res = {}
        for mode in ("live", "off"):
            steps = [{"expr": f"window.takigi.timeFrames({a.frames}, 0.05)"}]
            if mode == "live":
                c = "window.takigi.app.cloth"
                steps += [{"expr": f"{c}.stats"},
                          {"expr": f"(() => {{ const t0 = performance.now(); for (let i = 0; i < 10; i++) "
                                   f"{c}.writeMesh({c}.solver.x); return (performance.now() - t0) / 10; }})()"},
                          {"expr": "window.takigi.app.renderer.getContext().getParameter(0x1F01)"}]
            with ViewerServer(bundle) as srv:
                out = run_job({"url": f"{srv.url}index.html?{viewer_query(a.width, a.height, camera='closeup', extra={'cloth': mode})}",
                               "width": a.width, "height": a.height, "wait": "window.takigi.ready", "steps": steps},
                              timeout_s=1800)
            res[mode] = out["results"]
    live, off = res["live"][0]["ms_per_frame"], res["off"][0]["ms_per_frame"]
    st, mesh = res["live"][1], res["live"][2]
    print(f"renderer: {res['live'][3]}; load {os.getloadavg()[0]:.1f}; {a.width} x {a.height}, {a.frames} frames")
    print(f"frame with live cloth {live:.1f} ms, with the skinned robe {off:.1f} ms, ratio {live / off:.2f}")
    print(f"cloth step {st['stepMs']:.1f} ms (mean of the last steps, {st['steps']} steps), drawn mesh rewrite "
          f"(positions, normals, tangents) {mesh:.2f} ms; the 60 Hz budget is 16.7 ms")
    return 0


def worker(a) -> int:
    app, c = "window.takigi.app", "window.takigi.app.cloth"
    frames = (f"new Promise((resolve) => {{ const a = {app}, sync = a.syncCloth.bind(a), draw = a.render.bind(a); "
              f"let cloth = 0, frame = 0, n = 0; a.syncCloth = () => {{ const t0 = performance.now(); sync(); cloth += performance.now() - t0; }}; "
              f"a.render = () => {{ const t0 = performance.now(); draw(); frame += performance.now() - t0; "
              f"if (++n === {a.frames}) {{ window.takigi.playback.paused = true; a.syncCloth = sync; a.render = draw; "
              f"resolve({{cloth: cloth / n, frame: frame / n, stats: {{...{c}.stats}}}}); }} }}; "
              f"window.takigi.playback.paused = false; }})")
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        bundle, _, _ = build_cloth_bundle(Path(tmp) / "bundle", 1.0, 0.5)
        for name, flag in (("worker", 1), ("main thread", 0)):
            q = viewer_query(a.width, a.height, camera="closeup", fire="off", mode="interactive",
                             extra={"paused": 1, "t": 0.1, "clothworker": flag})
            with ViewerServer(bundle) as srv:
                out = run_job({"url": f"{srv.url}index.html?{q}", "width": a.width, "height": a.height,
                               "wait": "window.takigi.ready", "steps": [{"expr": frames}]}, timeout_s=1800)
            res[name] = out["results"][0]
    print(f"load {os.getloadavg()[0]:.1f}; {a.width} x {a.height}, {a.frames} frames of the interactive viewer, clock running")
    for name, r in res.items():
        st = r["stats"]
        print(f"{name:12s}: main thread's cloth {r['cloth']:7.2f} ms a frame = {r['cloth'] / (1000 / 60):.3f} of a 60 Hz frame "
              f"(whole frame {r['frame']:.1f} ms); step {st['stepMs']:.1f} ms, {st['steps']} steps, {st['skipped']} skipped")
    w, m = res["worker"]["cloth"], res["main thread"]["cloth"]
    print(f"main thread's cloth share, worker / main thread: {w / m:.3f}")
    return 0


def sensitivity() -> int:
    import numpy as np

    from takigi.cloth.session import Run, default_setup
    from tests.browser.walk_clip import walk_clip

    run = Run(default_setup(), walk_clip(duration_s=1.0))
    run.advance_to(0.0)
    k0, s = run.k, run.solver
    x0, v0, p0, c0 = s.x.copy(), s.v.copy(), s.pins.copy(), s.caps.copy()

    def go(eps: float, n: int = 15) -> np.ndarray:
        rng = np.random.default_rng(0)
        s.x[:], s.v[:] = x0, v0
        s.pins, s.caps = p0 + eps * rng.standard_normal(p0.shape), c0 + eps * rng.standard_normal(c0.shape)
        for i in range(1, n + 1):
            p, c = run.tracks(k0 + i)
            s.step(p + eps * rng.standard_normal(p.shape), c + eps * rng.standard_normal(c.shape))
        return s.x.copy()

    ref = go(0.0)
    for eps in (1e-9, 1e-7, 1e-6):
        d = np.linalg.norm(go(eps) - ref, axis=1)
        print(f"tracks perturbed by {eps:g} m: after 15 steps the cloth moved by up to {d.max() * 1000:.3f} mm, "
              f"{int((d > 1e-5).sum())} of {len(d)} vertices by more than 0.01 mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
