"""fit_tile's reused per-thread scratch (core._tile_buffers): a tile fitted after others
(larger, smaller, other lights) gives exactly what it gives on fresh buffers."""

import threading

import numpy as np

from takigi.fit import core
from takigi.fit.fitlights import FitLights
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.models import get_model

LD = ogm_light_dirs(theta_step=6.0, phi_step=10.0)


def _tile(seed, h, w):
    rng = np.random.default_rng(seed)
    cap = render(random_parameters((h, w), rng), LD, rng=rng)
    return cap.read_tile(0, h, 0, w), np.asarray(cap.view_dirs, np.float64)


def _fit(tile, vd, hold_every=0):
    (obs, var) = tile
    L = len(LD)
    hold = (np.arange(L) % hold_every == 0) if hold_every else np.zeros(L, bool)
    return core.fit_tile(obs, var, FitLights.build(LD, vd, ~hold, "beckmann"), get_model("beckmann"), 1.0, 0.0, 100)


def _same(a, b):
    for k in ("theta", "rho", "cost", "iterations", "flags", "residual", "hold"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_reused_buffers_give_the_fresh_result():
    small, vd = _tile(1, 2, 3)
    big, _ = _tile(2, 4, 4)
    core.free_tile_buffers()
    fresh = _fit(small, vd)
    core.free_tile_buffers()
    _fit(big, vd)                           # larger tile first: small reuses a slice
    _same(_fit(small, vd), fresh)
    _fit(big, vd, hold_every=5)             # other light counts: new buffers
    _same(_fit(small, vd), fresh)
    core.free_tile_buffers()
    fresh_h = _fit(small, vd, hold_every=5)
    _fit(big, vd, hold_every=5)
    _same(_fit(small, vd, hold_every=5), fresh_h)


def test_threads_have_their_own_buffers():
    a, vd = _tile(3, 3, 3)
    b, _ = _tile(4, 3, 3)
    core.free_tile_buffers()
    ref = {0: _fit(a, vd), 1: _fit(b, vd)}
    out = {}

    def work(i, tile):
        for _ in range(3):
            out[i] = _fit(tile, vd)
    ts = [threading.Thread(target=work, args=(i, t)) for i, t in ((0, a), (1, b))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    _same(out[0], ref[0])
    _same(out[1], ref[1])
