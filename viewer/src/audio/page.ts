// The offline audio page (viewer/audio.html, docs/music.md "Offline render"): `takigi render
// --audio` opens it in headless Chromium and calls window.takigiAudio.render(...), then reads
// the samples back in chunks of interleaved little-endian float32, base64.
import { scheduleScore, type Spatial, type TimedEvent } from './schedule';
import { hrtfDatabaseReady, hrtfLatencyFrames, listenerLookAt, soundStage, type Vec3 } from './spatial';
import { timedEvents, type Score } from './score';
import { crackleSeed, pops } from './crackle';
import type { FlickerSignal } from '../flicker';

interface Flicker { sampleRateHz: number; loopS: number; signals: number[][] }
interface RenderOptions {
  start: number; duration: number; seed: number; sampleRate: number; only?: string[];
  /** HRTF placement: bundle.json (its stage and bonfires parts) and the listener's eye and target. */
  spatial?: { bundle: unknown; eye: Vec3; target: Vec3 } | null;
  /** The fires' flicker (lights/fire.json), for the crackle. */
  flicker?: Flicker | null;
}

const signals = (f: Flicker | null | undefined): FlickerSignal[] | null =>
  f ? f.signals.map((x) => ({ sampleRateHz: f.sampleRateHz, loopS: f.loopS, samples: Float64Array.from(x) })) : null;

let samples: Float32Array | null = null;

function b64(bytes: Uint8Array): string {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

/** The realtime contexts that loaded the HRTF database, by sample rate, kept for the page's
 *  life: each holds its rate's loader, so every offline render at that rate finds it loaded
 *  (spatial.ts hrtfDatabaseReady; docs/music.md, "The offline stall"). */
const loaders = new Map<number, Promise<AudioContext>>();

function databaseReady(sampleRate: number, progress: Progress): Promise<AudioContext> {
  let p = loaders.get(sampleRate);
  if (!p) {
    p = (async () => {
      const rt = new AudioContext({ sampleRate, latencyHint: 'playback' });
      progress.what = () => `loading the HRTF database at ${sampleRate} Hz (its realtime AudioContext is ${rt.state}; ` +
        'headless chromium starts one only with --autoplay-policy=no-user-gesture-required)';
      await rt.resume();
      await hrtfDatabaseReady(rt);
      await rt.suspend();             // loaded: the context only holds the loader now
      return rt;
    })();
    p.catch(() => loaders.delete(sampleRate));
    loaders.set(sampleRate, p);
  }
  return p;
}

/** What the render is doing and when it last moved on; the watchdog reads it. */
interface Progress { at: number; what: () => string }

/** Render-time spacing of the progress marks (OfflineAudioContext.suspend): a mark per second
 *  of audio, a few ms of main-thread work each. */
export const PROGRESS_S = 1;

const api = {
  ready: Promise.resolve(),
  /** Render `events` offline; returns {frames, scheduled, lag}; the samples wait for chunk().
   *  Rejects with "made no progress" when nothing moved on for `stallS` s: no step done (the
   *  HRTF database loaded, the delay measured) and no second of audio rendered (a suspend at
   *  every PROGRESS_S of render time marks each). takigi.music.render then retries in a fresh
   *  browser (docs/music.md, "The offline stall"). */
  render(events: TimedEvent[], o: RenderOptions, stallS = 120) {
    const progress: Progress = { at: performance.now(), what: () => 'starting' };
    let timer = 0;
    const stall = new Promise<never>((_, rej) => {
      timer = window.setInterval(() => {
        const idle = (performance.now() - progress.at) / 1000;
        if (idle > stallS) rej(new Error(`the offline audio render made no progress for ${idle.toFixed(0)} s ` +
          `(limit ${stallS} s) while ${progress.what()} (docs/music.md, "The offline stall")`));
      }, 1000);
    });
    return Promise.race([api.renderNow(events, o, progress), stall]).finally(() => clearInterval(timer));
  },
  async renderNow(events: TimedEvent[], o: RenderOptions, progress: Progress = { at: 0, what: () => '' }) {
    const step = (what: () => string) => { progress.at = performance.now(); progress.what = what; };
    const frames = Math.round(o.duration * o.sampleRate);
    if (o.spatial) {
      await databaseReady(o.sampleRate, progress);
      step(() => 'measuring the HRTF delay');
    }
    // HRTF panners delay their output by `lag` frames: render that much longer, drop the start
    const lag = o.spatial ? await hrtfLatencyFrames(o.sampleRate) : 0;
    const ctx = new OfflineAudioContext({ numberOfChannels: 2, length: frames + lag, sampleRate: o.sampleRate });
    step(() => `rendering (at ${ctx.currentTime.toFixed(3)} of ${((frames + lag) / o.sampleRate).toFixed(3)} s)`);
    const spatial: Spatial | null = o.spatial
      ? { stage: soundStage(o.spatial.bundle), listener: listenerLookAt(o.spatial.eye, o.spatial.target) } : null;
    const scheduled = scheduleScore(ctx, events, { start: o.start, duration: o.duration, seed: o.seed, only: o.only,
      spatial, flicker: signals(o.flicker) });
    // a progress mark every PROGRESS_S of audio: the render pauses there, the main thread marks and
    // resumes it (suspend points are render-quantum boundaries; the samples are the same)
    for (let t = PROGRESS_S; t < (frames + lag) / o.sampleRate; t += PROGRESS_S) {
      ctx.suspend(t).then(() => { step(progress.what); return ctx.resume(); });
    }
    const buf = await ctx.startRendering();
    step(() => 'reading the samples back');
    const l = buf.getChannelData(0), r = buf.getChannelData(1);
    samples = new Float32Array(frames * 2);
    for (let i = 0; i < frames; i++) { samples[2 * i] = l[i + lag]; samples[2 * i + 1] = r[i + lag]; }
    return { frames, scheduled, lag };
  },
  /** Test hooks: the TS port of timed_events (score.ts), a fire's pop times (crackle.ts). */
  timedEvents(score: Score) { return timedEvents(score); },
  async hrtfLatencyFrames(sampleRate: number) {
    await databaseReady(sampleRate, { at: 0, what: () => '' });
    return hrtfLatencyFrames(sampleRate);
  },
  pops(f: Flicker | null, fire: number, seed: number, t0: number, t1: number) {
    return pops(signals(f)?.[fire] ?? null, fire, crackleSeed(seed), t0, t1);
  },
  /** Frames [i0, i1) of the last render, interleaved stereo float32 LE, base64. */
  chunk(i0: number, i1: number): string {
    if (!samples) throw new Error('nothing rendered');
    const s = samples.subarray(2 * i0, 2 * i1);
    return b64(new Uint8Array(s.buffer, s.byteOffset, s.byteLength));
  },
};

(window as unknown as { takigiAudio: typeof api }).takigiAudio = api;
