"""Frame time of the viewer at 1280x720 (issue 7, "must show"): the default scene with the
takigi BTF costume against the same scene with three.js MeshPhysicalMaterial (anisotropy)
on the costume, in the same browser run (headless Debian chromium). Target: ratio <= 1.5.

Everything else (stage, PCSS shadows from the key light and two bonfires, floor reflection,
flames, tone mapping) is identical in both; only the fabric meshes' material changes
(window.takigi.setOption('costume', ...)). Modes alternate A B A B ... so drift of the shared
machine hits both; each frame ends with a 1-pixel readback so the GPU work is inside the
time. Without a GPU, WebGL2 runs on SwiftShader (CPU): the script prints the renderer, and
absolute times are SwiftShader's.

    python bench/bench_viewer.py [BUNDLE] [--frames 6] [--rounds 3] [--camera NAME] [--width 1280 --height 720]

BUNDLE defaults to the default bundle from `takigi scene build` when that command exists,
else the browser tests' fixture bundle (tests/browser/fixture_bundle.py), built under
out/cache/bench_viewer/; the script prints which.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def default_bundle() -> tuple[Path, str]:
    from takigi.errors import TakigiError
    cache = ROOT / "out" / "cache" / "bench_viewer"
    why = "takigi.scene.bundle not available"
    try:
        from takigi.scene.bundle import build_bundle  # the scene engineer's default bundle
        out = cache / "default_bundle"
        try:
            if not (out / "bundle.json").exists():
                build_bundle(out)
            return out, "default bundle (takigi.scene.bundle.build_bundle)"
        except TakigiError as exc:
            why = f"build_bundle failed: {exc}"
    except ImportError:
        pass
    from tests.browser.fixture_bundle import build_fixture_bundle
    out = cache / "fixture_bundle"
    if not (out / "bundle.json").exists():
        build_fixture_bundle(out, mask_size=(1280, 960), swatch=64)
    return out, f"fixture bundle (tests/browser/fixture_bundle.py; {why})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bundle", nargs="?")
    ap.add_argument("--frames", type=int, default=6, help="frames per mode per round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--camera", default=None, help="camera preset (default: the bundle's default_camera)")
    ap.add_argument("--fixture", action="store_true", help="use the tests' fixture bundle even if the default builds")
    args = ap.parse_args(argv)

    from takigi.view.browser import console_errors, run_job
    from takigi.view.render import viewer_query
    from takigi.view.server import ViewerServer

    if args.bundle:
        bundle, what = Path(args.bundle), "user bundle"
    elif args.fixture:
        from tests.browser.fixture_bundle import build_fixture_bundle
        bundle = ROOT / "out" / "cache" / "bench_viewer" / "fixture_bundle"
        if not (bundle / "bundle.json").exists():
            build_fixture_bundle(bundle, mask_size=(1280, 960), swatch=64)
        what = "fixture bundle (tests/browser/fixture_bundle.py)"
    else:
        bundle, what = default_bundle()
    q = viewer_query(args.width, args.height, camera=args.camera, mode="render")
    steps = [{"expr": "(() => { const gl = window.takigi.app.renderer.getContext(); const e = gl.getExtension('WEBGL_debug_renderer_info');"
                      " return e ? gl.getParameter(e.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER); })()"}]
    order = []
    for r in range(args.rounds):
        for mode in (("btf", "physical") if r % 2 == 0 else ("physical", "btf")):
            steps.append({"expr": f"(window.takigi.setOption('costume', '{mode}'), window.takigi.timeFrames({args.frames}, {r}))"})
            order.append(mode)
    with ViewerServer(bundle) as srv:
        out = run_job({"url": f"{srv.url}index.html?{q}", "width": args.width, "height": args.height,
                       "wait": "window.takigi.ready", "steps": steps}, timeout_s=1800)
    if out.get("page_text") or out.get("wait_error"):
        print(f"viewer error: {out.get('page_text') or out.get('wait_error')}", file=sys.stderr)
        return 1
    errs = console_errors(out)
    renderer = out["results"][0]
    times = {"btf": [], "physical": []}
    for mode, res in zip(order, out["results"][1:]):
        times[mode].append(res["ms_per_frame"])
    btf, phys = statistics.median(times["btf"]), statistics.median(times["physical"])
    print(f"bundle: {bundle} ({what})")
    print(f"renderer: {renderer}; {args.width}x{args.height}, {args.rounds} rounds x {args.frames} frames per mode, "
          f"camera {args.camera or 'default'}{'; console errors: ' + '; '.join(errs) if errs else ''}")
    print()
    print(f"| costume material | ms/frame (median of rounds) | rounds (ms/frame) |")
    print(f"|---|---|---|")
    print(f"| three.js MeshPhysicalMaterial, anisotropy (baseline) | {phys:.1f} | {', '.join(f'{x:.1f}' for x in times['physical'])} |")
    print(f"| takigi BTF shader (K lobes, 2 levels blended, all light sets) | {btf:.1f} | {', '.join(f'{x:.1f}' for x in times['btf'])} |")
    print()
    # Each round measures both modes back to back, so the per-round ratio cancels the load
    # drift of a shared machine; its median is the headline.
    pairs = [b / p for b, p in zip(times["btf"], times["physical"])]
    ratio = statistics.median(pairs)
    print(f"per-round ratios BTF / MeshPhysical: {', '.join(f'{x:.2f}' for x in pairs)}; "
          f"ratio of medians {btf / phys:.2f}")
    print(f"ratio BTF / MeshPhysical (median of rounds) = {ratio:.2f}  (target <= 1.5: {'met' if ratio <= 1.5 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
