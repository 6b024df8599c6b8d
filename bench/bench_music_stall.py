"""The offline HRTF render's stall and its fix, side by side (docs/music.md, "The offline stall").

    .venv/bin/python bench/bench_music_stall.py [ROUNDS] [--watchdog S]

Each round opens two fresh headless Chromiums on viewer/audio.html (a fresh renderer process
each: Chromium's HRTF database loader is per process) and runs the same raw Web Audio graph in
two orders, alternated so both see the same machine load:

- `racing` (the baseline: the page as it was): an OfflineAudioContext with an HRTF panner
  renders at once (as `hrtfLatencyFrames` did first), so the offline render thread may reach
  the panner before Chromium's loader thread has begun loading the database;
- `loaded-first` (the fix, spatial.ts `hrtfDatabaseReady`): a realtime AudioContext at the
  same rate loads the database first (its panner outputs silence until then and never waits),
  then the same offline renders.

Then a 4 s render with five HRTF panners follows in both, with a suspend every 0.1 s of render
time marking its progress. A run that has not finished after the watchdog (default 60 s; a run
that finishes takes 4-9 s of page time on the loaded 2-core machine) is a stall; the script
prints per run where it stopped (the last progress mark) and the stall count of each order.
Run it beside a loaded machine (e.g. three `python -c 'while 1: pass' &`) to see stalls."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from takigi.view.browser import run_job  # noqa: E402
from takigi.view.server import ViewerServer  # noqa: E402

PAGE_JS = r"""
(async () => {
  const MODE = %s, WD = %s, SR = 48000;
  const log = []; const T0 = performance.now();
  const mark = (what) => log.push([what, Math.round(performance.now() - T0)]);
  const run = async () => {
    if (MODE === 'loaded-first') {
      const rt = new AudioContext({sampleRate: SR}); window.__rt = rt;     // kept: it holds the loader
      const o = new OscillatorNode(rt, {frequency: 1000});
      const an = new AnalyserNode(rt, {fftSize: 2048});
      o.connect(new PannerNode(rt, {panningModel: 'HRTF', positionZ: -3})).connect(an)
        .connect(new GainNode(rt, {gain: 0})).connect(rt.destination);
      o.start(); await rt.resume(); mark('realtime ' + rt.state);
      const buf = new Float32Array(2048);
      for (;;) { an.getFloatTimeDomainData(buf); if (buf.some((v) => v !== 0)) break; await new Promise((r) => setTimeout(r, 20)); }
      mark('database loaded'); await rt.suspend(); o.stop();
    }
    const c = new OfflineAudioContext({numberOfChannels: 2, length: 8192, sampleRate: SR});
    const imp = c.createBuffer(1, 128, SR); imp.getChannelData(0)[0] = 1;
    const s = new AudioBufferSourceNode(c, {buffer: imp});
    s.connect(new PannerNode(c, {panningModel: 'HRTF', positionZ: -3})).connect(c.destination); s.start(0);
    mark('first offline render'); await c.startRendering(); mark('first offline done');
    const ctx = new OfflineAudioContext({numberOfChannels: 2, length: 4 * SR, sampleRate: SR});
    for (let k = 0; k < 5; k++) {
      const p = new PannerNode(ctx, {panningModel: 'HRTF', distanceModel: 'inverse', refDistance: 3,
        positionX: k - 2, positionY: 1.5, positionZ: -4});
      p.connect(ctx.destination);
      for (let i = 0; i < 16; i++) {
        const o = new OscillatorNode(ctx, {frequency: 200 + 50 * k}); const g = new GainNode(ctx, {gain: 0});
        const t = i * 0.25 + 0.01 * k; g.gain.setValueAtTime(0, t); g.gain.linearRampToValueAtTime(0.5, t + 0.001);
        g.gain.setTargetAtTime(0, t + 0.001, 0.05); o.connect(g).connect(p); o.start(t); o.stop(t + 0.3);
      }
    }
    for (let q = 1; q < 40; q++) ctx.suspend(q / 10).then(() => { mark('at ' + q / 10 + ' s'); ctx.resume(); });
    mark('4 s render'); await ctx.startRendering(); mark('4 s render done');
    return 'finished';
  };
  const wd = new Promise((r) => setTimeout(() => r('STALL'), WD * 1000));
  return {how: await Promise.race([run(), wd]), log};
})()
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rounds", type=int, nargs="?", default=8)
    ap.add_argument("--watchdog", type=float, default=60.0, help="page seconds without finishing that count as a stall")
    a = ap.parse_args()
    stalls = {"racing": 0, "loaded-first": 0}
    print(f"# Offline HRTF stall: racing vs loaded-first, {a.rounds} rounds (bench/bench_music_stall.py)\n")
    with tempfile.TemporaryDirectory() as d:
        b = Path(d) / "bundle"
        b.mkdir()
        (b / "bundle.json").write_text('{"format": "takigi-bundle"}')
        with ViewerServer(b) as srv:
            for i in range(a.rounds):
                for mode in stalls:
                    t0 = time.time()
                    out = run_job({"url": f"{srv.url}audio.html", "width": 64, "height": 64,
                                   "args": ["--autoplay-policy=no-user-gesture-required"],
                                   "wait": "window.takigiAudio.ready",
                                   "steps": [{"expr": PAGE_JS % (json.dumps(mode), a.watchdog)}]}, timeout_s=600)
                    r = out["results"][0]
                    stalls[mode] += r["how"] == "STALL"
                    last = r["log"][-1]
                    print(f"- round {i} {mode}: {r['how']} (last mark '{last[0]}' at {last[1] / 1000:.1f} s page time; "
                          f"{time.time() - t0:.0f} s wall; load {os.getloadavg()[0]:.1f})", flush=True)
    print("\nstalls: " + ", ".join(f"{k} {v} / {a.rounds}" for k, v in stalls.items()))


if __name__ == "__main__":
    main()
