"""The musicians' and the chorus's motion from the score (docs/music.md, "The musicians on stage").

Every curve here is a pure function of (score, figure, seed) sampled on the clip's key times:

- **breathing** (everyone): the chest rises and tips back a little, a sine at 12-17 breaths a
  minute (the resting adult rate, 12-20 / min; each figure its own rate and phase from the seed);
- **strokes** (the three drummers): the striking arm's lift `a(t)` >= 0 (radians), 0 = the hand
  on the drum head. Before each stroke at t_k the arm rises (from t_k - L to its peak at
  t_k - 0.35 L), comes down to land exactly at t_k (a = 0), rebounds and settles at a small
  hover `REST_LIFT` (t_k + R). L = min(0.45 s, 0.7 x the gap since that hand's previous
  stroke), R = min(0.12 s, 0.25 x the gap to its next), so dense passages shorten the
  preparation and never overlap two strokes. Between keys the curve is a smoothstep;
- **the nohkan's sway**: on each phrase (t0, dur) the upper body rolls to the flute side and
  back, 0.035 rad x sin(pi u), u = (t - t0) / dur; a hishigi leans forward instead.

Key times (`key_times`): a 30 fps grid plus every stroke time, so a baked clip lands each
stroke on its exact time (glTF LINEAR keys need not be uniform: glTF 2.0 section 3.11).
The score is read with takigi.music.score (timed_events: t in seconds, the one clock).
"""

from __future__ import annotations

import math

import numpy as np

from takigi.music import score as scorelib

FPS = 30.0
REST_LIFT = 0.12          # rad: the striking hand hovers this far above the head between strokes
PREP_MAX_S, REBOUND_MAX_S = 0.45, 0.12
BREATH_PER_MIN = (12.0, 17.0)


def strokes(score: dict, instrument: str) -> list[dict]:
    """The score's events of one drum (t, dur, velocity, stroke), in time order."""
    return [e for e in scorelib.timed_events(score) if e["instrument"] == instrument]


def key_times(duration_s: float, exact: list[float], fps: float = FPS) -> np.ndarray:
    """The 30 fps grid on [0, duration] with the `exact` times added (grid times within 1 ms of
    an exact one dropped, so every stroke is a key and the keys stay float32-distinct)."""
    n = int(math.floor(duration_s * fps + 1e-9))
    grid = np.arange(n + 1) / fps
    if grid[-1] < duration_s - 1e-6:
        grid = np.append(grid, duration_s)
    ex = np.unique(np.clip(np.asarray(exact, dtype=np.float64), 0.0, duration_s))
    if ex.size:
        near = np.min(np.abs(grid[:, None] - ex[None, :]), axis=1) < 1e-3
        grid = grid[~near]
    return np.unique(np.concatenate([grid, ex]))


def _smooth_keys(t: np.ndarray, keys: list[tuple[float, float]]) -> np.ndarray:
    """Piecewise smoothstep through (time, value) keys (held before the first / after the last)."""
    k = np.asarray(sorted(keys), dtype=np.float64)
    kt, kv = k[:, 0], k[:, 1]
    i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 2)
    span = np.maximum(kt[i + 1] - kt[i], 1e-9)
    u = np.clip((t - kt[i]) / span, 0.0, 1.0)
    s = u * u * (3.0 - 2.0 * u)
    return kv[i] + (kv[i + 1] - kv[i]) * s


def lift_curve(t: np.ndarray, stroke_times: list[float], velocities: list[float], peak_rad: float,
               duration_s: float) -> np.ndarray:
    """The striking arm's lift a(t) for one hand's strokes (module docstring): 0 exactly at
    each stroke time, REST_LIFT between strokes, peak_rad x velocity before each stroke."""
    t = np.asarray(t, dtype=np.float64)
    if not stroke_times:
        return np.full(t.shape, REST_LIFT)
    ts = np.asarray(stroke_times, dtype=np.float64)
    keys = [(min(0.0, ts[0] - 1.0), REST_LIFT)]
    for k, tk in enumerate(ts):
        gap_before = tk - (ts[k - 1] if k else tk - 10.0)
        gap_after = (ts[k + 1] if k + 1 < len(ts) else tk + 10.0) - tk
        prep = min(PREP_MAX_S, 0.7 * gap_before)
        reb = min(REBOUND_MAX_S, 0.25 * gap_after)
        keys += [(tk - prep, REST_LIFT), (tk - 0.35 * prep, REST_LIFT + peak_rad * velocities[k]), (tk, 0.0),
                 (tk + reb, REST_LIFT)]
    keys.append((max(duration_s, ts[-1]) + 1.0, REST_LIFT))
    # a stroke's start key may fall before the previous stroke's rebound end only when the
    # clamps above allow it (0.7 + 0.25 < 1 of the gap): never, so the keys stay in order
    return _smooth_keys(t, keys)


def breathing(t: np.ndarray, index: int, seed: int) -> np.ndarray:
    """The breath phase s(t) in [-1, 1] of figure `index` (a sine at its own rate and phase)."""
    rng = np.random.default_rng([seed, 27, index])
    rate = rng.uniform(*BREATH_PER_MIN) / 60.0
    phase = rng.uniform(0.0, 2.0 * math.pi)
    return np.sin(2.0 * math.pi * rate * np.asarray(t, dtype=np.float64) + phase)


def flute_sway(t: np.ndarray, score: dict) -> tuple[np.ndarray, np.ndarray]:
    """(roll, lean) in radians of the nohkan player's upper body: a roll to the flute side over
    each phrase, a forward lean on each hishigi (module docstring)."""
    t = np.asarray(t, dtype=np.float64)
    roll, lean = np.zeros_like(t), np.zeros_like(t)
    for e in strokes(score, "nohkan"):
        dur = max(e["dur"], 0.2)
        u = (t - e["t"]) / dur
        inside = (u >= 0) & (u <= 1)
        bump = np.where(inside, np.sin(math.pi * np.clip(u, 0, 1)), 0.0)
        if e["stroke"] == "hishigi":
            lean = np.maximum(lean, 0.06 * e["velocity"] * bump)
        else:
            roll = np.maximum(roll, 0.035 * e["velocity"] * bump)
    return roll, lean


def hand_strokes(events: list[dict], hands: int) -> list[tuple[list[float], list[float]]]:
    """The strokes split over `hands` striking hands in turn (the taiko's two sticks alternate):
    per hand ([t ...], [velocity ...])."""
    out = [([], []) for _ in range(hands)]
    for k, e in enumerate(events):
        ts, vs = out[k % hands]
        ts.append(e["t"])
        vs.append(e["velocity"])
    return out
