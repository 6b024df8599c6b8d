"""`takigi capture import-table` and `calibrate-response` (docs/capture.md, "Own photos"):
a table of one's own photos into a manifest, and a reusable camera response."""

from __future__ import annotations

from pathlib import Path



def cmd_import_table(args):
    from takigi.capture.cli import _camera
    from takigi.capture.table import import_table
    cam = _camera(args)
    if args.white_rate_e_per_s:
        cam["white_rate_e_per_s"] = args.white_rate_e_per_s
    if args.response_file:
        cam["response"] = {"file": str(Path(args.response_file).resolve())}
    path = import_table(args.table, camera=cam, sample={"width_m": args.width_m, "height_m": args.height_m},
                        white_reference={"reflectance": args.white_reflectance,
                                         "smoothing_px": args.white_smoothing_px},
                        out=args.out)
    print(f"wrote {path}")


def cmd_calibrate_response(args):
    from takigi.capture.calibrate import calibrate_capture, calibrate_images, write_response
    from takigi.errors import InputError
    ins = [Path(p) for p in args.inputs]
    if len(ins) == 1 and (ins[0].is_dir() or ins[0].suffix.lower() == ".json"):
        if args.exposures_s:
            raise InputError("a capture's exposures come from its manifest; drop --exposures-s", entry="--exposures-s")
        table, var, cam = calibrate_capture(ins[0])
        bd, source = int(cam["bit_depth"]), {"capture": str(ins[0].resolve())}
    else:
        if not args.exposures_s:
            raise InputError("give the exposure time of each image (in their order), in seconds", entry="--exposures-s")
        bd = args.bit_depth
        table, var = calibrate_images(ins, args.exposures_s, bit_depth=bd, white_level=args.white_level,
                                      full_well_e=args.full_well_e, read_noise_e=args.read_noise_e, return_var=True)
        source = {"images": [str(p.resolve()) for p in ins], "exposures_s": list(args.exposures_s)}
    out = write_response(args.out, table, bd, source, relative_variance=var)
    mid = table[len(table) // 2]
    print(f"wrote {out}: {len(table)} codes, linear value of code {len(table) // 2}: "
          f"{mid[0]:.4g} {mid[1]:.4g} {mid[2]:.4g} (1 = saturation)")


def register(s) -> None:
    """Add import-table and calibrate-response to the `takigi capture` subparsers `s`."""
    from takigi.capture.cli import _camera_args, _white_and_size_args
    p = s.add_parser("import-table", help="write manifest.json for your own photos listed in a CSV or JSON table")
    p.add_argument("table", help="table.csv / table.json: file, exposure_s, theta_deg + phi_deg (or light_x, "
                                 "light_y, light_z), white, view_*, dark (docs/formats/capture.md)")
    _camera_args(p)
    p.add_argument("--response-file", default=None,
                   help="a response file from calibrate-response (overrides --response)")
    _white_and_size_args(p)
    p.add_argument("--out", default=None, help="folder to write manifest.json into (default: the table's folder)")
    p.set_defaults(func=cmd_import_table)

    p = s.add_parser("calibrate-response",
                     help="recover the camera response once (8- to 16-bit) and write it as a reusable file")
    p.add_argument("inputs", nargs="+", metavar="IMAGES",
                   help="a bracketed series of one static scene (with --exposures-s), or one capture folder / "
                        "manifest.json")
    p.add_argument("-o", "--out", required=True, help="response file to write (e.g. response.json)")
    p.add_argument("--exposures-s", type=float, nargs="+", default=None,
                   help="exposure time of each image, seconds, in the images' order")
    p.add_argument("--bit-depth", type=int, default=8, help="bits per sample of the images (8 to 16)")
    p.add_argument("--white-level", type=int, default=None, help="largest code (default 2^bits - 1)")
    p.add_argument("--full-well-e", type=float, default=20000.0, help="sensor full well, electrons (noise weights)")
    p.add_argument("--read-noise-e", type=float, default=5.0, help="sensor read noise, electrons (noise weights)")
    p.set_defaults(func=cmd_calibrate_response)
