"""`takigi fit STORE -o MATERIAL` and `takigi relight MATERIAL --light THETA PHI` (docs/fit.md)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from takigi.errors import InputError


def open_capture(path: str):
    """An Observations from an observation store directory (takigi.capture.store) or an .npz of
    arrays (observations, light_dirs, optional view_dirs, variance; as takigi.capture.from_arrays)."""
    p = Path(path)
    if not p.exists():
        raise InputError("does not exist; pass an observation store written by the HDR merge", path=p)
    if p.is_file() and p.suffix == ".npz":
        from takigi.capture.observations import from_arrays
        with np.load(p) as z:
            need = {"observations", "light_dirs"}
            if not need <= set(z.files):
                raise InputError(f"an .npz capture needs arrays {sorted(need)} (+ view_dirs, variance); "
                                 f"it has {sorted(z.files)}", path=p)
            return from_arrays(z["observations"], z["light_dirs"],
                               z["view_dirs"] if "view_dirs" in z.files else (0.0, 0.0, 1.0),
                               variance=z["variance"] if "variance" in z.files else None)
    try:
        from takigi.capture.store import open_store
    except ImportError as exc:  # pragma: no cover - until the store lands
        raise InputError(f"cannot open observation stores in this installation ({exc})", path=p) from exc
    return open_store(p)


def _cmd_fit(args) -> int:
    from takigi.atomic import MATERIAL, check_output
    from takigi.fit import fit
    if args.tile < 1:
        raise InputError(f"must be a whole number >= 1 (texels), got {args.tile}", entry="--tile")
    if args.max_iter < 1:
        raise InputError(f"must be >= 1, got {args.max_iter}", entry="--max-iter")
    check_output(args.output, MATERIAL, inputs=[args.store], force=args.force)
    cap = open_capture(args.store)
    opts = {}
    if args.no_shadowing:
        opts["shadowing"] = False
    if args.fresnel:
        opts["fresnel"] = True
    mat = fit(cap, args.model, out=args.output, tile=args.tile, holdout=args.holdout, max_iter=args.max_iter,
              options=opts, quiet=args.quiet, source=str(args.store), lobes=args.lobes,
              error_floor=args.error_floor, noise=args.noise, force=args.force, cluster=args.cluster)
    s = mat.metadata["summary"]
    line = {k: s[k] for k in ("fitted_texels", "converged_fraction", "median_relative_rmse", "median_chi2",
                              "lobe_counts")}
    if "holdout" in s:
        line["holdout_relative_rmse"] = s["holdout"]["relative_rmse"]
    print(json.dumps(line))
    return 0


def _cmd_relight(args) -> int:
    from takigi.atomic import atomic_file, check_against_inputs
    from takigi.frames import dir_from_angles_deg
    from takigi.relighting import relight, tone_map, write_relit_exr

    lights = dir_from_angles_deg([t for t, _ in args.light], [p for _, p in args.light])
    view = dir_from_angles_deg(*args.view)
    for name, d in (("--light", lights), ("--view", view[None])):
        if np.any(d[:, 2] <= 0):
            raise InputError("theta must be below 90 degrees (directions point away from the surface)", entry=name)
    out = Path(args.output)
    stem = out.with_suffix("") if out.suffix == ".exr" else out
    names = [stem if len(lights) == 1 else stem.with_name(f"{stem.name}_{i:03d}") for i in range(len(lights))]
    for base in names:                 # never over the material (or inside its folder)
        for f in (base.with_suffix(".exr"), base.with_suffix(".png")):
            check_against_inputs(f, [args.material])
            if f.is_dir():
                raise InputError("is a directory; name an .exr file to write", path=f)
    R = relight(args.material, lights, view)
    for i, base in enumerate(names):
        write_relit_exr(base.with_suffix(".exr"), R[i],
                        {"takigi_light_deg": json.dumps(list(args.light[i])),
                         "takigi_view_deg": json.dumps(list(args.view))})
        from PIL import Image
        with atomic_file(base.with_suffix(".png")) as tmp:
            Image.fromarray(tone_map(R[i], args.exposure)).save(tmp, format="PNG")
        print(base.with_suffix(".exr"))
    return 0


def register(sub) -> None:
    p = sub.add_parser("fit", help="per-texel reflectance fit of an observation store (BTF level 0)",
                       epilog="Environment: TAKIGI_VECTOR_WIDTH=256 keeps numba's 256-bit vectors on AVX-512 "
                              "CPUs (takigi uses 512 there by default; docs/fit.md 'Vector width').")
    p.add_argument("store", help="observation store (directory) or .npz of arrays")
    p.add_argument("-o", "--output", required=True, help="material directory to write (resumes if interrupted)")
    p.add_argument("--model", default="beckmann", choices=("beckmann", "paper"))
    p.add_argument("--holdout", type=float, default=0.0,
                   help="fraction of lights held out (index %% round(1/f) == round(1/f)-1) to report relighting error")
    p.add_argument("--tile", type=int, default=32,
                   help="tile edge in texels (memory ~ lights x tile^2 x 3 x 30 bytes, plus one chunk block of a "
                        "store read at once: lights x 64^2 x 24 bytes by default)")
    p.add_argument("--max-iter", type=int, default=100)
    p.add_argument("--lobes", type=int, default=3, choices=(1, 2, 3),
                   help="at most this many specular lobes per texel, added where the data demand them "
                        "(1: the paper's single-lobe fit; docs/fit.md 'Multi-lobe texels')")
    p.add_argument("--noise", choices=("estimate", "given"), default="estimate",
                   help="estimate (default): measure each texel's noise level from the data and recalibrate "
                        "the weights where the store's variance (unit variance for arrays without one) "
                        "disagrees with it; given: trust the variance as given (docs/fit.md, \"Noise level\")")
    p.add_argument("--error-floor", type=float, default=None, metavar="R",
                   help="discrepancy floor (reflectance factor) added in quadrature to each observation's "
                        "standard deviation; default 2e-3, 0 = pure inverse-variance weights "
                        "(docs/fit.md 'Weights')")
    p.add_argument("--no-shadowing", action="store_true", help="beckmann: G = 1 instead of Smith")
    p.add_argument("--fresnel", action="store_true", help="beckmann: Schlick Fresnel with F0 = rho_s")
    p.add_argument("--force", action="store_true",
                   help="replace an existing takigi output of another kind at OUTPUT (never a folder takigi did not "
                        "write)")
    p.add_argument("--cluster", default=None, metavar="local[:N]|ADDRESS",
                   help="fit the tiles on a Dask cluster: local:N starts N worker processes here, an address "
                        "(tcp://host:8786) names a running scheduler whose workers share this file system; the "
                        "same material as one process (docs/cluster.md)")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=_cmd_fit)
    r = sub.add_parser("relight", help="render a fitted material for given light/view directions (EXR + PNG)")
    r.add_argument("material", help="material directory written by `takigi fit`")
    r.add_argument("--light", nargs=2, type=float, action="append", required=True, metavar=("THETA", "PHI"),
                   help="light direction, degrees (repeatable)")
    r.add_argument("--view", nargs=2, type=float, default=(0.0, 0.0), metavar=("THETA", "PHI"),
                   help="view direction, degrees (default overhead)")
    r.add_argument("-o", "--output", default="relit.exr", help="output .exr (a tone-mapped .png is written beside it)")
    r.add_argument("--exposure", type=float, default=1.0, help="scale before tone mapping the PNG")
    r.set_defaults(func=_cmd_relight)
