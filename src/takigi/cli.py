"""The `takigi` command line: a thin layer over the library.

Each area of the pipeline keeps its own subcommands in a `cli.py` module with a
`register(subparsers)` function; this module only gathers them. Errors a user can fix
(TakigiError) print as one line, `takigi: error: ...`, and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from takigi import __version__
from takigi.errors import TakigiError

# Modules that contribute subcommands, in the order `takigi --help` lists them.
COMMAND_MODULES: list[str] = [
    "takigi.demo",
    "takigi.capture.cli",
    "takigi.fit.cli",
    "takigi.plots.cli",
    "takigi.btf.cli",
    "takigi.lighting.cli",
    "takigi.view.cli",
    "takigi.scene.cli",
    "takigi.motion.cli",
    "takigi.cloth.cli",
    "takigi.export.cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="takigi",
        description="Woven-textile BTFs from multi-light captures, to a firelit Takigi Noh stage.",
    )
    parser.add_argument("--version", action="version", version=f"takigi {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # a command may run the fit after other numba stages (scene build: simulate, merge,
    # fit): the fit's vector width is set before any kernel compiles (takigi.simd)
    from takigi import simd

    simd.configure()
    try:
        result = args.func(args)
    except TakigiError as exc:
        print(f"takigi: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("takigi: interrupted; completed work is kept and the job resumes when run again",
              file=sys.stderr)
        return 130
    return int(result or 0)
