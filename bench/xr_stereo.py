"""Stereo against mono frame time at the same resolution per eye, and each pass's cost
(issue 24; docs/exhibit.md, "Frame budget"), in one headless Debian chromium run.

The page is viewer/xr-emulate.html: iwer's emulated Meta Quest 3 over navigator.xr, the
viewer's WebXR mode on three.js's WebXRManager. Per round, back to back on the same page:

- mono: `window.takigi.timeFrames(n)` at EW x EH (the desktop camera, one view);
- stereo: a WebXR session on a canvas 2 EW x EH (two EW x EH eyes side by side), the XR loop's
  frames timed by `window.takigi.xr.timeFrames(n)` (render + 1-pixel readback, as mono).

The headline is the median over rounds of stereo / mono. Then, on the desktop at EW x EH, one
pass at a time is taken away (frame time with it minus without: its cost): the floor
reflection, the PCSS shadow maps and their taps, near-field fires beyond 2, and each quality
tier's frame time. Every frame ends with a 1-pixel readPixels so the GPU work is inside the
time. Without a GPU, WebGL2 runs on SwiftShader (CPU): absolute times are CPU times.

    python bench/xr_stereo.py [BUNDLE] [--eye 160x160] [--frames 4] [--rounds 3]

BUNDLE defaults to the browser tests' fixture bundle (built into a temporary folder).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle", nargs="?", default=None)
    ap.add_argument("--eye", default="160x160", help="per-eye resolution WxH")
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    ew, eh = (int(x) for x in a.eye.split("x"))
    from takigi.view.browser import console_errors, run_job
    from takigi.view.server import ViewerServer

    tmp = None
    bundle = a.bundle
    if bundle is None:
        from tests.browser.fixture_bundle import build_fixture_bundle
        tmp = tempfile.TemporaryDirectory()
        bundle = build_fixture_bundle(Path(tmp.name) / "bundle")
    n = a.frames
    mono = (f"(() => {{ window.takigi.app.setSize({ew}, {eh}); window.takigi.timeFrames(1); "
            f"const r = window.takigi.timeFrames({n}); window.takigi.app.setSize({2 * ew}, {eh}); return r.ms_per_frame; }})()")
    wait_xr = ("new Promise(res => { const n0 = window.takigi.xr.state().frames; const f = () => "
               "(window.takigi.xr.state().frames >= n0 + 2 ? res(1) : setTimeout(f, 20)); f(); })")
    stereo = f"window.takigi.xr.timeFrames({n}).then(ms => ms.reduce((a, b) => a + b, 0) / ms.length)"
    steps = [{"expr": "window.takigi.app.renderer.getContext().getParameter(window.takigi.app.renderer.getContext().VERSION) + ' / ' + (() => { const gl = window.takigi.app.renderer.getContext(); const e = gl.getExtension('WEBGL_debug_renderer_info'); return e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : '?'; })()"}]
    for _ in range(a.rounds):
        steps += [{"expr": mono}, {"expr": "window.takigi.xr.enter().then(() => 1)"}, {"expr": wait_xr},
                  {"expr": stereo}, {"expr": "window.takigi.xr.exit().then(() => 1)"}]
    passes = [
        ("all on (high tier)", "1"),
        ("reflection off", "(window.takigi.app.reflectionOn = false, 1)"),
        ("reflection on again", "(window.takigi.app.reflectionOn = true, 1)"),
        ("fires beyond 2 off", "(window.takigi.app.maxFires = 2, 1)"),
        ("all fires again", "(window.takigi.app.maxFires = Infinity, 1)"),
        ("shadows off", "(window.takigi.setOption('shadows', false), 1)"),
        ("shadows on again", "(window.takigi.setOption('shadows', true), 1)"),
    ] + [(f"tier {t}", f"(window.takigi.quality.set('{t}'), 1)") for t in ("medium", "low", "minimal", "high")]
    for _, expr in passes:
        steps += [{"expr": expr}, {"expr": mono}]
    url_q = f"w={2 * ew}&h={eh}&gui=0&paused=1&t=2"
    with ViewerServer(bundle) as srv:
        out = run_job({"url": f"{srv.url}xr-emulate.html?{url_q}", "width": 2 * ew, "height": eh,
                       "wait": "window.takigi.ready", "steps": steps}, timeout_s=3600)
    if out.get("wait_error") or out.get("page_text") or console_errors(out):
        print(json.dumps(out)[:3000])
        return 1
    r = out["results"]
    print(f"renderer: {r[0]}")
    print(f"bundle: {bundle}; per eye {ew}x{eh}; {n} frames a measurement")
    ratios = []
    for k in range(a.rounds):
        m, s = r[1 + 5 * k], r[1 + 5 * k + 3]
        ratios.append(s / m)
        print(f"round {k}: mono {m:8.1f} ms   stereo {s:8.1f} ms   ratio {s / m:.2f}")
    print(f"stereo / mono (median of rounds): {statistics.median(ratios):.2f}  (target <= 1.6)")
    base = 1 + 5 * a.rounds
    times = [r[base + 2 * i + 1] for i in range(len(passes))]
    for (name, _), t in zip(passes, times):
        print(f"  {name:22s} {t:8.1f} ms/frame (mono, {ew}x{eh})")
    on = times[0]
    print(f"cost of the reflection pass:      {on - times[1]:7.1f} ms")
    print(f"cost of fires beyond the first 2: {times[2] - times[3]:7.1f} ms")
    print(f"cost of PCSS shadows:             {times[4] - times[5]:7.1f} ms")
    if tmp:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
