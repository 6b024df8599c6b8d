"""`takigi capture ...`: protocol, import-ogm, import-lp, import-table, calibrate-response, simulate, merge,
info (docs/capture.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from takigi.capture.cli_import import register as register_import
from takigi.capture.manifest import DEFAULT_WHITE_REFERENCE
from takigi.capture.spheres import register_cli as register_spheres
from takigi.errors import InputError


def _protocol_args(p):
    p.add_argument("--theta-step-deg", type=float, default=3.0, help="light elevation step, degrees (OGM: 3)")
    p.add_argument("--phi-step-deg", type=float, default=5.0, help="light azimuth step, degrees (OGM: 5)")
    p.add_argument("--theta-max-deg", type=float, default=87.0, help="largest light elevation, degrees (OGM: 87)")
    p.add_argument("--exposures-s", type=float, nargs="+", default=None,
                   help="exposure times in seconds (default: the OGM's 1/4000 1/640 1/125 1/20 1/4 1)")


def _protocol(args):
    from takigi.capture.protocol import OGM_EXPOSURES_S, ogm_protocol
    return ogm_protocol(args.theta_step_deg, args.phi_step_deg, args.theta_max_deg,
                        args.exposures_s or OGM_EXPOSURES_S)


def cmd_protocol(args):
    from takigi.atomic import write_text_atomic
    pr = _protocol(args)
    write_text_atomic(args.out, json.dumps(pr.to_json(), indent=1))
    print(f"{args.out}: {len(pr)} light positions x {len(pr.exposures_s)} exposures = "
          f"{len(pr) * len(pr.exposures_s)} images")


def _white_and_size_args(p) -> None:
    """The white reference (docs/capture.md, "White-reference defaults") and the sample size
    of an importer."""
    p.add_argument("--white-rate-e-per-s", type=float, default=None,
                   help="without white references: electrons/s from a perfect white at normal incidence")
    p.add_argument("--white-reflectance", type=float, default=DEFAULT_WHITE_REFERENCE["reflectance"],
                   help="reflectance of the white board (default %(default)s)")
    p.add_argument("--white-smoothing-px", type=float, default=DEFAULT_WHITE_REFERENCE["smoothing_px"],
                   help="Gaussian smoothing of the white references, pixels (default %(default)s; 0: none)")
    p.add_argument("--width-m", type=float, default=None, help="sample width, metres")
    p.add_argument("--height-m", type=float, default=None, help="sample height, metres")


def _camera_args(p, default_response="recover"):
    p.add_argument("--bit-depth", type=int, default=8, help="bits per sample of the images (8, 12, 14, 16; 32 = float)")
    p.add_argument("--response", default=default_response, choices=("recover", "srgb", "linear"),
                   help="camera response of the codes: recover (Debevec-Malik, 8-bit), srgb, linear")
    p.add_argument("--black-level", type=float, default=0.0, help="sensor black level, in codes")
    p.add_argument("--full-well-e", type=float, default=20000.0, help="sensor full well, electrons")
    p.add_argument("--read-noise-e", type=float, default=5.0, help="sensor read noise, electrons")


def _check_ranges(args) -> None:
    """The camera and white-reference options against the manifest's ranges (docs/capture.md,
    "Ranges"), so that a bad value is refused here rather than written into a manifest."""
    from takigi.capture.manifest import MAX_SMOOTHING_PX, _number
    checks = (("full_well_e", dict(low=0, low_open=True, what="electrons at saturation")),
              ("read_noise_e", dict(low=0, what="electrons")),
              ("black_level", dict(low=0, what="codes")),
              ("white_rate_e_per_s", dict(low=0, low_open=True, what="electrons per second")),
              ("white_reflectance", dict(low=0, high=1, low_open=True, what="the white board's reflectance")),
              ("white_smoothing_px", dict(low=0, high=MAX_SMOOTHING_PX, what="pixels")),
              ("exposure_s", dict(low=0, low_open=True, what="seconds")))
    for name, kw in checks:
        v = getattr(args, name, None)
        if v is not None:
            _number(v, None, "--" + name.replace("_", "-"), **kw)


def _camera(args) -> dict:
    _check_ranges(args)
    return {"bit_depth": args.bit_depth, "response": args.response, "black_level": args.black_level,
            "full_well_e": args.full_well_e, "read_noise_e": args.read_noise_e}


def cmd_import_ogm(args):
    from takigi.capture.ogm import import_ogm
    from takigi.capture.protocol import OGM_EXPOSURES_S
    cam = _camera(args)
    if args.white_rate_e_per_s:
        cam["white_rate_e_per_s"] = args.white_rate_e_per_s
    path = import_ogm(args.folder, args.exposures_s or OGM_EXPOSURES_S, camera=cam,
                      sample={"width_m": args.width_m, "height_m": args.height_m},
                      white_reference={"reflectance": args.white_reflectance, "smoothing_px": args.white_smoothing_px})
    print(f"wrote {path}")


def cmd_import_lp(args):
    from takigi.capture.lp import import_lp
    cam = _camera(args)
    cam["white_rate_e_per_s"] = args.white_rate_e_per_s
    path = import_lp(args.lp, exposure_s=args.exposure_s, camera=cam,
                     sample={"width_m": args.width_m, "height_m": args.height_m})
    print(f"wrote {path}")


def cmd_simulate(args):
    from takigi.sim.camera import Camera
    from takigi.sim.capture import simulate_capture
    if args.bit_depth not in (8, 12, 14):
        raise InputError(f"must be 8, 12 or 14, got {args.bit_depth}", entry="--bit-depth")
    _check_ranges(args)
    cam = Camera(bit_depth=args.bit_depth, full_well_e=args.full_well_e, read_noise_e=args.read_noise_e,
                 black_level=0 if args.bit_depth == 8 else 2 ** (args.bit_depth - 5))
    if args.renderer == "mitsuba":   # the path-traced gonioreflectometer (takigi.sim.mitsuba_cli)
        from takigi.sim.mitsuba_cli import run
        return run(args, cam, _protocol(args))
    for name, v in (("--size", args.size), ("--subsamples", args.subsamples)):
        if v < 1:
            raise InputError(f"must be >= 1, got {v}", entry=name)
    out = simulate_capture(args.out, kind=args.kind, size=args.size, seed=args.seed, protocol=_protocol(args),
                           camera=cam, subsamples=args.subsamples, response=args.response, quiet=args.quiet,
                           force=args.force)
    print(f"wrote {out} (manifest.json, images/, white/, truth.npz)")


def cmd_merge(args):
    from takigi.capture.merge import merge_capture
    from takigi.capture.store import open_store
    # on a cluster the workers open the capture's files: by absolute paths
    capture = args.capture if args.cluster is None else str(Path(args.capture).resolve())
    if args.response is not None:    # a response file (calibrate-response) in place of the manifest's
        from takigi.capture.manifest import load_manifest
        capture = load_manifest(capture)
        capture.camera["response"] = {"file": str(Path(args.response).resolve())}
    out = merge_capture(capture, args.out, dtype=args.dtype, tile=args.tile, light_chunk=args.light_chunk,
                        quiet=args.quiet, resume=not args.restart, force=args.force, cluster=args.cluster)
    print(_store_summary(open_store(out)))


def _store_summary(o) -> str:
    import numpy as np
    l, h, w, _ = o.shape
    t = min(h, 64)
    obs, var = o.read_tile(0, t, 0, min(w, 64))
    fin = np.isfinite(var)
    return (f"{o.path}: {l} lights x {h} x {w} texels x 3; first tile: {fin.mean():.1%} measured, "
            f"median reflectance factor {np.median(obs[fin]):.4g}, median relative sd "
            f"{np.median(np.sqrt(var[fin]) / np.maximum(np.abs(obs[fin]), 1e-12)):.3g}")


def cmd_info(args):
    from takigi.capture.manifest import load_manifest
    from takigi.capture.store import open_store
    p = Path(args.path)
    if (p / "zarr.json").exists():
        print(_store_summary(open_store(p)))
        return
    m = load_manifest(p)
    n_img = sum(len(s.frames) for s in m.stacks)
    print(f"{m.path}: {len(m.stacks)} light directions, {n_img} images, camera bit depth "
          f"{m.camera['bit_depth']}, response {m.camera['response']!r}, white references: "
          f"{'yes' if m.stacks[0].white is not None else 'no'}")


def register(sub) -> None:
    cap = sub.add_parser("capture", help="capture protocols, importers, the virtual gonioreflectometer, HDR merge")
    s = cap.add_subparsers(dest="capture_command", metavar="COMMAND", required=True)

    p = s.add_parser("protocol", help="write a measurement protocol (light grid and exposures) as JSON")
    _protocol_args(p)
    p.add_argument("--out", required=True, help="protocol JSON to write")
    p.set_defaults(func=cmd_protocol)

    p = s.add_parser("import-ogm", help="write manifest.json for a folder in the OGM layout")
    p.add_argument("folder", help="capture folder with images/ (and white/, dark/)")
    p.add_argument("--exposures-s", type=float, nargs="+", default=None,
                   help="exposure times in seconds by index x{k} (default: the OGM's six)")
    _camera_args(p)
    _white_and_size_args(p)
    p.set_defaults(func=cmd_import_ogm)

    p = s.add_parser("import-lp", help="write manifest.json for an RTI capture from its .lp light file")
    p.add_argument("lp", help="the .lp file (N, then 'filename x y z' lines)")
    p.add_argument("--exposure-s", type=float, default=1.0, help="exposure time of every image, seconds")
    _camera_args(p, default_response="srgb")
    p.add_argument("--white-rate-e-per-s", type=float, required=True,
                   help="electrons/s from a perfect white diffuser at normal incidence (calibration)")
    p.add_argument("--width-m", type=float, default=None, help="sample width, metres")
    p.add_argument("--height-m", type=float, default=None, help="sample height, metres")
    p.set_defaults(func=cmd_import_lp)
    register_spheres(s)  # lights-from-spheres (takigi.capture.spheres)
    register_import(s)   # import-table, calibrate-response (takigi.capture.cli_import)

    p = s.add_parser("simulate", help="virtual gonioreflectometer: write a simulated capture folder + truth")
    p.add_argument("out", help="capture folder to write")
    p.add_argument("--kind", default="kinran", choices=("kinran", "kikko", "shusu", "cotton"), help="fabric")
    p.add_argument("--size", type=int, default=128, help="texels per side")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--subsamples", type=int, default=3, help="sub-facets per texel side")
    _protocol_args(p)
    p.add_argument("--bit-depth", type=int, default=8, help="8 (sRGB-like) or 12 / 14 (linear RAW-like)")
    p.add_argument("--response", default="recover", choices=("recover", "srgb"),
                   help="what the manifest says of the 8-bit response (recover: unknown to the merge)")
    p.add_argument("--full-well-e", type=float, default=20000.0, help="sensor full well, electrons")
    p.add_argument("--read-noise-e", type=float, default=5.0, help="sensor read noise, electrons")
    p.add_argument("--force", action="store_true",
                   help="replace an existing takigi output of another kind at OUT (never a folder takigi did not write)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from takigi.sim.mitsuba_cli import add_arguments as add_mitsuba_arguments
    add_mitsuba_arguments(p)   # --renderer mitsuba and its options
    p.set_defaults(func=cmd_simulate)

    p = s.add_parser("merge", help="HDR-merge a capture into a zarr observation store (resumable)")
    p.add_argument("capture", help="capture folder or its manifest.json")
    p.add_argument("out", help="observation store to write (a .zarr directory)")
    p.add_argument("--dtype", default="float16", choices=("float16", "float32"), help="stored reflectance type")
    p.add_argument("--tile", type=int, default=64, help="spatial chunk size, texels")
    p.add_argument("--light-chunk", type=int, default=None, help="lights per chunk (default: from a 256 MiB budget)")
    p.add_argument("--response", default=None, metavar="FILE",
                   help="a response file (calibrate-response) to use instead of the manifest's camera.response")
    p.add_argument("--restart", action="store_true", help="discard an unfinished merge instead of resuming it")
    p.add_argument("--force", action="store_true",
                   help="replace an existing takigi output of another kind at OUT (never a folder takigi did not write)")
    p.add_argument("--cluster", default=None, metavar="local[:N]|ADDRESS",
                   help="merge the light batches on a Dask cluster: local:N starts N worker processes here, an "
                        "address (tcp://host:8786) names a running scheduler whose workers share this file system; "
                        "the same store as one process (docs/cluster.md)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_merge)

    p = s.add_parser("info", help="summarise a capture manifest or an observation store")
    p.add_argument("path", help="capture folder, manifest.json or .zarr store")
    p.set_defaults(func=cmd_info)
