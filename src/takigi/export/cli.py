"""`takigi export gltf|usd|maps|rti`: takigi's results for other tools (docs/formats/gltf-export.md,
usd-export.md, maps.md, rti.md); thin layers over takigi.export.gltf, .usd, .maps and .rti."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("export", help="export a bundle or material for other tools (glTF, USD, PBR maps, RTI)",
                       description="Write takigi's results in formats other tools read.")
    s = p.add_subparsers(dest="export_command", metavar="FORMAT", required=True)

    g = s.add_parser("gltf", help="the scene bundle as one glTF 2.0 binary (standard-material costume)",
                     description="Merge the bundle's stage, performer (skin, animations) and bonfires into "
                                 "one .glb; the costume gets a glTF PBR fallback of its BTFs "
                                 "(KHR_materials_anisotropy, KHR_materials_specular); the fires become "
                                 "KHR_lights_punctual point lights.")
    g.add_argument("bundle", help="scene bundle directory (holds bundle.json)")
    g.add_argument("-o", "--out", required=True, help="output .glb file")
    g.set_defaults(func=_gltf)

    u = s.add_parser("usd", help="the scene bundle as a USD stage (UsdSkel performer, UsdLux fires, MaterialX costume)",
                     description="Write the bundle's stage, performer (UsdSkel skeleton, skin and the performance "
                                 "as time samples) and bonfires (UsdLux sphere lights) as one USD stage; the "
                                 "costume gets the BTFs' standard-material fallback as a UsdPreviewSurface and a "
                                 "MaterialX standard_surface (specular anisotropy and rotation). .usda/.usdc write "
                                 "their textures to STEM_textures/ beside the file; .usdz packs them.")
    u.add_argument("bundle", help="scene bundle directory (holds bundle.json)")
    u.add_argument("-o", "--out", required=True, help="output .usda, .usdc or .usdz file")
    u.add_argument("--no-materialx", action="store_true",
                   help="leave out the MaterialX network (UsdPreviewSurface only)")
    u.set_defaults(func=_usd)

    m = s.add_parser("maps", help="a fitted material as plain PBR maps (PNG 8/16-bit, EXR)",
                     description="Base colour, specular colour, roughness, anisotropy (strength, "
                                 "direction) and tangent-space normal maps (OpenGL and DirectX) of MATERIAL.")
    m.add_argument("material", help="material directory written by `takigi fit`")
    m.add_argument("-o", "--out", required=True, help="output directory")
    m.add_argument("--bits", type=int, choices=(8, 16), default=8, help="PNG bit depth (default 8)")
    m.set_defaults(func=_maps)

    r = s.add_parser("rti", help="a capture or material as Relight web format + PTM (RTI viewers)",
                     description="Fit a PTM or HSH basis per pixel and write Relight's info.json + "
                                 "plane images (OpenLIME) and, for ptm, a PTM_1.2 file.")
    r.add_argument("source", help="observation store (takigi capture merge) or material directory (takigi fit)")
    r.add_argument("-o", "--out", required=True, help="output directory")
    r.add_argument("--basis", choices=("ptm", "hsh"), default="ptm", help="RTI basis (default ptm)")
    r.add_argument("--planes", choices=("jpg", "png"), default="jpg",
                   help="plane image format (default jpg, what every OpenLIME reads)")
    r.add_argument("--exposure", type=float, default=1.0,
                   help="multiplier of the reflectance factor before sRGB encoding (default 1)")
    r.set_defaults(func=_rti)


def _gltf(args: argparse.Namespace) -> int:
    from takigi.atomic import GLB_EXPORT, check_output_file
    from takigi.export.gltf import export_gltf
    check_output_file(args.out, GLB_EXPORT, inputs=[args.bundle])
    print(f"takigi export gltf: wrote {export_gltf(args.bundle, args.out)}")
    return 0


def _usd(args: argparse.Namespace) -> int:
    from takigi.atomic import USD_EXPORT, check_output_file
    from takigi.export.usd import export_usd
    check_output_file(args.out, USD_EXPORT, inputs=[args.bundle])
    print(f"takigi export usd: wrote {export_usd(args.bundle, args.out, mtlx=not args.no_materialx)}")
    return 0


def _maps(args: argparse.Namespace) -> int:
    from takigi.atomic import check_against_inputs
    from takigi.export.maps import export_maps
    check_against_inputs(args.out, inputs=[args.material])
    print(f"takigi export maps: wrote {export_maps(args.material, args.out, bits=args.bits)}")
    return 0


def _rti(args: argparse.Namespace) -> int:
    from takigi.atomic import check_against_inputs
    from takigi.export.rti import export_rti
    check_against_inputs(args.out, inputs=[args.source])
    out = export_rti(args.source, args.out, basis=args.basis, plane_format=args.planes, exposure=args.exposure)
    print(f"takigi export rti: wrote {out}")
    return 0
