"""Reading a capture's tiles a store chunk at a time.

The observation store (takigi.capture.store) is chunked (light_chunk, tile, tile, 3) with
its own spatial `tile` (64 by default), and zarr decodes whole chunks: reading a fit tile
of 32 x 32 from 64 x 64 chunks decodes every chunk four times. Measured on a simulated
kinran store (2,160 lights, float16 obs, float32 var, zstd): 183 us per texel for a
32 x 32 read against 54 us for a 64 x 64 one (docs/fit.md, "What the fit does").

`BlockReader` reads the aligned block of `block` x `block` texels that holds a tile once
and serves the tiles inside it from memory; `iter_tiles_by_block` orders the tiles so that
a block's tiles come one after another. The block edge is the store's chunk tile where
that is a multiple of the fit's tile and a block's float32 obs + var fit in
READ_BLOCK_BUDGET (`read_block_edge`); otherwise tiles are read one by one, as before.
Every tile's values are exactly those of capture.read_tile on the same window.
"""

from __future__ import annotations

from typing import Iterator

READ_BLOCK_BUDGET = 512 * 2 ** 20   # bytes of one block's float32 obs + var (2,160 lights: 64 x 64 is 212 MiB)


def read_block_edge(capture, tile: int, budget: int = READ_BLOCK_BUDGET) -> int | None:
    """The edge of the blocks to read at once for fit tiles of `tile` texels, or None to read
    tile by tile: the capture's chunk tile (its `tile` attribute; in-memory captures have
    none) where it is a larger multiple of `tile` and its obs + var block fits `budget`."""
    chunk = getattr(capture, "tile", None)
    if not isinstance(chunk, int) or chunk <= tile or chunk % tile:
        return None
    L = capture.shape[0]
    return chunk if L * chunk * chunk * 3 * 8 <= budget else None


def iter_tiles_by_block(height: int, width: int, tile: int, block: int | None) -> Iterator[tuple[int, int, int, int]]:
    """(y0, y1, x0, x1) of the square tiles of `iter_tiles`, grouped by aligned block of
    `block` texels (blocks row-major, tiles row-major inside each); block None: row-major."""
    step = block or tile
    for by in range(0, height, step):
        for bx in range(0, width, step):
            for y0 in range(by, min(by + step, height), tile):
                for x0 in range(bx, min(bx + step, width), tile):
                    yield y0, min(y0 + tile, height), x0, min(x0 + tile, width)


class BlockReader:
    """read_tile of `capture` for tiles inside aligned blocks of `block` texels, each block
    read once and kept until a tile of another block is asked for (so tiles should come in
    `iter_tiles_by_block` order). Returns windows of the block (views, C order in their
    last two axes, as fit_tile reads them in place)."""

    def __init__(self, capture, block: int):
        self.capture = capture
        self.block = int(block)
        self.blocks_read = 0
        self._key = None
        self._obs = self._var = None

    def read_tile(self, y0: int, y1: int, x0: int, x1: int):
        b = self.block
        by, bx = y0 // b * b, x0 // b * b
        if y1 > by + b or x1 > bx + b:
            raise ValueError(f"tile [{y0}:{y1}, {x0}:{x1}] crosses a {b} x {b} read block")
        if self._key != (by, bx):
            _, H, W, _ = self.capture.shape
            self._obs = self._var = None          # the old block freed before the new one is read
            self._obs, self._var = self.capture.read_tile(by, min(by + b, H), bx, min(bx + b, W))
            self._key = (by, bx)
            self.blocks_read += 1
        return (self._obs[:, y0 - by:y1 - by, x0 - bx:x1 - bx],
                self._var[:, y0 - by:y1 - by, x0 - bx:x1 - bx])

    def release(self) -> None:
        """Drop the block held (its memory) once the fit has no more tiles to read."""
        self._key = None
        self._obs = self._var = None


def tile_reader(capture, tile: int):
    """What fit() reads its tiles through: a BlockReader where `read_block_edge` gives a
    block, else the capture itself; and the block edge (None: tile by tile)."""
    block = read_block_edge(capture, tile)
    return (BlockReader(capture, block) if block else capture), block
