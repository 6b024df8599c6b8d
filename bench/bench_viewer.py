"""Per-pixel cost of the BTF costume shader against three.js MeshPhysicalMaterial (issue 7,
issue 21 item 3), in one headless Debian chromium run, for two views:

- `audience`: the bundle's default camera (the Shiro-shoin seat; the costume is ~1 % of the
  pixels, so the frame ratio says little about the shader);
- `closeup`: the camera 0.6 m from the performer's chest (joint Spine2, bind pose:
  `motion=off`) on the line towards the audience seat, 40 degree field of view, so the costume
  fills the frame (the ID pass's costume share is printed).

Each view is timed with shadows + reflection off and on. Per round the costume is drawn with
three materials back to back, in alternating order (drift of the shared machine hits all):
`btf` (takigi's shader), `physical` (MeshPhysicalMaterial, anisotropy 0.8, the pattern map:
App.setCostumeMode('physical'), the baseline) and `basic` (a skinned constant-colour ShaderMaterial:
the cost floor of the same geometry, depth and passes). The per-pixel ratio is

    (T_btf - T_basic) / (T_physical - T_basic)

per round (T = ms per frame), its median the headline with every round printed; the
whole-frame ratio T_btf / T_physical is printed beside it. Every frame ends with a 1-pixel
readPixels so the GPU work is inside the time (EXT_disjoint_timer_query is not exposed by
SwiftShader); the renderer string is printed. T is the CPU time of the browser's processes
over the timed frames (bench_viewer_cpu.py: without a GPU, WebGL2 runs on SwiftShader on the
CPU, and on a shared machine wall time is mostly waiting for a core); `--wall` takes wall
time instead, and the other measure's ratio is printed beside the headline.

`--ablate` adds the levers switched off (no fold, no cull, trilinear over the whole level
interval); `--profile` adds the shader cut down term by term (PROFILE below: BTF_ABLATE of
btf_common.glsl) and prints the light counts the loops see and the taps and level per costume
pixel (an ablation pass that writes them as colour).

    python bench/bench_viewer.py [BUNDLE] [--frames 3] [--rounds 3] [--width 640 --height 360]
                                 [--views audience,closeup] [--settings off,on] [--ablate] [--profile] [--wall]

BUNDLE defaults to the default bundle (`takigi.scene.bundle.build_bundle`, cached under
out/cache/bench_viewer/); `--fixture` takes the browser tests' fixture bundle instead.
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

CLOSEUP_DISTANCE_M = 0.6
CLOSEUP_JOINT = "Spine2"
MODES = ("btf", "physical", "basic")

# JS run in the page: the renderer string.
JS_RENDERER = ("(() => { const gl = window.takigi.app.renderer.getContext(); const e = gl.getExtension('WEBGL_debug_renderer_info');"
               " return e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER); })()")

# JS: the costume's material. 'basic' = a constant-colour ShaderMaterial (skinned; built once,
# kept on the app object); the others go through the viewer's own setCostumeMode.
JS_COSTUME = """((mode) => { const a = window.takigi.app;
  if (mode === 'basic') {
    if (!a._benchBasic) a._benchBasic = new a.btfMaterial.constructor({ side: 2,
      vertexShader: '#include <common>\\n#include <skinning_pars_vertex>\\nvoid main() {\\n#include <skinbase_vertex>\\n#include <begin_vertex>\\n#include <skinning_vertex>\\n#include <project_vertex>\\n}',
      fragmentShader: 'void main() { gl_FragColor = vec4( 0.5, 0.4, 0.3, 1.0 ); }' });
    for (const m of a.fabric) m.material = a._benchBasic; a.costumeMode = 'basic';
  } else {
    a.setCostumeMode(mode === 'physical' ? 'physical' : 'btf');
    // ablations: 'btf-nofold' without the per-draw fold of weak static lights into the SH,
    // 'btf-nocull' without that and without the per-pixel specular cull (every lobe shaded)
    const u = a.rig.uniforms;
    if (u.uBtfCull && a._benchCull === undefined) { a._benchCull = u.uBtfCull.value; a._benchFold = u.uBtfStaticFold ? u.uBtfStaticFold.value : 0; }
    if (u.uBtfCull) u.uBtfCull.value = mode === 'btf-nocull' ? 0 : a._benchCull;
    if (u.uBtfStaticFold) u.uBtfStaticFold.value = mode === 'btf-nocull' || mode === 'btf-nofold' ? 0 : a._benchFold;
    // profiling (--profile): 'btf-aN' compiles the shader with BTF_ABLATE = N (btf_fetch.glsl),
    // 'btf-0lights' leaves only the SH term (no static light, no fire in the loops)
    const mat = a.btfMaterial, ab = mode.startsWith('btf-a') ? Number(mode.slice(5)) : 0;
    if ((mat.defines.BTF_ABLATE || 0) !== ab) { if (ab) mat.defines.BTF_ABLATE = ab; else delete mat.defines.BTF_ABLATE; mat.needsUpdate = true; }
    if (!a.rig._benchUpdate) { a.rig._benchUpdate = a.rig.update; a.rig.update = function (t) { this._benchUpdate(t);
      if (this._benchNoLights) { this.uniforms.uNumStatic.value = 0; this.uniforms.uNumFires.value = 0; this.uniforms.uNumDyn.value = 0; } }; }
    a.rig._benchNoLights = mode === 'btf-0lights';
    // 'btf-trilinear': the level blend over the whole level interval (btf_fetch.glsl uBtfLevelBlend = 1)
    const lb = mat.uniforms.uBtfLevelBlend;
    if (lb) { if (a._benchBlend === undefined) a._benchBlend = lb.value; lb.value = mode === 'btf-trilinear' ? 1 : a._benchBlend; }
  }
  return mode; })"""

# JS: camera `dist` m from joint `joint` (still pose) on the horizontal line towards the
# default camera, looking at the joint; returns the eye and target.
JS_CLOSEUP = """((joint, dist, fov) => { const a = window.takigi.app;
  a.setCamera(a.bundle.defaultCamera);
  const p = a.jointWorldPositions([joint], 0)[joint];
  const c = a.camera.position; let dx = c.x - p[0], dz = c.z - p[2]; const n = Math.hypot(dx, dz) || 1;
  dx /= n; dz /= n;
  a.follow = null;
  a.camera.fov = fov; a.camera.near = 0.05;
  a.camera.position.set(p[0] + dist * dx, p[1], p[2] + dist * dz);
  a.controls.target.set(p[0], p[1], p[2]); a.camera.lookAt(p[0], p[1], p[2]);
  a.camera.updateProjectionMatrix(); a.controls.update();
  return { eye: a.camera.position.toArray(), target: p }; })"""


# --profile: mode -> what it leaves of the BTF shader (btf_fetch.glsl BTF_ABLATE; bench JS above)
PROFILE = {
    "btf": "full shader (default: cull + fold)",
    "btf-nofold": "every static light in the loops (no fold)",
    "btf-trilinear": "the level blend over the whole level interval (uBtfLevelBlend = 1)",
    "btf-0lights": "no light in the loops (SH term only, all taps and lobes)",
    "btf-a1": "diffuse term only (no lobe fetched or shaded)",
    "btf-a2": "one lobe (k = 0 only)",
    "btf-a3": "texel fetches + unpacking only (no light sum)",
    "btf-a4": "SH term only per tap (layer-0 fetch)",
    "btf-a5": "one tap (nearest texel of one level), full light sums",
}


def profile_steps(views):
    """After the timing rounds: the light counts the shader loops over, and the ID pass plus the
    tap-count pass (BTF_ABLATE 6: red = taps / 8, green = lod / 8) of each view."""
    steps = []
    for view in views:
        if view == "closeup":
            steps.append({"expr": f"{JS_CLOSEUP}({json.dumps(CLOSEUP_JOINT)}, {CLOSEUP_DISTANCE_M}, 40)"})
        else:
            steps.append({"expr": "(window.takigi.app.setCamera(window.takigi.app.bundle.defaultCamera), 'default')"})
        steps.append({"expr": f"({JS_COSTUME}('btf'), window.takigi.app.setTime(0), (() => {{ const u = window.takigi.app.rig.uniforms;"
                              " return {static: u.uNumStatic.value, fires: u.uNumFires.value, dyn: u.uNumDyn.value}; })())"})
        steps.append({"expr": "window.takigi.renderIdsAt(0)"})
        steps.append({"expr": f"({JS_COSTUME}('btf-a6'), window.takigi.renderAt(0))"})
        steps.append({"expr": f"({JS_COSTUME}('btf'), 1)"})
    return steps


def _png(data_url):
    import base64

    import numpy as np
    from PIL import Image
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(data_url.split(",", 1)[1]))).convert("RGB"))


def print_profile(views, settings, times, extra):
    """The per-term table: each mode's per-pixel cost against MeshPhysical (same rounds)."""
    import numpy as np
    it = iter(extra)
    for view in views:
        next(it)
        counts = next(it)
        ids = _png(next(it))
        taps = _png(next(it))
        next(it)
        mask = (ids[..., 0] > 250) & (ids[..., 2] < 5)
        n_taps = np.rint(taps[..., 0][mask] / 255 * 8).astype(int)
        lod = taps[..., 1][mask] / 255 * 8
        hist = ", ".join(f"{k}: {np.mean(n_taps == k):.0%}" for k in range(1, 9) if np.mean(n_taps == k) >= 0.005)
        print()
        print(f"profile, {view}: the loops see {counts['static']} static lights, {counts['fires']} fires, {counts['dyn']} dynamic; "
              f"taps per costume pixel: mean {n_taps.mean():.2f} ({hist}); level: median {np.median(lod):.2f} "
              f"(5-95 %: {np.percentile(lod, 5):.2f}-{np.percentile(lod, 95):.2f})")
        for setting in settings:
            b, p = times[(view, setting, "basic")], times[(view, setting, "physical")]
            full = [t - bb for t, bb in zip(times[(view, setting, "btf")], b)]
            print()
            print(f"| {view}, shadows + reflection {setting}: what is left of the shader | ms | per-pixel ratio to MeshPhysical | share of the full BTF's increment |")
            print("|---|---|---|---|")
            for m, what in PROFILE.items():
                t = times[(view, setting, m)]
                per = [(tt - bb) / (pp - bb) for tt, pp, bb in zip(t, p, b) if pp - bb > 0.05 * bb]
                share = statistics.median([(tt - bb) / f for tt, bb, f in zip(t, b, full) if f > 0] or [float("nan")])
                print(f"| `{m}`: {what} | {statistics.median(t):.0f} | {statistics.median(per) if per else float('nan'):.2f} | {share:.2f} |")


