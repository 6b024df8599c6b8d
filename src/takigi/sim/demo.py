"""The capture part of `takigi demo`: simulate a capture, merge it, summarise, plot."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def demo_capture(out_dir: str | os.PathLike, kind: str = "kinran", size: int = 64, quick: bool = True,
                 quiet: bool = True) -> dict:
    """Simulate a `kind` capture (quick: theta step 9, phi step 15; else the full OGM
    protocol), HDR-merge it into an observation store and plot it.

    Returns {"capture", "store", "truth", "plots": [...], "summary": str, "median_rel_err"}.
    Resumes: a finished capture or store is reused."""
    from takigi.capture.merge import merge_capture
    from takigi.capture.protocol import ogm_protocol
    from takigi.capture.store import open_store
    from takigi.plots.capture import plot_capture
    from takigi.sim import noise_free, simulate_swatch
    from takigi.sim.capture import simulate_capture

    out = Path(out_dir)
    cap, store = out / f"{kind}_capture", out / f"{kind}_obs.zarr"
    pr = ogm_protocol(9, 15) if quick else ogm_protocol()
    sw = simulate_swatch(kind, size, seed=0)
    if not (cap / "manifest.json").exists():
        simulate_capture(cap, swatch=sw, protocol=pr, quiet=quiet)
    if not (store / "zarr.json").exists():
        merge_capture(cap, store, quiet=quiet)
    obs = open_store(store)
    o, v = obs.read_tile(0, size, 0, size)
    truth = noise_free(sw, obs.light_dirs, obs.view_dirs)
    ok = np.isfinite(v) & (truth > 0)
    err = float(np.median(np.abs(o[ok] / truth[ok] - 1)))
    plots = plot_capture(store, out / "plots")
    n_img = sum(len(x["exposures_s"]) for x in obs.metadata["lights"])
    summary = (f"{kind} {size}x{size} texels: {obs.shape[0]} light directions, {n_img} 8-bit images -> "
               f"{store} ({ok.mean():.1%} texel-lights measured); median relative error against the "
               f"noise-free simulation {err:.2%}")
    return {"capture": cap, "store": store, "truth": cap / "truth.npz", "plots": plots, "summary": summary,
            "median_rel_err": err}
