"""What each batch of a merge is computed from, as a key (docs/formats/capture.md, "Resume").

A merge resumes an interrupted `<store>.partial` batch by batch. A batch may be kept only
if it would come out the same now, so each batch records a key, the SHA-256 of:

- the merge's settings: the manifest's camera block (as validated, with defaults), its
  white_reference block, the response table in use (recovered or read: its bytes), the
  store dtype and this key scheme's version;
- for each light of the batch, in order: its stack key (direction and view), and for
  every file it reads (exposures, dark frames, white reference and its dark) the
  resolved path, exposure time, size in bytes and modification time in nanoseconds.

A changed manifest value that affects every light (white reflectance, smoothing, full
well, ...) therefore restarts every batch; a re-shot or edited image restarts only its
batch. File identity is (size, mtime) as in make and rsync: an edit that restores both
is not seen (hashing every image's bytes would read the capture twice).
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from takigi.atomic import PathResolver

SCHEME = "takigi-merge-keys-1"


def file_identity(path, resolver: PathResolver | None = None) -> list:
    """[resolved path, size, mtime_ns] of a file ([path, None, None] if it cannot be stat'ed).
    resolver: one shared by the calls for a capture's files resolves each folder once."""
    p, st = (resolver or PathResolver()).resolve_stat(path)
    if st is None:
        return [p, None, None]
    return [p, int(st.st_size), int(st.st_mtime_ns)]


def settings_key(manifest, table: np.ndarray | None, dtype: str) -> str:
    """The part of every batch's key that does not depend on the light."""
    h = hashlib.sha256(SCHEME.encode())
    doc = {"camera": manifest.camera, "white_reference": manifest.white_reference, "dtype": str(dtype)}
    h.update(json.dumps(doc, sort_keys=True, default=str).encode())
    h.update(b"no table" if table is None else np.ascontiguousarray(table, np.float64).tobytes())
    return h.hexdigest()


def stack_identity(stack, resolver: PathResolver | None = None) -> list:
    """What one light's merge reads: its key and every file with its exposure time."""
    resolver = resolver or PathResolver()

    def frame(fr) -> list:
        return [fr.exposure_s, file_identity(fr.file, resolver),
                None if fr.dark is None else file_identity(fr.dark, resolver)]

    return [stack.key, [frame(fr) for fr in stack.frames], None if stack.white is None else frame(stack.white)]


def batch_keys(manifest, table, dtype: str, light_chunk: int) -> list[str]:
    """One key per batch of light_chunk consecutive lights (the store's batches)."""
    base = settings_key(manifest, table, dtype)
    resolver = PathResolver()
    ids = [stack_identity(s, resolver) for s in manifest.stacks]
    out = []
    for l0 in range(0, len(ids), light_chunk):
        h = hashlib.sha256(base.encode())
        h.update(json.dumps(ids[l0:l0 + light_chunk]).encode())
        out.append(h.hexdigest()[:32])
    return out
