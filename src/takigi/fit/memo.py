"""Memoisation of per-light-set constants of the fit.

Every tile of a fit (and every fit of the same protocol in one process) shares its light
directions; constants of the light set alone (the lights' solid angles, the light-spacing
floor of the lobe width) are computed once per distinct set of directions, keyed by the
bytes of the array (a 128-bit BLAKE2b digest with its shape and dtype), not recomputed per
tile or per call. Array results are returned read-only so that no caller can change what
the next caller gets.
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np

MAX_ENTRIES = 64     # distinct light sets kept per function (a process rarely sees more than a few)


def per_light_set(fn):
    """Decorator: fn(dirs) (one (L, 3) array argument) cached by the array's contents."""
    cache: dict = {}

    @functools.wraps(fn)
    def wrapper(dirs):
        a = np.ascontiguousarray(dirs, dtype=np.float64)
        key = (a.shape, hashlib.blake2b(a.tobytes(), digest_size=16).digest())
        if key not in cache:
            if len(cache) >= MAX_ENTRIES:
                cache.clear()
            out = fn(a)
            if isinstance(out, np.ndarray):
                out.setflags(write=False)
            cache[key] = out
        return cache[key]

    wrapper.cache_clear = cache.clear
    return wrapper
