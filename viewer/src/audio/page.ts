// The offline audio page (viewer/audio.html, docs/music.md "Offline render"): `takigi render
// --audio` opens it in headless Chromium and calls window.takigiAudio.render(...), then reads
// the samples back in chunks of interleaved little-endian float32, base64.
import { scheduleScore, type TimedEvent } from './schedule';

interface RenderOptions { start: number; duration: number; seed: number; sampleRate: number; only?: string[] }

let samples: Float32Array | null = null;

function b64(bytes: Uint8Array): string {
  let s = '';
  for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
  return btoa(s);
}

const api = {
  ready: Promise.resolve(),
  /** Render `events` offline; returns {frames, scheduled}; the samples wait for chunk(). */
  async render(events: TimedEvent[], o: RenderOptions) {
    const frames = Math.round(o.duration * o.sampleRate);
    const ctx = new OfflineAudioContext({ numberOfChannels: 2, length: frames, sampleRate: o.sampleRate });
    const scheduled = scheduleScore(ctx, events, { start: o.start, duration: o.duration, seed: o.seed, only: o.only });
    const buf = await ctx.startRendering();
    const l = buf.getChannelData(0), r = buf.getChannelData(1);
    samples = new Float32Array(frames * 2);
    for (let i = 0; i < frames; i++) { samples[2 * i] = l[i]; samples[2 * i + 1] = r[i]; }
    return { frames, scheduled };
  },
  /** Frames [i0, i1) of the last render, interleaved stereo float32 LE, base64. */
  chunk(i0: number, i1: number): string {
    if (!samples) throw new Error('nothing rendered');
    const s = samples.subarray(2 * i0, 2 * i1);
    return b64(new Uint8Array(s.buffer, s.byteOffset, s.byteLength));
  },
};

(window as unknown as { takigiAudio: typeof api }).takigiAudio = api;