# JS: n frames of the current costume mode, each finished by a 1-pixel readback (as
# window.takigi.timeFrames), after one warm-up frame (compiles); returns the wall ms per frame
# and the epoch instants (ms) around the timed frames, for the CPU sampler (bench_viewer_cpu.py).
JS_TIME = """((n) => { const a = window.takigi.app, gl = a.renderer.getContext(), px = new Uint8Array(4);
  const frame = (t) => { a.setTime(t); a.render(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); };
  frame(0);
  const t0 = performance.timeOrigin + performance.now();
  for (let i = 0; i < n; i++) frame((i + 1) / 60);
  const t1 = performance.timeOrigin + performance.now();
  return { ms_per_frame: (t1 - t0) / n, t0, t1, frames: n }; })"""


def default_bundle() -> tuple[Path, str]:
    from takigi.scene.bundle import BundleOptions, build_bundle
    out = ROOT / "out" / "cache" / "bench_viewer" / "default_bundle"
    if not (out / "bundle.json").exists():
        build_bundle(out, BundleOptions(quiet=True))
    return out, "default bundle (takigi.scene.bundle.build_bundle)"


def fixture_bundle() -> tuple[Path, str]:
    from tests.browser.fixture_bundle import build_fixture_bundle
    out = ROOT / "out" / "cache" / "bench_viewer" / "fixture_bundle"
    if not (out / "bundle.json").exists():
        build_fixture_bundle(out, mask_size=(1280, 960), swatch=64)
    return out, "fixture bundle (tests/browser/fixture_bundle.py)"


