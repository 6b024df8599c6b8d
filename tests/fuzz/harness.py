"""A seeded fuzz harness for the readers of takigi's own files (docs/fuzz.md).

Given a file or directory takigi wrote and a reader callable, `fuzz` makes seeded
mutations of it (byte flips, truncations, zeroed spans; for JSON documents value
deletions, swaps, type changes and deep nesting), runs the reader on each in-process,
restores the original after each case, and classifies the outcome:

    ok         the reader returned (the damage did not matter to it)
    clean      the reader raised takigi.errors.InputError (the CLI's one-line error)
    traceback  any other exception: a bug (the CLI would print a Python traceback)
    hang       the reader did not return within `hang_s` (signal.setitimer; a hang
               detector with a generous limit, not a speed requirement)

`must_detect(rel_path, kind)` names the mutations a checksum covers: for those, "ok" is a
failure too (`Report.undetected`), so a flipped bit in a checksummed chunk can never be
read silently.
"""

from __future__ import annotations

import copy
import json
import os
import random
import signal
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from takigi.errors import InputError


class Hang(BaseException):
    """Raised by the alarm in a reader that runs past the hang limit (BaseException: a
    reader's `except Exception` cannot swallow it)."""


@dataclass
class Case:
    index: int
    file: str          # relative to the fuzzed root ("" for a single file)
    kind: str          # flip, truncate, zero, json-delete, json-type, json-swap, json-nest
    outcome: str = ""  # ok, clean, traceback, hang
    detail: str = ""


@dataclass
class Report:
    name: str
    cases: list[Case] = field(default_factory=list)
    undetected: list[Case] = field(default_factory=list)

    def count(self, outcome: str) -> int:
        return sum(c.outcome == outcome for c in self.cases)

    def row(self) -> dict:
        return {"reader": self.name, "cases": len(self.cases), "ok": self.count("ok"),
                "clean": self.count("clean"), "tracebacks": self.count("traceback"),
                "hangs": self.count("hang"), "undetected": len(self.undetected)}

    def failures(self) -> str:
        bad = [c for c in self.cases if c.outcome in ("traceback", "hang")] + self.undetected
        return "\n".join(f"[{c.index}] {c.file or '.'} {c.kind} -> {c.outcome}: {c.detail}" for c in bad[:8])


ROWS: list[dict] = []   # the session's table rows (record; printed by tests/fuzz/conftest.py)


def record(report: Report) -> None:
    """Keep the report's table row for the session's summary (docs/fuzz.md's table)."""
    ROWS.append(report.row())


# --- mutations ------------------------------------------------------------------------------

def _flip(data: bytes, rng: random.Random) -> bytes:
    if not data:
        return b"\x00"
    b = bytearray(data)
    i = rng.randrange(len(b))
    b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def _truncate(data: bytes, rng: random.Random) -> bytes:
    return data[:rng.randrange(len(data))] if data else b""


def _zero(data: bytes, rng: random.Random) -> bytes:
    if not data:
        return data
    i = rng.randrange(len(data))
    n = rng.randint(1, max(1, min(64, len(data) - i)))
    out = data[:i] + b"\x00" * n + data[i + n:]
    return out if out != data else _flip(data, rng)


_ODD_VALUES = [None, True, -1, 0, 1e308, -1e308, 2 ** 70, "x", "", [], {}, [1, 2], {"a": 1}, 3.5, "NaN"]


