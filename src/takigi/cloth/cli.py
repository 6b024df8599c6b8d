"""`takigi cloth bake`: the costume simulated over the bundle's performance."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from takigi.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("cloth", help="the costume as cloth (docs/cloth.md)",
                       description="The outer garment (maiginu) simulated as cloth (docs/cloth.md).")
    csub = p.add_subparsers(dest="cloth_command", metavar="SUBCOMMAND", required=True)
    b = csub.add_parser("bake", help="simulate the garment over the performance and write it to .npz",
                        description="Simulate the bundle's outer garment over its performance (the default kata, "
                                    "or the bundle's --motion) and write the frames to an .npz "
                                    "(docs/formats/cloth.md). Deterministic: the same input gives the same file.")
    b.add_argument("bundle", metavar="BUNDLE", help="a scene bundle (`takigi scene build`)")
    b.add_argument("-o", "--out", required=True, metavar="FILE", help="the bake to write (.npz)")
    b.add_argument("--motion", metavar="FILE", help="a motion (.bvh, .htr, .clip.npz) instead of the bundle's")
    b.add_argument("--scripted", action="store_true",
                   help="the scripted arm swing and walk (4 s, looped) instead of the performance")
    b.add_argument("--duration", type=float, metavar="S", help="bake only the first S seconds")
    b.add_argument("--fps", type=float, default=30.0, help="frames a second (default 30)")
    b.add_argument("--settle", type=float, default=2.0, metavar="S",
                   help="seconds the drape hangs still in kamae before the motion's lead-in (default 2)")
    b.set_defaults(func=_bake)


def _bundle_motion(bundle: Path):
    from takigi.scene.bundle import INDEX

    scene = bundle / INDEX
    if not scene.is_file():
        raise InputError("not a scene bundle (no bundle.json); build one with `takigi scene build`", path=bundle)
    try:
        doc = json.loads(scene.read_text())
    except ValueError as exc:
        raise InputError(f"bundle.json is not valid JSON ({exc})", path=scene) from None
    perf = doc.get("performer") or {}
    if perf.get("source") != "generated":
        raise InputError("the bundle's performer is not takigi's generated figure; the cloth simulates takigi's "
                         "maiginu on its skeleton", path=scene, entry="performer.source")
    prov = (doc.get("provenance") or {}).get("performance") or {}
    return prov.get("motion")


def _bake(args) -> int:
    from takigi.cloth.bake import bake, write_bake
    from takigi.cloth.drive import swing_walk_clip
    from takigi.atomic import CLOTH_BAKE_FILE, check_output_file
    from takigi.cloth.session import default_setup

    bundle = Path(args.bundle)
    motion = args.motion or _bundle_motion(bundle)
    check_output_file(args.out, CLOTH_BAKE_FILE, inputs=[bundle] + ([motion] if motion else []))
    if args.scripted:
        clip, loop, source = swing_walk_clip(), True, "scripted arm swing and walk (takigi.cloth.drive)"
    else:
        from takigi.motion.performance import performance
        clip, loop = performance(motion), False
        source = str(Path(motion).name) if motion else "default kata"
    setup = default_setup()

    def progress(done, total):
        if done % 30 == 0 or done == total:
            print(f"\rcloth: frame {done}/{total}", end="", file=sys.stderr, flush=True)

    arrays, worst = bake(setup, clip, fps=args.fps, duration=args.duration, loop=loop, settle_s=args.settle,
                          progress=progress)
    print(file=sys.stderr)
    s = setup.settings
    meta = {"motion": source, "fps": args.fps, "settle_s": args.settle, "lead_in_s": 1.0,
            "frames": int(len(arrays["times"])),
            "frame": "performer (feet on y = 0, facing +Z; the bundle's performer node places it on the stage)",
            "simulation": {"dt_s": s.dt, "substeps": s.substeps, "compliance_m_per_n": s.compliance,
                           "drag_per_s": s.drag, "friction": s.friction, "density_kg_m2": s.density,
                           "margin_m": s.margin},
            "capsules": [c.name for c in setup.capsules], "measured": worst}
    write_bake(args.out, arrays, meta)
    print(f"wrote {args.out}: {meta['frames']} frames of {setup.garment.n_vertices} vertices; thread stretch max "
          f"{100 * worst['stretch_max']:.2f} %, capsule depth max {1000 * worst['capsule_depth_max_m']:.2f} mm, "
          f"pins {1000 * worst['pin_error_max_m']:.4f} mm, triangle corners with a tangent cosine below 0.99: "
          f"{100 * worst['tangent_corners_below_0.99_max_fraction']:.1f} % at most")
    return 0
