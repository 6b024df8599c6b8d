// The offline audio page (viewer/audio.html, docs/music.md "Offline render"): `takigi render
// --audio` opens it in headless Chromium and calls window.takigiAudio.render(...), then reads
// the samples back in chunks of interleaved little-endian float32, base64.
import { scheduleScore, type Spatial, type TimedEvent } from './schedule';
import { hrtfLatencyFrames, listenerLookAt, soundStage, type Vec3 } from './spatial';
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

const api = {
  ready: Promise.resolve(),
  /** Render `events` offline; returns {frames, scheduled, lag}; the samples wait for chunk().
   *  Rejects after `timeoutS` s: under heavy CPU load Chromium's OfflineAudioContext with HRTF
   *  panners was seen to stall (startRendering never settling, the page idle), and
   *  takigi.music.render then retries in a fresh browser. */
  render(events: TimedEvent[], o: RenderOptions, timeoutS = 600) {
    let timer = 0;
    const stall = new Promise<never>((_, rej) => { timer = window.setTimeout(() => rej(new Error(
      `the offline audio render did not finish within ${timeoutS} s (an OfflineAudioContext stall)`)), timeoutS * 1000); });
    return Promise.race([api.renderNow(events, o), stall]).finally(() => clearTimeout(timer));
  },
  async renderNow(events: TimedEvent[], o: RenderOptions) {
    const frames = Math.round(o.duration * o.sampleRate);
    // HRTF panners delay their output by `lag` frames: render that much longer, drop the start
    const lag = o.spatial ? await hrtfLatencyFrames(o.sampleRate) : 0;
    const ctx = new OfflineAudioContext({ numberOfChannels: 2, length: frames + lag, sampleRate: o.sampleRate });
    const spatial: Spatial | null = o.spatial
      ? { stage: soundStage(o.spatial.bundle), listener: listenerLookAt(o.spatial.eye, o.spatial.target) } : null;
    const scheduled = scheduleScore(ctx, events, { start: o.start, duration: o.duration, seed: o.seed, only: o.only,
      spatial, flicker: signals(o.flicker) });
    const buf = await ctx.startRendering();
    const l = buf.getChannelData(0), r = buf.getChannelData(1);
    samples = new Float32Array(frames * 2);
    for (let i = 0; i < frames; i++) { samples[2 * i] = l[i + lag]; samples[2 * i + 1] = r[i + lag]; }
    return { frames, scheduled, lag };
  },
  /** Test hooks: the TS port of timed_events (score.ts), a fire's pop times (crackle.ts). */
  timedEvents(score: Score) { return timedEvents(score); },
  hrtfLatencyFrames(sampleRate: number) { return hrtfLatencyFrames(sampleRate); },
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
