"""`takigi btf ...`: build, inspect and export multi-resolution BTFs (docs/btf.md)."""

from __future__ import annotations

import json
import time
from pathlib import Path

from takigi.errors import InputError

FORCE_HELP = "replace an existing takigi output of another kind (never a folder takigi did not write)"


def register(sub) -> None:
    p = sub.add_parser("btf", help="multi-resolution BTF: build (EM lobes), info, web export, material sets")
    cmds = p.add_subparsers(dest="btf_command", metavar="SUBCOMMAND", required=True)

    b = cmds.add_parser("build", help="build all levels from a fitted material (hierarchical EM, K lobes per texel)")
    b.add_argument("material", metavar="MATERIAL", help="material directory written by `takigi fit`")
    b.add_argument("-o", "--out", required=True, metavar="BTF", help="output zarr store, e.g. kinran.btf.zarr")
    b.add_argument("--lobes", type=int, default=None, metavar="K",
                   help="lobe slots per texel, 1..4 (default: the material's most lobes per texel, at least 2, "
                        "so level 0 keeps every lobe; 1 = LEAN)")
    b.add_argument("--iterations", type=int, default=20, help="EM iteration cap per texel (default 20)")
    b.add_argument("--weighting", choices=("mass", "peak"), default=None,
                   help="lobe weights of the EM: mass (literal hierarchical EM; K=1 = LEAN) or peak height "
                        "(keeps glints sharp); default mass for K=1, peak for K>=2")
    b.add_argument("--max-mass", type=float, default=None, metavar="M",
                   help="clamp level-0 lobes whose slope-space mass exceeds M perfect mirrors (e.g. 2; "
                        "for fits that left non-physical lobes); default: no clamp")
    b.add_argument("--refine", action="store_true",
                   help="fit each coarse level to the footprint mean of level 0's reflectance (takigi.btf.refine; "
                        "swatch-sized materials, what the bundle's default set uses)")
    b.add_argument("--web", metavar="DIR", help="also write the web export to DIR")
    b.add_argument("--force", action="store_true", help=FORCE_HELP)
    b.set_defaults(func=_build)

    i = cmds.add_parser("info", help="print a BTF store's attributes and per-level statistics (JSON)")
    i.add_argument("btf", metavar="BTF")
    i.set_defaults(func=_info)

    w = cmds.add_parser("export-web", help="write float16 RGBA textures per level + btf.json for the viewer")
    w.add_argument("btf", metavar="BTF", help="zarr store written by `takigi btf build`")
    w.add_argument("-o", "--out", required=True, metavar="DIR")
    w.add_argument("--force", action="store_true", help=FORCE_HELP)
    w.set_defaults(func=_export)

    m = cmds.add_parser("material-set", help="write materials.json naming each weave's web BTF and its tiling scale")
    m.add_argument("-o", "--out", required=True, metavar="MATERIALS_JSON")
    m.add_argument("--add", nargs=4, action="append", required=True,
                   metavar=("NAME", "WEB_DIR", "THREADS_PER_CM", "TILE_THREADS"),
                   help="one weave: name (kinran, kikko, shusu, cotton, ...), its web export directory "
                        "(relative to the output's folder or absolute), threads per cm and threads per tile "
                        "(each N or UxV); repeat for each weave")
    m.set_defaults(func=_material_set)


def _build(args) -> int:
    from takigi.atomic import BTF_STORE, BTF_WEB, check_output
    from takigi.btf.pyramid import build_pyramid
    from takigi.btf.store import write_btf
    from takigi.material_io import read_material
    # refused before the work: outputs over a user's folder or over the inputs
    check_output(args.out, BTF_STORE, inputs=[args.material], force=args.force)
    if args.web:
        check_output(args.web, BTF_WEB, inputs=[args.material, args.out], force=args.force)
    mat = read_material(args.material)
    mat.metadata["path"] = str(args.material)
    timings: dict = {}
    btf = build_pyramid(mat, lobes=args.lobes, iterations=args.iterations, timings=timings, max_mass=args.max_mass,
                        weighting=args.weighting, refine=args.refine)
    if args.refine:
        rep = btf.source.get("refine") or {}
        print("refined levels " + ", ".join(f"{k}: {v['rms_before']:.3f} -> {v['rms_after']:.3f}" for k, v in rep.items())
              if rep else "not refined: the material is too large for takigi.btf.refine (max 4e6 texels x pairs)")
    if btf.source.get("clamped_texels"):
        print(f"clamped {btf.source['clamped_texels']} level-0 lobes to mass {args.max_mass}")
    if btf.source.get("level0_merged_texels"):
        print(f"{btf.source['level0_merged_texels']} level-0 texels hold up to {btf.source['level0_max_lobes']} "
              f"lobes, more than K = {btf.lobes}: merged to K by EM (use --lobes "
              f"{btf.source['level0_max_lobes']} to keep level 0 exact)")
    write_btf(btf, args.out, force=args.force)
    print(f"{args.out}: {len(btf.levels)} levels {btf.sizes[0]} .. {btf.sizes[-1]}, K = {btf.lobes}, "
          f"model {btf.model}; pyramid built in {timings['total']:.2f} s")
    if args.web:
        from takigi.btf.web import export_web
        export_web(btf, args.web, inputs=[args.material, args.out], force=args.force)
        print(f"{args.web}: web export written")
    return 0


def _info(args) -> int:
    from takigi.btf.store import btf_info
    print(json.dumps(btf_info(args.btf), indent=2))
    return 0


def _export(args) -> int:
    from takigi.atomic import BTF_WEB, check_output
    from takigi.btf.store import read_btf
    from takigi.btf.web import export_web
    t = time.perf_counter()
    check_output(args.out, BTF_WEB, inputs=[args.btf], force=args.force)
    btf = read_btf(args.btf)
    export_web(btf, args.out, source={**btf.source, "btf": str(args.btf)}, inputs=[args.btf], force=args.force)
    print(f"{args.out}: {len(btf.levels)} levels, K = {btf.lobes} ({time.perf_counter() - t:.2f} s)")
    return 0


def _parse_pair(text: str, what: str, name: str):
    try:
        parts = [float(x) for x in text.lower().split("x")]
    except ValueError:
        raise InputError(f"{what} {text!r} must be N or UxV (numbers)", entry=f"--add {name}") from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2:
        raise InputError(f"{what} {text!r} must be N or UxV", entry=f"--add {name}")
    return parts


def _material_set(args) -> int:
    from takigi.btf.materialset import make_entry, write_material_set
    from takigi.btf.web import DESCRIPTOR
    out = Path(args.out)
    entries = []
    for name, web, tpc, tt in args.add:
        web_path = Path(web)
        rel = web_path if not web_path.is_absolute() else Path(web_path)
        desc = rel / DESCRIPTOR
        try:
            desc_rel = str(desc.relative_to(out.parent)) if desc.is_absolute() else str(desc)
        except ValueError:
            desc_rel = str(desc)
        entries.append(make_entry(name, desc_rel, _parse_pair(tpc, "THREADS_PER_CM", name),
                                  _parse_pair(tt, "TILE_THREADS", name), path=out))
    write_material_set(entries, out)
    print(f"{out}: {len(entries)} materials")
    return 0