def _json_paths(doc, prefix=()):
    """Every (path, value) in a JSON document, the root excluded."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((prefix + (k,), v))
            out.extend(_json_paths(v, prefix + (k,)))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:16]):
            out.append((prefix + (i,), v))
            out.extend(_json_paths(v, prefix + (i,)))
    return out


def _json_mutate(data: bytes, rng: random.Random, kind: str) -> bytes | None:
    try:
        doc = json.loads(data)
    except ValueError:
        return None
    if kind == "json-nest":
        depth = rng.choice([200, 2000, 100000])
        return (b"[" * depth + b"1" + b"]" * depth) if rng.random() < 0.5 else \
            (b'{"a":' * depth + b"1" + b"}" * depth)
    paths = _json_paths(doc)
    if not paths:
        return json.dumps(rng.choice(_ODD_VALUES)).encode()
    path, value = rng.choice(paths)
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    last = path[-1]
    if kind == "json-delete":
        del parent[last]
    elif kind == "json-type":
        parent[last] = rng.choice([v for v in _ODD_VALUES if type(v) is not type(value)] or [None])
    elif kind == "json-swap":   # another entry's value in its place
        parent[last] = copy.deepcopy(rng.choice(paths)[1])
    return json.dumps(doc).encode()


BYTE_KINDS = ("flip", "truncate", "zero")
JSON_KINDS = ("json-delete", "json-type", "json-swap", "json-nest")


def _files(root: Path) -> list[str]:
    if root.is_file():
        return [""]
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def fuzz(name: str, root: str | os.PathLike, reader: Callable[[Path], object], n: int, seed: int = 0,
         must_detect: Callable[[str, str], bool] = lambda rel, kind: False,
         weight: Callable[[str], float] = lambda rel: 1.0, hang_s: float = 300.0,
         digest: Callable[[object], object] | None = None) -> Report:
    """Run `n` seeded mutation cases of the file or directory `root` through `reader`.

    Each case damages one file (chosen with `weight`), runs `reader(root)`, and restores
    the file. JSON files (.json) also get the JSON mutations. `digest(result)`: where a
    checksum covers the decoded values rather than the bytes (the BTF store), a must-detect
    case that reads values identical to the undamaged read (a flip in a byte the
    decompressor ignores) is not a silent misread."""
    root = Path(root)
    rng = random.Random(seed)
    files = _files(root)
    weights = [weight(f) for f in files]
    report = Report(name)
    result = reader(root)      # the undamaged original must read (else every case is "clean")
    reference = digest(result) if digest is not None else None
    old = signal.signal(signal.SIGALRM, _on_alarm)
    try:
        for i in range(n):
            rel = rng.choices(files, weights)[0]
            p = root / rel if rel else root
            original = p.read_bytes()
            kinds = BYTE_KINDS + (JSON_KINDS if p.suffix == ".json" else ())
            kind = rng.choice(kinds)
            mutated = (_json_mutate(original, rng, kind) if kind.startswith("json") else
                       {"flip": _flip, "truncate": _truncate, "zero": _zero}[kind](original, rng))
            if mutated is None or mutated == original:
                kind, mutated = "flip", _flip(original, rng)
            case = Case(i, rel, kind)
            try:
                p.write_bytes(mutated)
                result = _run(reader, root, case, hang_s)
            finally:
                p.write_bytes(original)
            report.cases.append(case)
            if case.outcome == "ok" and digest is not None and digest(result) == reference:
                case.detail = "values unchanged"
            elif case.outcome == "ok" and must_detect(rel, kind):
                case.detail = "damage read silently"
                report.undetected.append(case)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return report


def _on_alarm(signum, frame):
    raise Hang()


def _run(reader, root: Path, case: Case, hang_s: float):
    signal.setitimer(signal.ITIMER_REAL, hang_s)
    try:
        result = reader(root)
        case.outcome = "ok"
        return result
    except Hang:
        case.outcome, case.detail = "hang", f"no return within {hang_s} s"
    except InputError as exc:
        case.outcome, case.detail = "clean", str(exc)[:200]
    except RecursionError as exc:
        case.outcome, case.detail = "traceback", f"RecursionError: {exc}"
    except Exception as exc:   # noqa: BLE001 - the point: anything else is a bug
        tb = traceback.extract_tb(exc.__traceback__)
        where = f"{Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else "?"
        case.outcome, case.detail = "traceback", f"{type(exc).__name__}: {str(exc)[:160]} at {where}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
