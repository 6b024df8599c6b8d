"""`takigi scene build|validate`: the scene bundle (docs/formats/bundle.md, docs/scene.md)."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("scene", help="the scene bundle: Noh stage, performer, bonfires, materials, lights",
                       description="Build and check the scene bundle the browser viewer reads "
                                   "(docs/formats/bundle.md).")
    cmds = p.add_subparsers(dest="scene_command", metavar="COMMAND", required=True)

    b = cmds.add_parser("build", help="write a complete bundle; every part has a built-in default",
                        description="Write a scene bundle directory. With no options every part is generated "
                                    "(the BTF materials by the project's own pipeline, cached after the first "
                                    "build under $TAKIGI_CACHE or ~/.cache/takigi).")
    b.add_argument("-o", "--out", default="out/bundle", help="bundle directory to write (default out/bundle)")
    b.add_argument("--stage-width", type=float, default=5.91,
                   help="main-stage span between pillar centres, metres (default 5.91 = 3 ken)")
    b.add_argument("--stage", help="your own stage .glb instead of the generated one")
    b.add_argument("--performer", help="your own performer .glb (meshes 'garment' and 'under_kimono' with UVs "
                                       "and tangents, and a skin)")
    b.add_argument("--mask", help="your own colour-coded fabric mask PNG (4:3, slot colours; docs/scene.md)")
    b.add_argument("--pattern", help="pattern-colour PNG for --mask (sRGB, same size)")
    b.add_argument("--panorama", help="HDR panorama (.hdr/.exr) for the static light and background, instead of "
                                      "the generated Kyoto dusk sky")
    b.add_argument("--exposure", type=float, default=1.0, help="factor on the panorama's values (default 1)")
    b.add_argument("--rotate-deg", type=float, default=0.0, help="turn the panorama about +Y, degrees")
    b.add_argument("--btf", help="your own material set (materials.json or its folder, takigi btf material-set)")
    b.add_argument("--motion", help="the performer's motion: a BVH, HTR or takigi clip (.clip.npz) file, retargeted "
                                    "onto the performer's skeleton (default: the built-in Noh kata)")
    b.add_argument("--mapping", help="with --motion: JSON file {\"<bundle joint>\": \"<source joint>\"} for joint "
                                     "names the CMU defaults do not cover (docs/motion.md, \"Retargeting\")")
    b.add_argument("--seed", type=int, default=0, help="seed of the stage, pattern and BTF swatches (default 0)")
    b.add_argument("--fire-seed", type=int, default=7, help="seed of the bonfire flicker (default 7)")
    b.add_argument("--cloth-checkpoints", type=float, default=2.0, metavar="S",
                   help="the live garment's state saved every S seconds of the performance, so a frame at any "
                        "time needs at most S s of cloth steps in the viewer (default 2; 0: only at the start; "
                        "docs/cloth.md, cached under $TAKIGI_CACHE)")
    b.add_argument("--no-cloth", action="store_true", help="no live garment: the viewer draws the skinned robe")
    b.add_argument("--no-musicians", action="store_true",
                   help="leave out the hayashi, the chorus and the koken (seated figures moving to the score; "
                        "docs/music.md)")
    b.add_argument("--score", metavar="JSON", help="the music's score (docs/formats/score.md) instead of the "
                   "default one; the viewer's sound, `takigi render --audio/--video` and the musicians follow it")
    b.add_argument("--force", action="store_true",
                   help="replace an existing takigi output of another kind at --out (never a folder takigi did not "
                        "write; an older bundle is replaced without it)")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    b.set_defaults(func=_build)

    v = cmds.add_parser("validate", help="check a bundle: files, glTF parts, mask, materials, lights")
    v.add_argument("bundle", help="bundle directory")
    v.set_defaults(func=_validate)


def _build(args: argparse.Namespace) -> int:
    from takigi.scene.bundle import BundleOptions, build_bundle

    opts = BundleOptions(stage_width_m=args.stage_width, stage=args.stage, performer=args.performer,
                         mask=args.mask, pattern=args.pattern, panorama=args.panorama,
                         panorama_exposure=args.exposure, panorama_rotate_deg=args.rotate_deg, btf=args.btf,
                         motion=args.motion, mapping=args.mapping,
                         seed=args.seed, fire_seed=args.fire_seed, quiet=args.quiet,
                         cloth=not args.no_cloth, cloth_checkpoint_s=args.cloth_checkpoints,
                         musicians=not args.no_musicians, score=args.score)
    out = build_bundle(args.out, opts, force=args.force)
    print(f"{out}: scene bundle written")
    return 0


def _validate(args: argparse.Namespace) -> int:
    from takigi.scene.bundle import validate_bundle

    doc = validate_bundle(args.bundle)
    print(f"{args.bundle}: valid takigi bundle version {doc['version']} ({len(doc['files'])} files)")
    return 0
