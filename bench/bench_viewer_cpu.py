"""CPU time of this process's descendants (the headless browser: its GPU process runs
SwiftShader, the renderer runs three.js), sampled in a background thread, so a benchmark can
ask how many CPU-seconds the browser spent between two wall-clock instants.

Why: under SwiftShader every "GPU" cycle is a CPU cycle, and on a shared machine the wall
time of a frame grows with the other processes' load (the browser waits for a core) while
the CPU time it consumes does not, to first order (caches and hyper-threads still couple
them). bench_viewer.py reports both. Linux only: utime + stime of /proc/PID/stat (fields 14
and 15, in clock ticks, proc(5)), children found by their parent pid (field 4).
"""

from __future__ import annotations

import bisect
import os
import threading
import time

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def _stat(pid: int) -> tuple[int, float] | None:
    """(parent pid, utime + stime in seconds) of pid, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            s = f.read().decode("ascii", "replace")
    except OSError:
        return None
    rest = s[s.rindex(")") + 2:].split()       # the command name may hold spaces: cut after ')'
    return int(rest[1]), (int(rest[11]) + int(rest[12])) * TICK_S


def descendants(root: int) -> list[int]:
    """Pids of every live descendant of `root`."""
    children: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            st = _stat(int(name))
            if st:
                children.setdefault(st[0], []).append(int(name))
    out, todo = [], list(children.get(root, []))
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(children.get(pid, []))
    return out


def cpu_s(pids) -> float:
    """CPU seconds of the live pids among `pids`."""
    return sum(st[1] for st in map(_stat, pids) if st)


class CpuSampler:
    """Samples the CPU seconds of os.getpid()'s descendants (cpu_s(descendants(...))) every `period_s` (wall clock time.time())
    while in its `with` block; cpu_between(t0, t1) interpolates the CPU seconds spent in
    [t0, t1]. Processes that end inside the interval take their CPU with them (the browser
    lives through a whole benchmark, so this does not arise there)."""

    def __init__(self, period_s: float = 0.02, rescan_s: float = 1.0):
        self.period_s = period_s
        self.rescan_s = rescan_s
        self.t: list[float] = []
        self.c: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        root = os.getpid()
        pids, scanned = [], 0.0
        while not self._stop.is_set():
            if time.time() - scanned > self.rescan_s:      # the process tree, once a second
                pids, scanned = descendants(root), time.time()
            c = cpu_s(pids)
            self.t.append(time.time())
            self.c.append(c)
            self._stop.wait(self.period_s)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def cpu_at(self, t: float) -> float:
        i = bisect.bisect_left(self.t, t)
        if i <= 0:
            return self.c[0]
        if i >= len(self.t):
            return self.c[-1]
        t0, t1, c0, c1 = self.t[i - 1], self.t[i], self.c[i - 1], self.c[i]
        return c0 + (c1 - c0) * (t - t0) / max(t1 - t0, 1e-9)

    def cpu_between(self, t0: float, t1: float) -> float:
        return self.cpu_at(t1) - self.cpu_at(t0)
