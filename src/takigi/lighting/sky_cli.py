"""`takigi sky`: the dusk-to-night sky at a place and time, as a panorama and light sets."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser("sky", help="physically based sky (sun, moon, twilight, night) as EXR and light sets",
                       description="Sky radiance (W m^-2 sr^-1 per Rec.709 channel) for a date, local time and "
                                   "place; with --until, a time series of light sets (docs/formats/lights.md).")
    p.add_argument("--date", required=True, help="local date YYYY-MM-DD")
    p.add_argument("--time", required=True, help="local time HH:MM[:SS] (of the first frame)")
    p.add_argument("--lat", type=float, required=True, help="latitude, degrees north")
    p.add_argument("--lon", type=float, required=True, help="longitude, degrees east")
    p.add_argument("--utc-offset", type=float, default=9.0, help="local time minus UTC, hours (default 9, JST)")
    p.add_argument("--elevation", type=float, default=50.0, help="site elevation, metres (default 50)")
    p.add_argument("--pressure", type=float, default=1010.0, help="pressure, mbar (refraction)")
    p.add_argument("--temperature", type=float, default=25.0, help="temperature, C (refraction)")
    p.add_argument("-o", "--output", required=True, help="sky panorama of the first frame (.exr)")
    p.add_argument("--lights", help="write the time series of light sets here (takigi.skyseries JSON)")
    p.add_argument("--panoramas", help="also write every frame's sky panorama here (frame_000.exr, ...)")
    p.add_argument("--until", help="local time HH:MM of the last frame (same date; default: one frame)")
    p.add_argument("--step-min", type=float, default=10.0, help="minutes between frames (default 10)")
    p.add_argument("--key-step-min", type=float, default=None,
                   help="run the full model only every this many minutes (bisected where needed) and "
                        "interpolate the frames between log-linearly (default: the full model at every frame)")
    p.add_argument("--stars", action="store_true", help="add the 108 brightest stars (Hipparcos) to --lights")
    p.add_argument("-n", type=int, default=20, help="lights per frame (default 20)")
    p.add_argument("--height", type=int, default=64, help="panorama height in pixels (width = 2 x)")
    p.add_argument("--night-floor", type=float, default=1.7e-4,
                   help="night-sky luminance floor, cd/m^2 (default 1.7e-4, natural dark sky; cities 10-50x)")
    p.add_argument("--ozone-du", type=float, default=300.0, help="ozone column, Dobson units")
    p.add_argument("--single-scattering", action="store_true",
                   help="leave out the multiple-scattering term (Hillaire 2020), for comparison")
    p.set_defaults(func=_sky)


def _sky(args: argparse.Namespace) -> int:
    from takigi.errors import InputError
    from takigi.lighting import astro
    from takigi.lighting.lightset import write_json
    from takigi.lighting.panorama import write_exr
    from takigi.lighting.sky import AtmosphereParams, sky_series

    if not str(args.output).lower().endswith(".exr"):
        raise InputError("the sky panorama is written as OpenEXR; give a path ending in .exr", entry="-o")
    if not 8 <= args.height <= 2048:
        raise InputError(f"must be 8..2048, got {args.height}", entry="--height")
    if not (args.night_floor >= 0):
        raise InputError(f"must be >= 0 cd/m^2, got {args.night_floor}", entry="--night-floor")
    start = astro.parse_local_time(args.date, args.time, args.utc_offset)
    until = None if args.until is None else astro.parse_local_time(args.date, args.until, args.utc_offset)
    params = AtmosphereParams(site_elevation_m=args.elevation, night_floor_cd_m2=args.night_floor,
                              ozone_du=args.ozone_du, multiple_scattering=not args.single_scattering)
    frames, doc = sky_series(start, until, args.step_min, args.lat, args.lon, params, args.n, args.height,
                             args.pressure, args.temperature, key_step_min=args.key_step_min, stars=args.stars)
    write_exr(args.output, frames[0].panorama.rgb)
    if args.panoramas:
        from pathlib import Path

        from takigi.atomic import commit_dir, partial_dir

        part = partial_dir(args.panoramas)
        part.mkdir(parents=True, exist_ok=True)
        for k, f in enumerate(frames):
            write_exr(Path(part) / f"frame_{k:03d}.exr", f.panorama.rgb)
        commit_dir(args.panoramas)
    if args.lights:
        write_json(args.lights, doc)
    for f in doc["frames"]:
        print(f"{f['time_local'][11:19]}  sun {f['sun']['elevation_deg']:7.2f} deg  moon "
              f"{f['moon']['elevation_deg']:7.2f} deg ({100 * f['moon']['illuminated_fraction']:.0f} % lit)  "
              f"zenith {f['sky_luminance_zenith_cd_m2']:9.3g} cd/m^2  horizontal {f['horizontal_illuminance_lux']:9.3g} lx")
    f0 = doc["frames"][0]
    print(f"{args.output}: sky at {f0['time_local']} (sun elevation {f0['sun']['elevation_deg']:.2f} deg, "
          f"zenith {f0['sky_luminance_zenith_cd_m2']:.3g} cd/m^2)"
          + (f"; {len(frames)} frames -> {args.lights}" if args.lights else ""))
    return 0
