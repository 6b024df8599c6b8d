"""Score files (docs/formats/score.md): load, validate and time a hayashi score.

A score is JSON `{"format": "takigi-score", "version": 1, "bars": N, "grid": {...},
"tempo": [...], "events": [...]}`. Time is counted in bars of the eight-beat grid
(yatsu-byoshi, the Noh hayashi's eight-beat measure, beats numbered 1..8 as in hayashi
notation; Tamba Akira, "The Musical Structure of Noh", tr. Patricia Matoré, Tokai Univ. Press
1981, ch. on rhythm) with `subdivision` positions per beat (2: the half-beats on which the
kakegoe and many strokes fall). The tempo map is piecewise constant: each entry `{"bar", "bpm"}`
holds from its bar to the next entry's; the beat time is then the sum of 60 / bpm over the
beats before it (exact, no integration error). Jo-ha-kyu (the-noh.com, "Johakyū") is a tempo
map whose bpm rises from entry to entry; the validator does not insist on that (a user's
score may slow down), it only insists on a well-formed map.

Every error is an InputError naming the file and the entry (`events[12]`, `tempo[1].bpm`, ...).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from takigi.errors import InputError

FORMAT = "takigi-score"
VERSION = 1
BEATS_PER_BAR = 8                       # yatsu-byoshi
# instrument -> the strokes / calls it knows (docs/formats/score.md, "Instruments")
INSTRUMENTS: dict[str, tuple[str, ...]] = {
    "nohkan": ("phrase", "hishigi"),
    "kotsuzumi": ("pon", "ta", "chi", "pu"),
    "otsuzumi": ("kan", "don"),
    "taiko": ("ten", "tsuku"),
    "kakegoe": ("yo", "ho", "iya"),
    # the chorus: a phrase of unison chant (utai) in its soft or strong mode (Tamba, ibid.)
    "jiutai": ("yowagin", "tsuyogin"),
}
DRUMS = ("kotsuzumi", "otsuzumi", "taiko")
# which instruments hold a sound for a duration (the others are strokes: duration 0)
SUSTAINED = ("nohkan", "jiutai")
# which of those must have one (a chant phrase of no length sings nothing)
NEEDS_DURATION = ("jiutai",)


def _num(v, where: str, path) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"must be a finite number, got {v!r}", path=path, entry=where)
    return float(v)


def _on_grid(x: float, sub: int) -> bool:
    return abs(x * sub - round(x * sub)) < 1e-9


def validate(score: dict, path=None) -> dict:
    """Check `score` (a parsed score file); return it with `tempo` and `events` sorted.

    Refused: a wrong format/version; a grid other than 8 beats per bar or a subdivision not in
    1, 2, 4; an empty, unsorted or non-positive tempo map, or one not starting at bar 0; an
    unknown instrument or stroke; a bar outside 0..bars-1, a beat outside [1, 9) or off the
    grid; a negative duration, or a duration on a stroke instrument, or none on a chorus phrase,
    or one running past the end of the score."""
    if not isinstance(score, dict):
        raise InputError("a score is a JSON object (docs/formats/score.md)", path=path)
    if score.get("format") != FORMAT:
        raise InputError(f"not a score file: format must be {FORMAT!r}, got {score.get('format')!r}",
                         path=path, entry="format")
    if score.get("version") != VERSION:
        raise InputError(f"unsupported score version {score.get('version')!r}; this takigi reads version {VERSION}",
                         path=path, entry="version")
    grid = score.get("grid", {})
    if not isinstance(grid, dict):
        raise InputError("must be an object {beats_per_bar, subdivision}", path=path, entry="grid")
    if grid.get("beats_per_bar", BEATS_PER_BAR) != BEATS_PER_BAR:
        raise InputError(f"the grid is the eight-beat yatsu-byoshi: beats_per_bar must be {BEATS_PER_BAR}, "
                         f"got {grid.get('beats_per_bar')!r}", path=path, entry="grid.beats_per_bar")
    sub = grid.get("subdivision", 2)
    if sub not in (1, 2, 4) or isinstance(sub, bool):
        raise InputError(f"must be 1, 2 or 4 positions per beat, got {sub!r}", path=path, entry="grid.subdivision")
    bars = score.get("bars")
    if isinstance(bars, bool) or not isinstance(bars, int) or bars < 1:
        raise InputError(f"must be an integer >= 1 (the score's length in bars), got {bars!r}",
                         path=path, entry="bars")
    tempo = score.get("tempo")
    if not isinstance(tempo, list) or not tempo:
        raise InputError("must be a non-empty list of {bar, bpm}", path=path, entry="tempo")
    prev = -1
    for i, t in enumerate(tempo):
        w = f"tempo[{i}]"
        if not isinstance(t, dict):
            raise InputError("must be an object {bar, bpm}", path=path, entry=w)
        b = t.get("bar")
        if isinstance(b, bool) or not isinstance(b, int) or not (0 <= b < bars) or b <= prev:
            raise InputError(f"bar must be an integer in 0..{bars - 1}, after the previous entry's; got {b!r}",
                             path=path, entry=f"{w}.bar")
        if i == 0 and b != 0:
            raise InputError("the tempo map must start at bar 0", path=path, entry=f"{w}.bar")
        bpm = _num(t.get("bpm"), f"{w}.bpm", path)
        if not (10 <= bpm <= 400):
            raise InputError(f"must be 10..400 beats per minute, got {bpm!r}", path=path, entry=f"{w}.bpm")
        prev = b
    events = score.get("events")
    if not isinstance(events, list):
        raise InputError("must be a list of events", path=path, entry="events")
    total_beats = bars * BEATS_PER_BAR
    for i, e in enumerate(events):
        w = f"events[{i}]"
        if not isinstance(e, dict):
            raise InputError("must be an object {instrument, stroke, bar, beat}", path=path, entry=w)
        inst = e.get("instrument")
        if inst not in INSTRUMENTS:
            raise InputError(f"unknown instrument {inst!r}; use one of {', '.join(INSTRUMENTS)}",
                             path=path, entry=f"{w}.instrument")
        stroke = e.get("stroke")
        if stroke not in INSTRUMENTS[inst]:
            raise InputError(f"unknown {inst} stroke {stroke!r}; use one of {', '.join(INSTRUMENTS[inst])}",
                             path=path, entry=f"{w}.stroke")
        bar = e.get("bar")
        if isinstance(bar, bool) or not isinstance(bar, int) or not (0 <= bar < bars):
            raise InputError(f"bar must be an integer in 0..{bars - 1}, got {bar!r}", path=path, entry=f"{w}.bar")
        beat = _num(e.get("beat"), f"{w}.beat", path)
        if not (1 <= beat < BEATS_PER_BAR + 1):
            raise InputError(f"beat must be in [1, {BEATS_PER_BAR + 1}) (beats 1..8 of the bar), got {beat!r}",
                             path=path, entry=f"{w}.beat")
        if not _on_grid(beat - 1, sub):
            raise InputError(f"beat {beat!r} is off the grid: beats fall on multiples of 1/{sub} "
                             f"(grid.subdivision {sub})", path=path, entry=f"{w}.beat")
        dur = _num(e.get("duration_beats", 0), f"{w}.duration_beats", path)
        if dur < 0:
            raise InputError(f"a duration must be >= 0 beats, got {dur!r}", path=path, entry=f"{w}.duration_beats")
        if dur > 0 and inst not in SUSTAINED:
            raise InputError(f"a {inst} stroke has no duration (only {', '.join(SUSTAINED)} holds a sound); "
                             f"drop duration_beats", path=path, entry=f"{w}.duration_beats")
        if dur == 0 and inst in NEEDS_DURATION:
            raise InputError(f"a {inst} phrase needs its length: duration_beats > 0", path=path,
                             entry=f"{w}.duration_beats")
        if not _on_grid(dur, sub):
            raise InputError(f"duration {dur!r} is off the grid (multiples of 1/{sub} beat)", path=path,
                             entry=f"{w}.duration_beats")
        if bar * BEATS_PER_BAR + beat - 1 + dur > total_beats + 1e-9:
            raise InputError(f"runs past the end of the score (bar {bars})", path=path, entry=f"{w}.duration_beats")
        vel = _num(e.get("velocity", 1.0), f"{w}.velocity", path)
        if not (0 < vel <= 1):
            raise InputError(f"must be in (0, 1], got {vel!r}", path=path, entry=f"{w}.velocity")
    out = dict(score)
    out["tempo"] = sorted(tempo, key=lambda t: t["bar"])
    out["events"] = sorted(events, key=lambda e: (e["bar"], e["beat"], e["instrument"]))
    return out


def load(path) -> dict:
    """Read and validate a score file."""
    path = Path(path)
    try:
        score = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("no such score file", path=path) from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"not a readable JSON score: {exc}", path=path) from None
    return validate(score, path=path)


def beat_time(score: dict, beat_index: float) -> float:
    """Seconds from the start to `beat_index` (0 = beat 1 of bar 0) under the tempo map."""
    tempo = score["tempo"]
    t = 0.0
    for i, seg in enumerate(tempo):
        b0 = seg["bar"] * BEATS_PER_BAR
        b1 = tempo[i + 1]["bar"] * BEATS_PER_BAR if i + 1 < len(tempo) else math.inf
        if beat_index <= b0:
            break
        t += (min(beat_index, b1) - b0) * 60.0 / float(seg["bpm"])
    return t


def duration_s(score: dict) -> float:
    """The score's length in seconds (the end of its last bar)."""
    return beat_time(score, score["bars"] * BEATS_PER_BAR)


def timed_events(score: dict) -> list[dict]:
    """The events with `t` (start, s) and `dur` (s) added, in time order — what the synthesis
    schedules (viewer/src/audio/schedule.ts reads exactly these fields)."""
    out = []
    for e in score["events"]:
        b = e["bar"] * BEATS_PER_BAR + float(e["beat"]) - 1
        t0 = beat_time(score, b)
        t1 = beat_time(score, b + float(e.get("duration_beats", 0)))
        out.append({"instrument": e["instrument"], "stroke": e["stroke"], "t": t0, "dur": t1 - t0,
                    "velocity": float(e.get("velocity", 1.0))})
    out.sort(key=lambda e: (e["t"], e["instrument"]))
    return out

