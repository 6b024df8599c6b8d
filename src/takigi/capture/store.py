"""The observation store (docs/formats/capture.md, "Observation store"): a zarr v3 group

    obs        (L, H, W, 3) float16 or float32   reflectance factors (docs/conventions.md)
    var        (L, H, W, 3) float32              their variance; inf = missing (saturated)
    light_dirs (L, 3) float64                    unit, sample frame, sample -> light
    view_dirs  (L, 3) float64                    unit, sample frame, sample -> camera
    attrs: format "takigi.observations", version 1, complete, light_chunk, tile, metadata

chunked (light_chunk, tile, tile, 3): a spatial tile with all its lights is L / light_chunk
chunk reads, and the merge writes one batch of light_chunk lights at a time (holding only
that batch in memory: light_chunk is chosen from a memory budget). The store is built in
`<store>.partial` and renamed when complete (takigi.atomic); the attrs record the batches
already written and, for each, the key of what it was computed from (`batch_keys`: the
merge's settings and the identity of every input file of its lights, takigi.capture.merge),
so an interrupted merge resumes at the missing batches and recomputes any batch whose
inputs changed (docs/formats/capture.md, "Resume"). The committed store's `identity`
(a digest of its shape, directions and batch keys) names what it holds for the fit's resume.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import zarr

from takigi.atomic import OBSERVATION_STORE, commit_dir, partial_dir, writing
from takigi.errors import InputError
from takigi.capture.observations import first_bad_variance

FORMAT = "takigi.observations"
VERSION = 1


def choose_light_chunk(n_lights: int, height: int, width: int, budget_bytes: int = 256 * 2 ** 20,
                       cap: int = 256) -> int:
    """Lights per chunk: as many (<= cap) as fit the merge's float32 obs + var batch buffer
    in budget_bytes."""
    per_light = height * width * 3 * 8
    return int(max(1, min(n_lights, cap, budget_bytes // per_light)))


def check_chunking(tile, light_chunk=None) -> None:
    """The store's chunk sizes: whole numbers >= 1 (light_chunk None: chosen from memory)."""
    for name, v in (("--tile", tile), ("--light-chunk", light_chunk)):
        if v is None and name == "--light-chunk":
            continue
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise InputError(f"must be a whole number >= 1, got {v!r}", entry=name)


def _fingerprint(light_dirs, view_dirs, shape, dtype) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(light_dirs, np.float64).tobytes())
    h.update(np.ascontiguousarray(view_dirs, np.float64).tobytes())
    h.update(repr((tuple(shape), str(dtype))).encode())
    return h.hexdigest()[:16]


def _checked_codecs():
    """The chunks' bytes-to-bytes codecs: zstd (zarr v3's default), then a CRC-32C of the
    compressed bytes (zarr v3 `crc32c` codec; Castagnoli polynomial, RFC 3720 appendix B.4),
    so any flipped or missing byte of a chunk file is an error on read, never a silently
    different value (a zstd frame without its own checksum can decode damaged bytes).
    Stores written before the checksum have zstd alone and stay readable."""
    from zarr.codecs import Crc32cCodec, ZstdCodec
    return (ZstdCodec(level=0, checksum=False), Crc32cCodec())


def _damaged(path, what: str, exc: BaseException) -> InputError:
    return InputError(f"{what} cannot be read ({type(exc).__name__}: {exc}); the store is damaged (a chunk file "
                      "is truncated or changed): merge it again with `takigi capture merge`", path=path)


def _set_attributes(group, values: dict) -> None:
    """Set several of the group's attributes in one write of its zarr.json. (`attrs.update`
    writes the whole zarr.json once per key, and a merge's metadata makes it large: its
    lights and response table.)"""
    group.update_attributes(values)


