"""Stereo against mono frame time at the same resolution per eye, and each pass's cost
(issue 24; docs/exhibit.md, "Frame budget"), in one headless Debian chromium run.

The page is viewer/xr-emulate.html: iwer's emulated Meta Quest 3 over navigator.xr, the
viewer's WebXR mode on three.js's WebXRManager. Per round, back to back on the same page:

- stereo: a WebXR session on a canvas 2 EW x EH (two EW x EH eyes side by side);
- mono: a WebXR session of the same emulated device with stereo off (iwer's
  `stereoEnabled = false`) on a canvas EW x EH: the left view fills it, the right view keeps
  a zero-width viewport, so mono still pays the second view's draw calls and vertex work but
  not its pixels; and a session's view may keep the canvas width of an earlier session
  (tests/browser/test_xr.py found 160 px where 80 was set), so check the view widths before
  reading the ratio as per-eye (docs/exhibit.md, "Measured results");

both timed by `window.takigi.xr.timeFrames(n)` on the XR loop's own frames (App.render plus a
1-pixel readback), so the two differ only in the number of eyes.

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

    def session(stereo: bool) -> list[dict]:
        w = 2 * ew if stereo else ew
        return [{"expr": f"(window.takigiXrDevice.stereoEnabled = {str(stereo).lower()}, window.takigi.app.setSize({w}, {eh}), 1)"},
                {"expr": "window.takigi.xr.enter().then(() => 1)"}, {"expr": wait_xr},
                {"expr": f"window.takigi.xr.timeFrames({n}).then(ms => ms.reduce((a, b) => a + b, 0) / ms.length)"},
                {"expr": "window.takigi.xr.exit().then(() => 1)"}]
    wait_xr = ("new Promise(res => { const n0 = window.takigi.xr.state().frames; const f = () => "
               "(window.takigi.xr.state().frames >= n0 + 2 ? res(1) : setTimeout(f, 20)); f(); })")
    steps = [{"expr": "window.takigi.app.renderer.getContext().getParameter(window.takigi.app.renderer.getContext().VERSION) + ' / ' + (() => { const gl = window.takigi.app.renderer.getContext(); const e = gl.getExtension('WEBGL_debug_renderer_info'); return e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : '?'; })()"}]
    for k in range(a.rounds):                      # alternating order: drift hits both
        order = (True, False) if k % 2 == 0 else (False, True)
        for st in order:
            steps += session(st)
    # each pass off and on, twice, interleaved (a toggle of shadows recompiles: the warm-up frame)
    toggles = [("reflection", "(window.takigi.app.reflectionOn = {on}, 1)"),
               ("fires beyond the 2 strongest", "(window.takigi.app.maxFires = {on} ? Infinity : 2, 1)"),
               ("PCSS shadow maps", "(window.takigi.setOption('shadows', {on}), 1)")]
    passes = []
    for name, expr in toggles:
        for _ in range(2):
            for on in ("true", "false"):
                passes.append((f"{name} {'on' if on == 'true' else 'off'}", expr.format(on=on)))
    passes += [(f"tier {t}", f"(window.takigi.quality.set('{t}'), 1)") for t in ("high", "medium", "low", "minimal")]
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
        res = {}
        order = (True, False) if k % 2 == 0 else (False, True)
        for i, st in enumerate(order):
            res[st] = r[1 + 10 * k + 5 * i + 3]
        ratios.append(res[True] / res[False])
        print(f"round {k}: mono {res[False]:8.1f} ms   stereo {res[True]:8.1f} ms   ratio {res[True] / res[False]:.2f}")
    print(f"stereo / mono at {ew}x{eh} per eye (median of {a.rounds} rounds): {statistics.median(ratios):.2f}  (target <= 1.6)")
    base = 1 + 10 * a.rounds
    times = [r[base + 2 * i + 1] for i in range(len(passes))]
    for (name, _), t in zip(passes, times):
        print(f"  {name:36s} {t:8.1f} ms/frame (desktop, {ew}x{eh})")
    for j, (name, _) in enumerate(toggles):
        d = [times[4 * j + 2 * i] - times[4 * j + 2 * i + 1] for i in range(2)]
        print(f"cost of {name}: {statistics.mean(d):7.1f} ms a frame (on - off: {d[0]:.1f}, {d[1]:.1f})")
    if tmp:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
