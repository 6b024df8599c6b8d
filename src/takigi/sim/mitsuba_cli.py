"""`takigi capture simulate --renderer mitsuba`: the options of the path-traced
gonioreflectometer (takigi.sim.mitsuba_capture) and the call; takigi.capture.cli adds
these options to `simulate` and hands over when --renderer is mitsuba."""

from __future__ import annotations

from takigi.errors import InputError


def add_arguments(p) -> None:
    """The --renderer switch and the path tracer's own options on the `simulate` parser."""
    p.add_argument("--renderer", default="model", choices=("model", "mitsuba"),
                   help="model: texels as sums of the fit model's lobes (fast); mitsuba: yarn-level "
                        "woven geometry path-traced with Mitsuba 3 (kinran, kikko, shusu; writes heldout.npz)")
    p.add_argument("--spp", type=int, default=256, help="mitsuba: path samples per texel and light")
    p.add_argument("--max-depth", type=int, default=6, help="mitsuba: longest light path (bounces + 1)")
    p.add_argument("--heldout", type=int, default=24,
                   help="mitsuba: held-out lights off the protocol's grid rendered as the evaluation truth")
    p.add_argument("--heldout-spp", type=int, default=None,
                   help="mitsuba: samples per texel of the held-out truth (default 4 x --spp)")


def run(args, camera, protocol) -> None:
    """Simulate with the path tracer from parsed `simulate` arguments."""
    from takigi.sim.mitsuba_capture import simulate_mitsuba_capture
    from takigi.sim.weave_geometry import KINDS
    if args.kind not in KINDS:
        raise InputError(f"the mitsuba renderer builds {', '.join(KINDS)}, not {args.kind!r}", entry="--kind")
    for name, v in (("--size", args.size), ("--spp", args.spp), ("--max-depth", args.max_depth),
                    ("--heldout", args.heldout)) + ((("--heldout-spp", args.heldout_spp),)
                                                    if args.heldout_spp is not None else ()):
        if v < 1:
            raise InputError(f"must be >= 1, got {v}", entry=name)
    out = simulate_mitsuba_capture(args.out, kind=args.kind, size=args.size, seed=args.seed, protocol=protocol,
                                   camera=camera, spp=args.spp, max_depth=args.max_depth, n_heldout=args.heldout,
                                   heldout_spp=args.heldout_spp, response=args.response, quiet=args.quiet,
                                   force=args.force)
    print(f"wrote {out} (manifest.json, images/, white/, heldout.npz)")
