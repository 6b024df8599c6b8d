"""`takigi plot KIND ...`: each plot module contributes one KIND via `register(subparsers)`."""

from __future__ import annotations

import importlib

# Plot modules, in the order `takigi plot --help` lists them.
PLOT_MODULES: list[str] = [
    "takigi.plots.capture",
    "takigi.plots.lighting",
    "takigi.plots.material",
    "takigi.plots.btf",
    "takigi.plots.scene",
]


def register(sub) -> None:
    parser = sub.add_parser("plot", help="figures of captures, materials, BTFs and light sets")
    kinds = parser.add_subparsers(dest="plot_kind", metavar="KIND", required=True)
    for name in PLOT_MODULES:
        importlib.import_module(name).register(kinds)