class StoreWriter:
    """Writes a store batch by batch into <path>.partial; resumes a matching partial."""

    def __init__(self, path, light_dirs, view_dirs, height, width, dtype="float16", tile=64,
                 light_chunk=None, metadata=None, resume=True, batch_keys=None):
        """batch_keys(light_chunk) -> one key per batch: what the batch is computed from; a
        resumed batch whose recorded key differs is written again (None: no keys)."""
        self.path = Path(path)
        self.part = partial_dir(self.path)
        ld = np.asarray(light_dirs, np.float64)
        vd = np.asarray(view_dirs, np.float64)
        n = len(ld)
        dtype = np.dtype(dtype)
        if dtype not in (np.float16, np.float32):
            raise InputError(f"store dtype must be float16 or float32, got {dtype}", entry="dtype")
        self.shape = (n, int(height), int(width), 3)
        check_chunking(tile, light_chunk)
        self.light_chunk = int(light_chunk or choose_light_chunk(n, height, width))
        self.tile = int(tile)
        fp = _fingerprint(ld, vd, self.shape, dtype)
        self.n_batches = -(-n // self.light_chunk)
        self.keys = [str(k) for k in batch_keys(self.light_chunk)] if batch_keys is not None else None
        if self.keys is not None and len(self.keys) != self.n_batches:
            raise ValueError(f"{len(self.keys)} batch keys for {self.n_batches} batches")
        self.done: set[int] = set()
        self.recomputed: list[int] = []     # resumed batches whose inputs changed (written again)
        if self.part.exists() and resume:
            try:
                g = zarr.open_group(str(self.part), mode="r+")
                ok = (g.attrs.get("fingerprint") == fp and g.attrs.get("light_chunk") == self.light_chunk
                      and g.attrs.get("tile") == self.tile)
            except Exception:   # unreadable leftovers of a crash: start again
                ok = False
            if ok:
                self.group = g
                old_keys = g.attrs.get("batch_keys", {})
                for b in (int(b) for b in g.attrs.get("batches_done", [])):
                    if self.keys is None or old_keys.get(str(b)) == self.keys[b]:
                        self.done.add(b)
                    else:
                        self.recomputed.append(b)
                kept = {"batches_done": sorted(self.done),
                        "batch_keys": {str(b): old_keys[str(b)] for b in sorted(self.done) if str(b) in old_keys}}
                if metadata is not None:
                    kept["metadata"] = metadata
                _set_attributes(g, kept)
            else:
                self._discard_partial()
        elif self.part.exists():
            self._discard_partial()
        if not self.part.exists():
            with writing(self.part):
                self._create(dtype, ld, vd, fp, metadata)
        self.obs = self.group["obs"]
        self.var = self.group["var"]

    def _create(self, dtype, ld, vd, fp, metadata) -> None:
        """A new empty store in <path>.partial (chunks checksummed: _checked_codecs)."""
        g = zarr.open_group(str(self.part), mode="w")
        chunks = (self.light_chunk, self.tile, self.tile, 3)
        c = _checked_codecs()
        g.create_array("obs", shape=self.shape, chunks=chunks, dtype=dtype, fill_value=np.nan, compressors=c)
        g.create_array("var", shape=self.shape, chunks=chunks, dtype=np.float32, fill_value=np.inf,
                       compressors=c)
        g.create_array("light_dirs", data=ld, compressors=c)
        g.create_array("view_dirs", data=vd, compressors=c)
        _set_attributes(g, {"format": FORMAT, "version": VERSION, "complete": False, "fingerprint": fp,
                            "light_chunk": self.light_chunk, "tile": self.tile, "batches_done": [],
                            "batch_keys": {},
                            "units": "reflectance factor (docs/conventions.md)",
                            "metadata": metadata or {}})
        self.group = g

    def _discard_partial(self) -> None:
        """Delete an unfinished store before starting over: only one that is a zarr group
        (every partial store is from its first moment), never another folder by that name."""
        if self.part.is_dir() and not (self.part / "zarr.json").is_file() and any(self.part.iterdir()):
            raise InputError("is not an unfinished observation store (no zarr.json) and takigi does not delete "
                             "folders it did not write: move it away, or choose another output", path=self.part)
        if self.part.is_dir():
            shutil.rmtree(self.part)
        else:
            self.part.unlink()

    def batch_range(self, b: int) -> tuple[int, int]:
        return b * self.light_chunk, min(self.shape[0], (b + 1) * self.light_chunk)

    def pending(self) -> list[int]:
        return [b for b in range(self.n_batches) if b not in self.done]

    def write_batch(self, b: int, obs: np.ndarray, var: np.ndarray) -> None:
        """Write batch b (a full disk: a one-line error; the batches written so far resume)."""
        with writing(self.part):
            self._write_batch(b, obs, var)

    def _write_batch(self, b: int, obs: np.ndarray, var: np.ndarray) -> None:
        l0, l1 = self.batch_range(b)
        self.obs[l0:l1] = obs
        self.var[l0:l1] = var
        if self.keys is not None:
            key = self.keys[b]
        else:   # no inputs to name: the batch's own data stand for it (identity below)
            h = hashlib.sha256()
            for a in (obs, var):
                h.update(np.ascontiguousarray(a, np.float32).tobytes())
            key = "data:" + h.hexdigest()[:32]
        self.record_done(b, key)

    def record_done(self, b: int, key: str) -> None:
        """Record batch b as written, computed from `key` (the batch and its key in one write
        of the store's metadata; takigi.capture.distributed records its workers' batches so)."""
        self.done.add(b)
        keys = dict(self.group.attrs.get("batch_keys", {}))
        keys[str(b)] = key
        _set_attributes(self.group, {"batches_done": sorted(self.done), "batch_keys": keys})

    def identity(self) -> str:
        """What the store holds, as a digest: its fingerprint and every batch's key (with
        keys, two stores of one identity were computed from the same inputs)."""
        h = hashlib.sha256(str(self.group.attrs.get("fingerprint")).encode())
        h.update(repr(sorted(self.group.attrs.get("batch_keys", {}).items())).encode())
        return h.hexdigest()[:32]

    def commit(self, extra_metadata: dict | None = None, force: bool = False) -> Path:
        missing = self.pending()
        if missing:
            raise RuntimeError(f"store has unwritten batches {missing[:5]}")
        final = {"complete": True, "identity": self.identity()}
        if extra_metadata:
            final = {"metadata": {**self.group.attrs.get("metadata", {}), **extra_metadata}, **final}
        _set_attributes(self.group, final)
        return commit_dir(self.path, OBSERVATION_STORE, force=force)


class StoreObservations:
    """A committed store opened read-only; implements takigi.capture.Observations."""

    def __init__(self, path):
        self.path = Path(path)
        try:
            g = zarr.open_group(str(self.path), mode="r")
            self._obs, self._var = g["obs"], g["var"]
            self.light_dirs = np.asarray(g["light_dirs"][:], np.float64)
            self.view_dirs = np.asarray(g["view_dirs"][:], np.float64)
        except Exception as exc:   # zarr and its codecs raise several types for damaged metadata or chunks
            raise _damaged(self.path, "an array", exc) from None
        shape = tuple(self._obs.shape)
        L = shape[0] if shape else 0
        if (len(shape) != 4 or shape[-1] != 3 or tuple(self._var.shape) != shape
                or self.light_dirs.shape != (L, 3) or self.view_dirs.shape != (L, 3)):
            raise InputError(f"the arrays' shapes disagree (obs {shape}, var {tuple(self._var.shape)}, light_dirs "
                             f"{self.light_dirs.shape}, view_dirs {self.view_dirs.shape}; expected (L, H, W, 3) and "
                             "(L, 3)); the store is damaged: merge it again", path=self.path)
        for name, d in (("light_dirs", self.light_dirs), ("view_dirs", self.view_dirs)):
            if not np.all(np.isfinite(d)) or np.any(np.abs(np.linalg.norm(d, axis=-1) - 1) > 1e-3):
                raise InputError(f"{name} holds values that are not unit vectors; the store is damaged: merge it "
                                 "again", path=self.path, entry=name)
        meta = g.attrs.get("metadata", {})
        tile = g.attrs.get("tile", 64)
        if not isinstance(meta, dict):
            raise InputError("attribute 'metadata' is not an object; the store is damaged: merge it again",
                             path=self.path, entry="metadata")
        if isinstance(tile, bool) or not isinstance(tile, int) or tile < 1:
            raise InputError(f"attribute 'tile' must be a whole number >= 1, got {tile!r}; the store is damaged: "
                             "merge it again", path=self.path, entry="tile")
        self.metadata = dict(meta)
        self.tile = int(tile)
        # what the store holds (StoreWriter.identity); stores written before it had one are
        # named by their fingerprint and their zarr.json's size and time
        ident = g.attrs.get("identity")
        if not isinstance(ident, str):
            st = (self.path / "zarr.json").stat()
            ident = f"{g.attrs.get('fingerprint')}:{st.st_size}:{st.st_mtime_ns}"
        self.identity = ident

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return tuple(self._obs.shape)  # type: ignore[return-value]

    def read_tile(self, y0: int, y1: int, x0: int, x1: int):
        try:
            obs = np.asarray(self._obs[:, y0:y1, x0:x1], dtype=np.float32)
            var = np.asarray(self._var[:, y0:y1, x0:x1], dtype=np.float32)
        except Exception as exc:   # a codec's error for a damaged chunk (crc32c: checksum mismatch)
            raise _damaged(self.path, f"tile y {y0}:{y1}, x {x0}:{x1}", exc) from None
        bad = first_bad_variance(var, (0, y0, x0))
        if bad is not None:     # the merge writes var > 0 or inf (missing) only
            raise InputError(f"{bad}; the merge writes variances > 0 (inf: missing): the store is damaged or "
                             "was not written by takigi capture merge: merge it again", path=self.path,
                             entry="var")
        return obs, var


def open_store(path: str | os.PathLike) -> StoreObservations:
    """Open a complete observation store written by the merge (module docstring)."""
    path = Path(path)
    if not path.exists():
        part = partial_dir(path)
        hint = (f"; {part} holds an unfinished merge: run `takigi capture merge` again to resume it"
                if part.exists() else "; create it with `takigi capture merge`")
        raise InputError(f"no observation store here{hint}", path=path)
    try:
        g = zarr.open_group(str(path), mode="r")
        attrs = dict(g.attrs)
    except Exception as exc:
        raise InputError(f"not a readable zarr observation store ({exc})", path=path) from None
    if attrs.get("format") != FORMAT:
        raise InputError(f"not a takigi observation store (format must be {FORMAT!r})", path=path)
    if attrs.get("version") != VERSION:
        raise InputError(f"store version {attrs.get('version')!r} is not supported (this takigi reads "
                         f"{VERSION})", path=path)
    if not attrs.get("complete"):
        raise InputError("the store is incomplete (an interrupted merge); run the merge again", path=path)
    return StoreObservations(path)
