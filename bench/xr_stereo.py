"""Stereo against mono frame time at one resolution per eye, in one headless chromium run, and
what each per-frame pass costs (issue 24; docs/exhibit.md, "Frame budget").

The page is viewer/xr-emulate.html: iwer's emulated Meta Quest 3 over navigator.xr, the
viewer's WebXR path on three.js's WebXRManager. `window.takigiXrEmulate.setEyes(views, w, h)`
(viewer/src/xrEmulate.ts) fixes what the next session draws:

- mono: one XR view of EW x EH in an EW x EH framebuffer (the viewer pose lists one view;
  iwer's own mono would keep a zero-width second view that three.js still draws);
- stereo: two views of EW x EH side by side in a 2 EW x EH framebuffer;

the same device, projection (iwer's: 90 degrees vertical, aspect EW / EH), seat, clock and
code path. The bench reads back what each session drew (three's eye cameras and viewports, the
drawing buffer, the device's projections) and refuses to report a ratio if mono is not one
EW x EH view or stereo not two, or if their projections differ.

Sessions alternate mono, stereo, mono, stereo, ... (`--rounds` pairs, the order flipped every
other round so that drift hits both); each times `--frames` XR frames after two warm-up frames:
the loop's whole frame (clock step: lights, flicker, sky, flames, pose; cloth; mirror; shadow
maps; the eyes) up to gl.finish() and a 1-pixel readPixels. The clock runs (speed 1), as in a
performance. Reported: every frame, each session's median, the ratio of each adjacent pair's
medians, and the median and range of those ratios.

Then `--profile-rounds` more mono and stereo sessions are profiled (`--profile` frames each,
viewer/src/framePasses.ts): render-target binds and draw calls per kind of target (shadow maps,
mirror, sky, eyes) and each pass's time, each pass ended by a synchronous 1-pixel readback;
and the mirror's per-eye difference (window.takigi.xr.reflectionDifference: each eye with its
own mirror image against the shared one from the eyes' union camera).

Without a GPU, WebGL2 runs on SwiftShader (CPU): times are CPU times on a shared machine,
and the load average (printed) moves them; the ratio of adjacent sessions is what to read.

    python bench/xr_stereo.py [BUNDLE] [--eye 160x160] [--frames 4] [--rounds 4] [--profile 2]
                              [--profile-rounds 2] [--json OUT]

BUNDLE defaults to the browser tests' fixture bundle (built into a temporary folder).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WAIT2 = ("new Promise(res => { const n0 = window.takigi.xr.state().frames; const f = () => "
         "(window.takigi.xr.state().frames >= n0 + 2 ? res(1) : setTimeout(f, 20)); f(); })")
RENDERER = ("(() => { const gl = window.takigi.app.renderer.getContext(); const e = gl.getExtension('WEBGL_debug_renderer_info'); "
            "return gl.getParameter(gl.VERSION) + ' / ' + (e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : '?'); })()")


def session(views: int, ew: int, eh: int, body: list[dict]) -> list[dict]:
    """Steps of one XR session of `views` views of ew x eh: set-up, warm-up, what it drew, body, exit."""
    return [{"expr": f"(window.takigiXrEmulate.setEyes({views}, {ew}, {eh}), 1)"},
            {"expr": "window.takigi.xr.enter().then(() => 1)"}, {"expr": WAIT2},
            {"expr": "JSON.stringify(window.takigi.xr.state())"}, *body,
            {"expr": "window.takigi.xr.exit().then(() => 1)"}]


def check_drawn(st: dict, views: int, ew: int, eh: int) -> list[str]:
    """What is wrong with a session's recorded frame against `views` views of ew x eh."""
    bad = []
    cams = st["cameras"]
    want = [[i * ew, 0, ew, eh] for i in range(views)]
    if [c["viewport"] for c in cams] != want:
        bad.append(f"viewports {[c['viewport'] for c in cams]} != {want}")
    if st.get("drawingBuffer") != [views * ew, eh]:
        bad.append(f"drawing buffer {st.get('drawingBuffer')} != {[views * ew, eh]}")
    if len(st["views"]) != views:
        bad.append(f"{len(st['views'])} device views, not {views}")
    return bad


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle", nargs="?", default=None)
    ap.add_argument("--eye", default="160x160", help="per-eye resolution WxH")
    ap.add_argument("--frames", type=int, default=4, help="timed frames a session")
    ap.add_argument("--rounds", type=int, default=4, help="mono + stereo pairs")
    ap.add_argument("--profile", type=int, default=2, help="profiled frames of one mono and one stereo session (0: none)")
    ap.add_argument("--profile-rounds", type=int, default=2, help="profiled mono + stereo pairs, interleaved")
    ap.add_argument("--json", default=None, help="write every number to this JSON file")
    a = ap.parse_args()
    ew, eh = (int(x) for x in a.eye.lower().split("x"))
    from takigi.view.browser import console_errors, run_job
    from takigi.view.server import ViewerServer

    tmp = None
    bundle = a.bundle
    if bundle is None:
        from tests.browser.fixture_bundle import build_fixture_bundle
        tmp = tempfile.TemporaryDirectory()
        bundle = build_fixture_bundle(Path(tmp.name) / "bundle")
    steps: list[dict] = [{"expr": RENDERER}]
    plan: list[tuple[str, int, int]] = []          # (kind, views, index of the session's first step)
    timed = [{"expr": f"window.takigi.xr.timeFrames({a.frames})"}]
    for k in range(a.rounds):
        for views in ((1, 2) if k % 2 == 0 else (2, 1)):
            plan.append(("time", views, len(steps)))
            steps += session(views, ew, eh, timed)
    if a.profile:
        # mono, stereo, mono, stereo, ...: interleaved, the last one stereo (reflectionDifference's frame)
        for _ in range(a.profile_rounds):
            for views in (1, 2):
                plan.append(("profile", views, len(steps)))
                steps += session(views, ew, eh, [{"expr": f"window.takigi.xr.countPasses({a.profile}, true).then(JSON.stringify)"}])
        steps.append({"expr": "JSON.stringify(window.takigi.xr.reflectionDifference())"})
    load0 = os.getloadavg()
    with ViewerServer(bundle) as srv:
        out = run_job({"url": f"{srv.url}xr-emulate.html?w={2 * ew}&h={eh}&gui=0&t=2", "width": 2 * ew, "height": eh,
                       "wait": "window.takigi.ready", "steps": steps}, timeout_s=7200)
    load1 = os.getloadavg()
    if out.get("wait_error") or out.get("page_text") or console_errors(out):
        print(json.dumps({k: out.get(k) for k in ("wait_error", "page_text", "page_errors", "console")})[:4000])
        return 1
    r = out["results"]
    print(f"renderer: {r[0]}")
    print(f"bundle: {bundle}; per eye {ew} x {eh}; {a.frames} timed frames a session after 2 warm-up frames; clock running")
    print(f"load average (1 min) at start {load0[0]:.1f}, at end {load1[0]:.1f} (2-core machine shared with other jobs)")
    record: dict = {"renderer": r[0], "eye": [ew, eh], "frames": a.frames, "rounds": a.rounds, "load": [load0[0], load1[0]], "sessions": []}
    bad = []
    proj = {}
    medians = []
    for kind, views, i in plan:
        st = json.loads(r[i + 3])
        bad += [f"{kind} session at step {i} ({views} view(s)): {b}" for b in check_drawn(st, views, ew, eh)]
        proj.setdefault(views, st["cameras"][0]["projection"])
        name = "mono  " if views == 1 else "stereo"
        vp = " + ".join(f"{c['viewport'][2]}x{c['viewport'][3]}" for c in st["cameras"])
        if kind == "time":
            ms = r[i + 4]
            med = statistics.median(ms)
            medians.append((views, med))
            record["sessions"].append({"views": views, "viewports": [c["viewport"] for c in st["cameras"]],
                                       "drawingBuffer": st["drawingBuffer"], "ms": ms, "median": med})
            print(f"{name}: drew {len(st['cameras'])} view(s) {vp} into {st['drawingBuffer'][0]}x{st['drawingBuffer'][1]}; "
                  f"ms/frame {', '.join(f'{x:.0f}' for x in ms)}; median {med:.0f}")
    if proj.get(1) and proj.get(2) and max(abs(x - y) for x, y in zip(proj[1], proj[2])) > 1e-6:
        bad.append(f"mono and stereo projections differ: {proj[1]} vs {proj[2]}")
    if bad:
        print("NOT the same resolution per eye; no ratio reported:\n  " + "\n  ".join(bad))
        return 1
    print(f"verified: mono = 1 view of {ew}x{eh} in a {ew}x{eh} buffer, stereo = 2 views of {ew}x{eh} in a "
          f"{2 * ew}x{eh} buffer, one projection (device view = three's eye camera)")
    ratios = []
    for k in range(a.rounds):                      # --rounds 0: the profile only
        pair = dict(medians[2 * k: 2 * k + 2])
        ratios.append(pair[2] / pair[1])
        print(f"round {k}: mono {pair[1]:7.0f} ms  stereo {pair[2]:7.0f} ms  stereo / mono {ratios[-1]:.2f}")
    record["ratios"] = ratios
    if ratios:
        med = statistics.median(ratios)
        record["ratio_median"] = med
        print(f"stereo / mono at {ew}x{eh} per eye: median {med:.2f} of {a.rounds} rounds (range {min(ratios):.2f}-{max(ratios):.2f}); "
              f"target <= 1.6")
    if a.profile:
        prof: dict[int, list] = {1: [], 2: []}
        for kind, views, i in plan:
            if kind == "profile":
                prof[views] += json.loads(r[i + 4])
        diff = json.loads(r[-1])
        record["profile"] = prof
        record["mirror_difference"] = diff
        names = list(dict.fromkeys(k for v in prof.values() for f in v for k in f["ms"]))
        print(f"\npasses, ms per frame (median of {len(prof[1])} mono and {len(prof[2])} stereo profiled frames, "
              f"{a.profile_rounds} interleaved pairs of sessions; each pass ended by a synchronous readback):")
        print(f"  {'pass':36s} {'mono':>9s} {'stereo':>9s}  drawn")
        tot = {1: 0.0, 2: 0.0}
        for n in names:
            m = {v: statistics.median(f["ms"].get(n, 0.0) for f in prof[v]) for v in (1, 2)}
            tot[1] += m[1]; tot[2] += m[2]
            print(f"  {n:36s} {m[1]:9.1f} {m[2]:9.1f}  {'x views' if n == 'eyes' else 'once a frame'}")
        print(f"  {'sum':36s} {tot[1]:9.1f} {tot[2]:9.1f}  profiled stereo / mono {tot[2] / max(tot[1], 1e-9):.2f}")
        for v in (1, 2):
            f = prof[v][-1]
            print(f"  {('mono' if v == 1 else 'stereo'):6s} frame: render-target binds {f['binds']}, draw calls {f['draws']}, "
                  f"shadow maps rendered {f['shadowMaps']} of {f['shadowLights']} shadow-casting lights")
        for d in diff:
            print(f"  mirror per eye vs shared (eye {d['eye']}): {d['pixels']} reflection pixels, |A-B| mean {d['meanAB']:.2f} "
                  f"p99 {d['p99AB']} max {d['maxAB']} levels; the reflection itself |A-C| mean {d['meanAC']:.1f} levels")
    if a.json:
        from takigi.atomic import write_text_atomic
        write_text_atomic(Path(a.json), json.dumps(record, indent=1))
    if tmp:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