def costume_share(png_data_url: str) -> float:
    """Fraction of the frame's pixels the ID pass marks as costume (red 255, blue 0)."""
    import base64

    import numpy as np
    from PIL import Image
    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(png_data_url.split(",", 1)[1]))).convert("RGB"))
    return float(np.mean((img[..., 0] > 250) & (img[..., 2] < 5)))


def plan(views, settings, rounds, frames, modes=MODES):
    """Browser steps and, for each timing step, its (view, setting, mode) key."""
    steps, keys = [{"expr": JS_RENDERER}], []
    for view in views:
        if view == "closeup":
            steps.append({"expr": f"{JS_CLOSEUP}({json.dumps(CLOSEUP_JOINT)}, {CLOSEUP_DISTANCE_M}, 40)"})
        else:
            steps.append({"expr": "(window.takigi.app.setCamera(window.takigi.app.bundle.defaultCamera), 'default')"})
        steps.append({"expr": "window.takigi.renderIdsAt(0)"})
        for setting in settings:
            on = "true" if setting == "on" else "false"
            steps.append({"expr": f"(window.takigi.setOption('shadows', {on}), window.takigi.setOption('reflection', {on}), '{setting}')"})
            for r in range(rounds):
                order = modes if r % 2 == 0 else modes[::-1]
                for mode in order:
                    steps.append({"expr": f"({JS_COSTUME}('{mode}'), {JS_TIME}({frames}))"})
                    keys.append((view, setting, mode))
    return steps, keys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle", nargs="?")
    ap.add_argument("--frames", type=int, default=3, help="frames per mode per round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--views", default="audience,closeup")
    ap.add_argument("--settings", default="off,on", help="shadows + reflection: off, on or both")
    ap.add_argument("--fixture", action="store_true", help="the tests' fixture bundle")
    ap.add_argument("--viewer-dir", help="a built viewer to serve instead of viewer/dist (e.g. an older commit's build)")
    ap.add_argument("--wall", action="store_true",
                    help="ratios from wall-clock frame times instead of the browser's CPU time")
    ap.add_argument("--json", help="also write the per-round times here (JSON)")
    ap.add_argument("--ablate", action="store_true",
                    help="also time the BTF with the specular cull off (btf-nocull)")
    ap.add_argument("--profile", action="store_true",
                    help="also time the BTF per term (PROFILE: diffuse only, one lobe, fetches only, SH only, one tap, "
                         "lights 0 / default / fold off) and print where each pixel's taps go")
    args = ap.parse_args(argv)
    views = [v for v in args.views.split(",") if v]
    settings = [s for s in args.settings.split(",") if s]
    if not set(views) <= {"audience", "closeup"} or not set(settings) <= {"off", "on"} or not views or not settings:
        ap.error("--views takes audience,closeup; --settings takes off,on")

    from bench_viewer_cpu import CpuSampler
    from takigi.view.browser import console_errors, run_job
    from takigi.view.render import viewer_query
    from takigi.view.server import ViewerServer

    if args.bundle:
        bundle, what = Path(args.bundle), "user bundle"
    else:
        bundle, what = fixture_bundle() if args.fixture else default_bundle()
    q = viewer_query(args.width, args.height, mode="render", still=True)
    modes = MODES + (("btf-nofold", "btf-nocull", "btf-trilinear") if args.ablate else ())
    if args.profile:
        modes += tuple(m for m in PROFILE if m not in modes)
    steps, keys = plan(views, settings, args.rounds, args.frames, modes)
    if args.profile:
        steps += profile_steps(views)
    with ViewerServer(bundle, viewer_dir=args.viewer_dir) as srv, CpuSampler() as cpu:
        out = run_job({"url": f"{srv.url}index.html?{q}", "width": args.width, "height": args.height,
                       "wait": "window.takigi.ready", "steps": steps}, timeout_s=3600)
    if out.get("page_text") or out.get("wait_error"):
        print(f"viewer error: {out.get('page_text') or out.get('wait_error')}", file=sys.stderr)
        return 1
    res = iter(out["results"])
    renderer = next(res)
    times: dict = {}    # CPU ms per frame of the browser's processes (the default measure)
    wall: dict = {}     # wall ms per frame
    share: dict = {}
    for view in views:
        next(res)                                     # the camera step
        share[view] = costume_share(next(res))        # the ID pass
        for setting in settings:
            next(res)                                 # the options step
            for r in range(args.rounds):
                for mode in (modes if r % 2 == 0 else modes[::-1]):
                    r = next(res)
                    wall.setdefault((view, setting, mode), []).append(r["ms_per_frame"])
                    times.setdefault((view, setting, mode), []).append(
                        1e3 * cpu.cpu_between(r["t0"] / 1e3, r["t1"] / 1e3) / r["frames"])
    measured = "wall ms" if args.wall else "CPU ms of the browser's processes"
    cpu_times = times
    if args.wall:
        times = wall
    extra = list(res)
    errs = console_errors(out)
    print(f"bundle: {bundle} ({what}); viewer: {args.viewer_dir or 'viewer/dist'}")
    print(f"renderer: {renderer}; {args.width}x{args.height}, {args.rounds} rounds x {args.frames} frames per material; "
          f"times: {measured} per frame"
          f"{'; console errors: ' + '; '.join(errs) if errs else ''}")
    print()
    print("| view | costume share of pixels | shadows + reflection | basic ms | MeshPhysical ms | BTF ms | "
          "per-pixel ratio (median of rounds) | per-round | frame ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    summary = {}
    for view in views:
        for setting in settings:
            b, p, t = (times[(view, setting, m)] for m in ("basic", "physical", "btf"))
            per = [(tb - bb) / (pp - bb) if pp - bb > 0.05 * bb else float("nan") for tb, pp, bb in zip(t, p, b)]
            # a round where MeshPhysical is within 5 % of the floor (the audience view: the
            # costume is ~1 % of the pixels) cannot give a per-pixel ratio: nan, left out
            ok = [x for x in per if x == x]
            ratio = statistics.median(ok) if ok else float("nan")
            frame = statistics.median([tb / pp for tb, pp in zip(t, p)])
            summary[(view, setting)] = ratio
            print(f"| {view} | {share[view]:.1%} | {setting} | {statistics.median(b):.0f} | {statistics.median(p):.0f} | "
                  f"{statistics.median(t):.0f} | **{ratio:.2f}** | {', '.join(f'{x:.2f}' for x in per)} | {frame:.2f} |")
    if args.ablate:
        print()
        print("| view | shadows + reflection | per-pixel ratio: no cull, no fold | + specular cull | + static fold, "
              "level blend window 0.5 (default) | default, trilinear over the whole interval |")
        print("|---|---|---|---|---|---|")
        for view in views:
            for setting in settings:
                row = []
                for m in ("btf-nocull", "btf-nofold", "btf-trilinear"):
                    b, p, t0 = (times[(view, setting, x)] for x in ("basic", "physical", m))
                    ok0 = [(tb - bb) / (pp - bb) for tb, pp, bb in zip(t0, p, b) if pp - bb > 0.05 * bb]
                    row.append(statistics.median(ok0) if ok0 else float("nan"))
                print(f"| {view} | {setting} | {row[0]:.2f} | {row[1]:.2f} | {summary[(view, setting)]:.2f} | {row[2]:.2f} |")
    if args.profile:
        print_profile(views, settings, times, extra)
    print()
    for (view, setting), ratio in summary.items():
        target = " (target <= 2.5: " + ("met" if ratio <= 2.5 else "NOT met") + ")" if view == "closeup" else ""
        print(f"per-pixel ratio BTF / MeshPhysical, {view}, shadows+reflection {setting}: {ratio:.2f}{target}")
        other, what = (cpu_times, "CPU") if args.wall else (wall, "wall-clock")
        b, p, t = (other[(view, setting, m)] for m in ("basic", "physical", "btf"))
        per = [(tb - bb) / (pp - bb) for tb, pp, bb in zip(t, p, b) if pp - bb > 0.05 * bb]
        print(f"  the same from {what} times: {statistics.median(per) if per else float('nan'):.2f} "
              f"(rounds {', '.join(f'{x:.2f}' for x in per)})")
    if args.json:
        from takigi.atomic import atomic_file
        with atomic_file(args.json) as tmp:
            Path(tmp).write_text(json.dumps({"renderer": renderer, "share": share,
                                             "times": {"/".join(k): v for k, v in times.items()},
                                             "wall": {"/".join(k): v for k, v in wall.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
