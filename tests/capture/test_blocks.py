"""Reading a capture's tiles a store chunk at a time (takigi.capture.blocks) and fit()'s use
of it: every tile read exactly as capture.read_tile reads it, each chunk block read once,
the fit's results and its resume unchanged."""

import numpy as np
import pytest

from takigi.capture import blocks
from takigi.capture.observations import iter_tiles
from takigi.capture.store import StoreWriter, open_store
from takigi.fit import core, fit
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render

FIELDS = ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual", "converged", "flags")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A 24 x 40 store (chunk tile 16: edge blocks are partial) of synthetic single-lobe texels, 72 lights."""
    rng = np.random.default_rng(3)
    ld = ogm_light_dirs(theta_step=15.0, phi_step=30.0)
    cap = render(random_parameters((24, 40), rng), ld, rng=rng)
    obs, var = cap.read_tile(0, 24, 0, 40)
    path = tmp_path_factory.mktemp("blocks") / "obs.zarr"
    w = StoreWriter(path, ld, cap.view_dirs, 24, 40, dtype="float16", tile=16)
    for b in w.pending():
        l0, l1 = w.batch_range(b)
        w.write_batch(b, obs[l0:l1], var[l0:l1])
    w.commit()
    return open_store(path)


@pytest.mark.parametrize("H, W, tile, block", [(24, 40, 8, 16), (24, 40, 8, None), (17, 33, 4, 16), (5, 5, 2, 4)])
def test_tiles_by_block_cover_the_image_once_and_group_by_block(H, W, tile, block):
    tiles = list(blocks.iter_tiles_by_block(H, W, tile, block))
    assert sorted(tiles) == sorted(iter_tiles(H, W, tile))
    if block is None:
        assert tiles == list(iter_tiles(H, W, tile))
        return
    keys = [(y0 // block, x0 // block) for y0, _, x0, _ in tiles]
    runs = [k for i, k in enumerate(keys) if i == 0 or k != keys[i - 1]]
    assert len(runs) == len(set(keys))          # each block's tiles in one run
    for y0, y1, x0, x1 in tiles:                # no tile crosses a block
        assert (y1 - 1) // block == y0 // block and (x1 - 1) // block == x0 // block


def test_block_edge_rules(store):
    assert blocks.read_block_edge(store, 8) == 16
    assert blocks.read_block_edge(store, 16) is None            # the chunk is the tile: nothing to share
    assert blocks.read_block_edge(store, 32) is None
    assert blocks.read_block_edge(store, 6) is None             # 16 is not a multiple of 6
    per_block = store.shape[0] * 16 * 16 * 3 * 8
    assert blocks.read_block_edge(store, 8, budget=per_block) == 16
    assert blocks.read_block_edge(store, 8, budget=per_block - 1) is None
    mem = render(random_parameters((4, 4), np.random.default_rng(0)), store.light_dirs)
    assert blocks.read_block_edge(mem, 2) is None                # in memory: no chunks


def test_block_reader_serves_the_stores_values_and_reads_each_block_once(store):
    reader = blocks.BlockReader(store, 16)
    tiles = list(blocks.iter_tiles_by_block(24, 40, 8, 16))
    for t in tiles:
        o, v = reader.read_tile(*t)
        o_ref, v_ref = store.read_tile(*t)
        assert o.dtype == np.float32 and v.dtype == np.float32
        np.testing.assert_array_equal(o, o_ref)
        np.testing.assert_array_equal(v, v_ref)
    assert reader.blocks_read == 2 * 3       # ceil(24/16) x ceil(40/16)
    with pytest.raises(ValueError, match="crosses"):
        reader.read_tile(8, 24, 0, 8)
    reader.release()
    assert reader._obs is None


def test_fit_reads_each_block_once_with_the_same_results(store, monkeypatch, tmp_path):
    reads = []
    real_read = type(store).read_tile
    monkeypatch.setattr(type(store), "read_tile", lambda self, *w: (reads.append(w), real_read(self, *w))[1])
    by_block = fit(store, tile=8, lobes=1, quiet=True)
    assert len(reads) == 6 and all(y1 - y0 <= 16 and x1 - x0 <= 16 for y0, y1, x0, x1 in reads)
    reads.clear()
    monkeypatch.setattr(core, "tile_reader", lambda capture, tile: (capture, None))     # tile by tile, as before
    per_tile = fit(store, tile=8, lobes=1, quiet=True)
    assert len(reads) == 15
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(by_block, f), getattr(per_tile, f), err_msg=f)


def test_interrupted_fit_by_block_resumes_to_the_same_result(store, tmp_path):
    whole = fit(store, tile=8, lobes=1, quiet=True, holdout=0.2)
    out = tmp_path / "mat"
    with pytest.raises(KeyboardInterrupt):
        fit(store, out=out, tile=8, lobes=1, quiet=True, holdout=0.2, _stop_after_tiles=3)   # inside the first block
    resumed = fit(store, out=out, tile=8, lobes=1, quiet=True, holdout=0.2)
    assert resumed.metadata["summary"]["tiles_resumed"] == 3
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(resumed, f), getattr(whole, f), err_msg=f)
