"""Loudness normalisation of a render (docs/music.md, "Loudness").

Integrated loudness per ITU-R BS.1770-4 (K-weighting, 400 ms blocks, absolute -70 LUFS and
relative -10 LU gating) as pyloudnorm implements it (Steinmetz & Reiss, "pyloudnorm: A simple
yet flexible loudness meter in Python", AES 150th Convention, 2021). The target is EBU R128's
programme loudness, -23 LUFS (EBU Tech 3343 / R 128, 2020), and its -1 dBTP maximum: the gain
that reaches the target is lowered, if need be, so that the sample peak stays at -1 dBFS (a
sample-peak bound, not an oversampled true peak). Pure numpy: deterministic."""

from __future__ import annotations

import math

import numpy as np

TARGET_LUFS = -23.0
PEAK_DBFS = -1.0


def integrated_lufs(x: np.ndarray, sample_rate: int) -> float:
    """Integrated loudness (LUFS) of (frames, channels) or (frames,) float samples; -inf if
    the signal is silent or shorter than one 400 ms block."""
    import pyloudnorm
    x = np.asarray(x, dtype=np.float64)
    if len(x) < int(0.4 * sample_rate):
        return -math.inf
    with np.errstate(divide="ignore"):
        return float(pyloudnorm.Meter(sample_rate).integrated_loudness(x))


def normalise(x: np.ndarray, sample_rate: int, target_lufs: float = TARGET_LUFS) -> tuple[np.ndarray, float]:
    """(x scaled to `target_lufs`, the gain in dB). A silent or too-short signal is returned
    unchanged (gain 0 dB)."""
    lufs = integrated_lufs(x, sample_rate)
    if not math.isfinite(lufs):
        return np.asarray(x, dtype=np.float64), 0.0
    gain_db = target_lufs - lufs
    peak = float(np.max(np.abs(x)))
    if peak > 0:
        gain_db = min(gain_db, PEAK_DBFS - 20 * math.log10(peak))
    return np.asarray(x, dtype=np.float64) * 10 ** (gain_db / 20), gain_db
