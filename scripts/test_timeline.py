"""Where a `make test` run's time went: reads the per-worker timelines the suite writes under
`make test` (tests/conftest.py, TAKIGI_TEST_TIMELINE: out/test-logs/timeline-<worker>.tsv)
and prints each worker's span, busy time and CPU, and the test files that took the most
wall time and CPU; `--plot FILE.png` draws the workers' tests against time (docs/testing.md).

    .venv/bin/python scripts/test_timeline.py [out/test-logs] [--top 15] [--plot timeline.png]
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path


def read_timelines(folder: Path) -> dict[str, list[tuple[float, float, float, float, str]]]:
    """{worker: [(start, wall, own CPU, children's CPU, node id)]} from timeline-*.tsv."""
    out = {}
    for f in sorted(folder.glob("timeline-*.tsv")):
        rows = []
        for n, line in enumerate(f.read_text().splitlines(), 1):
            parts = line.split("\t")
            if len(parts) != 5:
                raise SystemExit(f"{f}:{n}: expected 5 tab-separated fields, got {len(parts)}")
            rows.append((float(parts[0]), float(parts[1]), float(parts[2]), float(parts[3]), parts[4]))
        out[f.stem.removeprefix("timeline-")] = rows
    return out


def summarise(timelines, top: int = 15) -> str:
    starts = [r[0] for rows in timelines.values() for r in rows]
    ends = [r[0] + r[1] for rows in timelines.values() for r in rows]
    t0, t1 = min(starts), max(ends)
    lines = [f"span {t1 - t0:.0f} s from the first test's start to the last one's end"]
    for w, rows in timelines.items():
        busy = sum(r[1] for r in rows)
        own, kids = sum(r[2] for r in rows), sum(r[3] for r in rows)
        lines.append(f"  {w}: {len(rows)} tests, busy {busy:.0f} s, CPU {own:.0f} s own + {kids:.0f} s children")
    by_file = defaultdict(lambda: [0, 0.0, 0.0])
    for rows in timelines.values():
        for _, wall, own, kids, nodeid in rows:
            e = by_file[nodeid.split("::")[0]]
            e[0] += 1
            e[1] += wall
            e[2] += own + kids
    for label, idx in (("wall", 1), ("CPU", 2)):
        lines.append(f"test files by {label} (s): tests, wall, CPU")
        for name, (n, wall, cpu) in sorted(by_file.items(), key=lambda kv: -kv[1][idx])[:top]:
            lines.append(f"  {wall:8.1f} {cpu:8.1f}  {n:4d}  {name}")
    return "\n".join(lines)


def plot(timelines, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = min(r[0] for rows in timelines.values() for r in rows)
    fig, ax = plt.subplots(figsize=(12, 1 + 0.6 * len(timelines)))
    for y, (w, rows) in enumerate(timelines.items()):
        # colour: CPU per wall second (dark: the core was busy; light: the test waited)
        bars = [(r[0] - t0, r[1]) for r in rows]
        load = [min(1.0, (r[2] + r[3]) / r[1]) if r[1] > 0 else 0.0 for r in rows]
        ax.broken_barh(bars, (y - 0.4, 0.8), facecolors=[plt.cm.viridis(v) for v in load])
    ax.set_yticks(range(len(timelines)), list(timelines))
    ax.set_xlabel("seconds since the first test started")
    ax.set_title("make test: tests per worker, coloured by CPU per wall second (yellow busy, purple waiting)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", nargs="?", default="out/test-logs", type=Path)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--plot", type=Path)
    a = ap.parse_args(argv)
    timelines = read_timelines(a.folder)
    if not timelines:
        print(f"no timeline-*.tsv under {a.folder} (written by `make test`)", file=sys.stderr)
        return 1
    print(summarise(timelines, a.top))
    if a.plot:
        plot(timelines, a.plot)
        print(f"plot: {a.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
