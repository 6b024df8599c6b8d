// Seeded noise for the hayashi synthesis (docs/music.md, "Determinism"): every random value
// the audio graph uses comes from mulberry32 (Tommy Ettinger's 32-bit mixer, public domain),
// so a render depends only on (score, start, duration, seed, sample rate).

/** mulberry32: a uniform [0, 1) generator of 32-bit state `seed`. */
export function mulberry32(seed: number): () => number {
  let a = seed >>> 0;
  return () => {
    a = (a + 0x6d2b79f5) >>> 0;
    let t = a;
    t = Math.imul(t ^ (t >>> 15), t | 1);
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61);
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296;
  };
}

/** A mono buffer of `seconds` of white noise in [-1, 1) from `seed`. */
export function noiseBuffer(ctx: BaseAudioContext, seconds: number, seed: number): AudioBuffer {
  const n = Math.max(1, Math.round(seconds * ctx.sampleRate));
  const buf = ctx.createBuffer(1, n, ctx.sampleRate);
  const d = buf.getChannelData(0);
  const r = mulberry32(seed);
  for (let i = 0; i < n; i++) d[i] = 2 * r() - 1;
  return buf;
}
