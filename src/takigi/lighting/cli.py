"""`takigi light`, `takigi sky`, `takigi fire`: thin layers over takigi.lighting."""

from __future__ import annotations

import argparse

from takigi.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("light", help="importance-sample an HDR panorama into N directional lights",
                       description="Sample an equirectangular .hdr/.exr panorama into a light set "
                                   "(docs/formats/lights.md).")
    p.add_argument("panorama", help="equirectangular .hdr (RGBE) or .exr panorama, 2:1")
    p.add_argument("-n", "--lights", type=int, default=20, help="number of lights (default 20, as the paper)")
    p.add_argument("-o", "--output", required=True, help="output light-set JSON")
    p.add_argument("--method", default="lloyd_sh", choices=["median_cut", "lloyd_sh"],
                   help="median_cut (Debevec 2005, baseline) or lloyd_sh (takigi, default)")
    p.add_argument("--rotate-deg", type=float, default=0.0, help="turn the panorama about +Y (degrees)")
    p.add_argument("--exposure", type=float, default=1.0, help="multiply radiance by this factor")
    p.add_argument("--stops", type=float, default=0.0, help="exposure in stops (x 2^stops, on top of --exposure)")
    p.add_argument("--clamp-negative", action="store_true",
                   help="set negative pixels (e.g. lossy DWAB ringing) to 0 instead of failing")
    p.set_defaults(func=_light)

    from takigi.lighting import fire_cli, sky_cli  # noqa: PLC0415 (each adds its own subcommand)

    sky_cli.register(sub)
    fire_cli.register(sub)


def _light(args: argparse.Namespace) -> int:
    from takigi.lighting.lightset import write_json
    from takigi.lighting.panorama import read_panorama
    from takigi.lighting.sampling import sample_panorama

    exposure = args.exposure * 2.0 ** args.stops
    pano = read_panorama(args.panorama, rotate_deg=args.rotate_deg, exposure=exposure,
                         allow_negative=args.clamp_negative)
    if args.lights < 1:
        raise InputError(f"must be at least 1, got {args.lights}", entry="-n/--lights")
    ls = sample_panorama(pano, args.lights, args.method)
    write_json(args.output, ls)
    print(f"{args.output}: {len(ls)} lights ({args.method}) from {args.panorama}")
    return 0
