"""A merged store against the simulator's noise-free truth (takigi.sim.noise_free), for the
merge tests: its observations, variances, the truth, and the entries compared."""

import numpy as np

from takigi.capture.manifest import load_manifest
from takigi.capture.store import open_store
from takigi.sim import noise_free


def against_truth(store, sw, manifest):
    """(obs, var, truth, ok) of the whole store; ok: unsaturated (finite variance) and truth > 1e-3."""
    o = open_store(store)
    obs, var = o.read_tile(0, o.shape[1], 0, o.shape[2])
    m = load_manifest(manifest)
    truth = noise_free(sw, m.light_dirs, m.view_dirs)
    return obs, var, truth, np.isfinite(var) & (truth > 1e-3)


def z_scores(store, sw, manifest) -> np.ndarray:
    """|R - T| / sd of every entry compared."""
    obs, var, truth, ok = against_truth(store, sw, manifest)
    return np.abs(obs[ok] - truth[ok]) / np.sqrt(var[ok])
