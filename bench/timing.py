"""Timing helper shared by the bench/ scripts (imported as a sibling module)."""

from __future__ import annotations

import time


def best(fn, repeat):
    """(fastest wall time of `repeat` calls of fn, the last call's result): on a shared,
    noisy machine the minimum is the least disturbed run."""
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out
