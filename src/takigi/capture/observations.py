"""The observation interface every later stage reads (the fit, plots, benchmarks).

An `Observations` is a set of reflectance factors (docs/conventions.md) of shape
(lights, H, W, 3), with their per-pixel variance, the light direction of each image and
the view direction of each image, all in the sample frame. It is read tile by tile: a
spatial tile with all its lights at once, so a capture larger than memory (an OGM
capture at 3888x2529 is ~130 GB) streams.

Two implementations share this interface:
- `ArrayObservations` (here): data already in memory, from `from_arrays`.
- the zarr observation store written by the HDR merge (takigi.capture.store).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Iterator, Protocol

import numpy as np

from takigi.errors import InputError
from takigi.frames import normalize


class Observations(Protocol):
    light_dirs: np.ndarray   # (L, 3) float64 unit vectors, sample -> light
    view_dirs: np.ndarray    # (L, 3) float64 unit vectors, sample -> camera
    shape: tuple[int, int, int, int]  # (L, H, W, 3)
    metadata: dict
    identity: str            # what the data are (a digest): a resumed fit checks it

    def read_tile(self, y0: int, y1: int, x0: int, x1: int) -> tuple[np.ndarray, np.ndarray]:
        """(obs, var), each float32 (L, y1-y0, x1-x0, 3). var = inf marks a missing value."""
        ...


def iter_tiles(height: int, width: int, tile: int) -> Iterator[tuple[int, int, int, int]]:
    """(y0, y1, x0, x1) of square tiles covering an H x W image, row-major."""
    for y0 in range(0, height, tile):
        for x0 in range(0, width, tile):
            yield y0, min(y0 + tile, height), x0, min(x0 + tile, width)


@dataclass
class ArrayObservations:
    observations: np.ndarray
    variance: np.ndarray
    light_dirs: np.ndarray
    view_dirs: np.ndarray
    metadata: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return tuple(self.observations.shape)  # type: ignore[return-value]

    def read_tile(self, y0: int, y1: int, x0: int, x1: int):
        return (np.asarray(self.observations[:, y0:y1, x0:x1], dtype=np.float32),
                np.asarray(self.variance[:, y0:y1, x0:x1], dtype=np.float32))

    @property
    def identity(self) -> str:
        """A digest of the data (SHA-256 of observations, variance and directions): what a
        resumed fit checks it continues on (takigi.fit.core)."""
        h = hashlib.sha256()
        for a in (self.observations, self.variance, self.light_dirs, self.view_dirs):
            a = np.ascontiguousarray(a)
            h.update(repr((a.shape, str(a.dtype))).encode())
            h.update(memoryview(a).cast("B"))
        return "arrays:" + h.hexdigest()[:32]


def from_arrays(observations, light_dirs, view_dir=(0.0, 0.0, 1.0), variance=None,
                metadata: dict | None = None) -> ArrayObservations:
    """Wrap in-memory reflectance factors as Observations.

    observations: (lights, H, W, 3) reflectance factors (docs/conventions.md);
    light_dirs: (lights, 3) unit vectors from the sample towards each light, sample frame;
    view_dir: (3,) or (lights, 3), sample towards camera (default overhead);
    variance: same shape as observations, > 0 (inf: a missing observation), or None for unit
    variance (the fit then estimates each texel's noise level, takigi.fit.noise); a variance
    with a 0, negative or NaN value is an InputError naming it.
    """
    obs = np.asarray(observations, dtype=np.float32)
    if obs.ndim != 4 or obs.shape[-1] != 3:
        raise InputError(f"observations must have shape (lights, H, W, 3), got {obs.shape}",
                         entry="observations")
    n = obs.shape[0]
    ld = np.asarray(light_dirs, dtype=np.float64)
    if ld.shape != (n, 3):
        raise InputError(f"light_dirs must have shape ({n}, 3) to match observations, got {ld.shape}",
                         entry="light_dirs")
    _check_unit(ld, "light_dirs")
    vd = np.asarray(view_dir, dtype=np.float64)
    if vd.shape == (3,):
        vd = np.broadcast_to(vd, (n, 3)).copy()
    if vd.shape != (n, 3):
        raise InputError(f"view_dir must have shape (3,) or ({n}, 3), got {vd.shape}", entry="view_dir")
    _check_unit(vd, "view_dir")
    if variance is None:
        var = np.ones_like(obs)
    else:
        var = np.asarray(variance, dtype=np.float32)
        if var.shape != obs.shape:
            raise InputError(f"variance must have the shape of observations {obs.shape}, got {var.shape}",
                             entry="variance")
        bad = first_bad_variance(var)
        if bad is not None:
            raise InputError(f"{bad}; every variance must be > 0 (inf marks a missing observation): fix these "
                             "values, or pass variance=None to have the fit estimate the noise level from the "
                             "data (docs/fit.md, \"Noise level\")", entry="variance")
    return ArrayObservations(obs, var, normalize(ld), normalize(vd), dict(metadata or {}))


def first_bad_variance(var: np.ndarray, offset=(0, 0, 0)) -> str | None:
    """None if every value of var (L, h, w, 3) is > 0 (inf allowed: a missing observation),
    else a sentence naming the first value that is 0, negative or NaN: its light, texel
    (y, x, the tile's corner `offset` = (light0, y0, x0) added) and channel. One pass (a min,
    which NaN propagates) where all are good."""
    var = np.asarray(var)
    if var.size == 0:
        return None
    with np.errstate(invalid="ignore"):
        if var.min() > 0:
            return None
        bad = ~(var > 0)
    i = np.argwhere(bad)[0]
    val = var[tuple(i)]
    what = "NaN" if np.isnan(val) else ("0" if val == 0 else f"negative ({float(val):.3g})")
    n = int(bad.sum())
    return (f"{n} variance value{'s are' if n != 1 else ' is'} 0, negative or NaN; the first is {what} at light "
            f"{int(i[0]) + offset[0]}, texel (y {int(i[1]) + offset[1]}, x {int(i[2]) + offset[2]}), channel {int(i[3])}")


def _check_unit(v: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(v)):
        raise InputError("contains NaN or infinite values", entry=name)
    norms = np.linalg.norm(v, axis=-1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > 1e-3)
    if bad.size:
        raise InputError(f"row {bad[0]} has length {norms[bad[0]]:.4g}; directions must be unit vectors",
                         entry=name)
    below = np.flatnonzero(v[:, 2] <= 0.0)
    if below.size:
        raise InputError(f"row {below[0]} points below the sample (z <= 0); directions point away "
                         "from the surface, z > 0", entry=name)
