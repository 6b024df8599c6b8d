// The fire's crackle (docs/music.md, "Fire crackle"): one procedural voice per bonfire, its
// pops' rate and its hiss's level coupled to that fire's flicker s(t) (the bundle's
// lights/fire.json signal, flicker.ts: the same s the fire light and the flames use).
//
// The samples are a pure function of (seed, fire index, absolute sample index, sample rate,
// signal), computed in plain JS into AudioBuffers, so an offline render and the live
// viewer's chunks are the same numbers, chunks join without a seam, and nothing depends on a
// Web Audio node's state:
//   pops: time is cut into 5 ms slots; slot j holds a pop with probability
//     lambda(t_j) * 5 ms, lambda(t) = CRACKLE_RATE_HZ * s(t)^2 (a brighter, more turbulent
//     fire pops more: the coupling is the flicker's own), at a hashed offset inside the slot;
//     a pop is a damped sinusoid (1.2-4.5 kHz, decay 0.4-1.5 ms: the burst of a resin pocket,
//     a few cycles long) of amplitude 0.15 + 0.85 u^3 (many small pops, few loud ones);
//   hiss: hashed white noise through a two-pole band-pass (RBJ cookbook, 3 kHz, Q 0.5),
//     level CRACKLE_HISS * s(t) (run from 2048 samples before the chunk so its state is
//     settled: two chunks meet within float rounding).
// Where its energy lies (5th..95th percentile of the power spectrum, one fire alone, the
// default flicker), CRACKLE_SPECTRUM, is checked by tests/music/test_spatial.py.
import { flickerAt, type FlickerSignal } from '../flicker';

export const CRACKLE_RATE_HZ = 5;
export const CRACKLE_HISS = 0.02;
export const CRACKLE_SPECTRUM: [number, number] = [800, 9000];
const SLOT_S = 0.005;

/** The crackle's seed from the render's seed (so it differs from the hayashi's noise). */
export const crackleSeed = (seed: number): number => (seed * 131 + 17) >>> 0;
const WARM = 2048;

/** A 32-bit integer hash of (a, b, c) (lowbias32 by Chris Wellons, public domain) to [0, 1). */
export function hash01(a: number, b: number, c: number): number {
  let x = (a ^ Math.imul(b, 0x9e3779b1) ^ Math.imul(c, 0x85ebca6b)) >>> 0;
  x ^= x >>> 16; x = Math.imul(x, 0x7feb352d) >>> 0;
  x ^= x >>> 15; x = Math.imul(x, 0x846ca68b) >>> 0;
  x ^= x >>> 16;
  return (x >>> 0) / 4294967296;
}

/** The fire's flicker at time t (1 where the bundle gives no signal). */
function s(sig: FlickerSignal | null, t: number): number { return sig ? Math.max(0, flickerAt(sig, t)) : 1; }

/** Pops of fire `fire` whose onsets fall in [t0, t1) s: [{t, amp, f, tau}] (a test hook, too). */
export function pops(sig: FlickerSignal | null, fire: number, seed: number, t0: number, t1: number) {
  const out: { t: number; amp: number; f: number; tau: number }[] = [];
  for (let j = Math.floor(t0 / SLOT_S); j * SLOT_S < t1; j++) {
    if (j < 0) continue;
    const tj = j * SLOT_S, lam = CRACKLE_RATE_HZ * s(sig, tj) ** 2;
    if (hash01(seed, fire * 7 + 1, j) >= lam * SLOT_S) continue;
    const t = tj + hash01(seed, fire * 7 + 2, j) * SLOT_S;
    if (t < t0 || t >= t1) continue;
    out.push({ t, amp: 0.15 + 0.85 * hash01(seed, fire * 7 + 3, j) ** 3, f: 1200 + 3300 * hash01(seed, fire * 7 + 4, j),
      tau: 0.0004 + 0.0011 * hash01(seed, fire * 7 + 5, j) });
  }
  return out;
}

/** Samples [i0, i0 + n) (absolute sample index at `sr`; sample 0 is performance time 0) of
 *  fire `fire`'s crackle. */
export function crackleSamples(sig: FlickerSignal | null, fire: number, seed: number, sr: number, i0: number, n: number): Float32Array {
  const y = new Float32Array(n);
  // hiss: RBJ band-pass (constant 0 dB peak gain), 3 kHz, Q 0.5
  const w0 = 2 * Math.PI * 3000 / sr, al = Math.sin(w0) / (2 * 0.5), a0 = 1 + al;
  const b0 = al / a0, b2 = -al / a0, a1 = -2 * Math.cos(w0) / a0, a2 = (1 - al) / a0;
  let x1 = 0, x2 = 0, y1 = 0, y2 = 0;
  for (let i = i0 - WARM; i < i0 + n; i++) {
    const x = i < 0 ? 0 : 2 * hash01(seed, fire * 7 + 6, i) - 1;
    const v = b0 * x + b2 * x2 - a1 * y1 - a2 * y2;
    x2 = x1; x1 = x; y2 = y1; y1 = v;
    if (i >= i0) y[i - i0] = CRACKLE_HISS * s(sig, i / sr) * v;
  }
  // pops: those begun up to 12 ms before the chunk still ring into it
  for (const p of pops(sig, fire, seed, i0 / sr - 0.012, (i0 + n) / sr)) {
    const k0 = Math.ceil(p.t * sr), k1 = Math.min(i0 + n, k0 + Math.ceil(8 * p.tau * sr));
    for (let k = Math.max(k0, i0); k < k1; k++) {
      const d = k / sr - p.t;
      y[k - i0] += p.amp * Math.exp(-d / p.tau) * Math.sin(2 * Math.PI * p.f * d);
    }
  }
  return y;
}

/** An AudioBuffer of fire `fire`'s crackle from performance time t0 for `seconds`. */
export function crackleBuffer(ctx: BaseAudioContext, sig: FlickerSignal | null, fire: number, seed: number,
                              t0: number, seconds: number): AudioBuffer {
  const sr = ctx.sampleRate, i0 = Math.round(t0 * sr), n = Math.max(1, Math.round(seconds * sr));
  const buf = ctx.createBuffer(1, n, sr);
  buf.getChannelData(0).set(crackleSamples(sig, fire, seed, sr, i0, n));
  return buf;
}
