// The hayashi's voices in plain Web Audio (docs/music.md, "Instruments"): each is a function
// that schedules one stroke / call / phrase at time t on any BaseAudioContext, so the same
// code renders live (AudioContext) and offline (OfflineAudioContext).
//
// Every stroke's envelope starts at exactly t (gain 0 at t, peak 1 ms later), so an onset
// detector finds it on the score's grid (tests/music/test_audio.py). Spectrum ranges (where
// 90% of each voice's energy lies, 5th to 95th percentile; SPECTRA below) are the ones docs/music.md states:
//   kotsuzumi pon: a membrane tone gliding 330 -> 250 Hz (the player's left hand changes the
//     cords' tension; the pon is the open, resonant stroke), decay ~0.35 s;
//   kotsuzumi ta: 650 -> 560 Hz and a 2-5 kHz noise slap, decay ~0.05 s (high and dry);
//   otsuzumi kan: a very dry, hard crack: noise band-passed at 2.8 kHz plus a 1.1 kHz tone,
//     decay ~0.03 s (the heads are dried over a fire before playing);
//   taiko ten / tsuku: stick on a tensioned head: a 1.5-6 kHz click and a 160 -> 140 Hz body;
//   nohkan: a breathy flute: partials 1, 2, 3 of a note in 700-1400 Hz with noise
//     band-passed at the note; the hishigi an overblown 2.9 -> 3.2 kHz shriek;
//   kakegoe: a voiced call, a 150 Hz sawtooth glottal source through three formant
//     band-passes (Peterson & Barney 1952 male vowel formants: i 270/2290/3010,
//     o 570/840/2410, a 730/1090/2440 Hz); "yo" = i -> o, "ho" = aspiration then o,
//     "iya" = i -> a.
//   jiutai: the chorus's unison chant (utai), JIUTAI_VOICES male voices, each a sawtooth
//     glottal source in the low register (fundamentals 98-196 Hz) with its own small detune and
//     vibrato, summed, then a 400 Hz low-pass (the fundamental and first harmonics) beside three
//     formant band-passes moving through a vowel per syllable (Peterson & Barney 1952 male
//     formants); yowagin ("soft" chant) moves among tones a fourth apart, tsuyogin ("strong")
//     stays in a narrow range with a wide vibrato (Tamba 1981, on the two modes of utai).
import { mulberry32 } from './rng';
import { Mixer, type Sum } from './mix';

/** An instrument's output: `mix` sums its strokes (bit-exactly offline, mix.ts). */
export interface Voice { ctx: BaseAudioContext; mix: Sum; noise: AudioBuffer; seed: number }

export const SPECTRA: Record<string, [number, number]> = {
  'kotsuzumi.pon': [150, 600], 'kotsuzumi.ta': [400, 6000], 'otsuzumi.kan': [800, 8000],
  'taiko.ten': [100, 8000], 'nohkan.phrase': [600, 5000], 'nohkan.hishigi': [2500, 4000], kakegoe: [100, 4000],
  'jiutai.yowagin': [90, 1200], 'jiutai.tsuyogin': [90, 1200],
};

function env(v: Voice, t: number, peak: number, decay: number, attack = 0.001): GainNode {
  const g = v.ctx.createGain();
  g.gain.setValueAtTime(0, t);
  g.gain.linearRampToValueAtTime(peak, t + attack);
  g.gain.setTargetAtTime(0, t + attack, decay / 3);          // ~ -26 dB after `decay` s
  v.mix.add(g);
  return g;
}

function tone(v: Voice, t: number, f0: number, f1: number, glide: number, dest: AudioNode, len: number,
              type: OscillatorType = 'sine'): void {
  const o = v.ctx.createOscillator();
  o.type = type;
  o.frequency.setValueAtTime(f0, t);
  o.frequency.exponentialRampToValueAtTime(f1, t + glide);
  o.connect(dest);
  o.start(t); o.stop(t + len);
}

function noise(v: Voice, t: number, offset: number, len: number, type: BiquadFilterType, f: number, q: number,
               dest: AudioNode): void {
  const s = v.ctx.createBufferSource();
  s.buffer = v.noise;
  const flt = v.ctx.createBiquadFilter();
  flt.type = type; flt.frequency.value = f; flt.Q.value = q;
  s.connect(flt); flt.connect(dest);
  s.start(t, offset % Math.max(0.001, v.noise.duration - len - 0.01)); s.stop(t + len);
}

/** A stroke's noise offset: a function of the seed and the time, so strokes differ but reruns agree. */
function offsetFor(v: Voice, t: number): number { return mulberry32((v.seed ^ Math.round(t * 48000)) >>> 0)() * 2; }

export function kotsuzumi(v: Voice, stroke: string, t: number, vel: number): void {
  const soft = stroke === 'pu' || stroke === 'chi' ? 0.45 : 1;
  if (stroke === 'pon' || stroke === 'pu') {
    const g = env(v, t, 0.7 * vel * soft, 0.35);
    tone(v, t, 330, 250, 0.15, g, 0.6);
    tone(v, t, 330 * 2.3, 250 * 2.3, 0.15, env(v, t, 0.12 * vel * soft, 0.12), 0.3);
    noise(v, t, offsetFor(v, t), 0.02, 'bandpass', 1500, 1.2, env(v, t, 0.25 * vel * soft, 0.01));
  } else {
    const g = env(v, t, 0.5 * vel * soft, 0.05);
    tone(v, t, 650, 560, 0.04, g, 0.15);
    noise(v, t, offsetFor(v, t), 0.05, 'bandpass', 3200, 0.8, env(v, t, 0.6 * vel * soft, 0.03));
  }
}

export function otsuzumi(v: Voice, stroke: string, t: number, vel: number): void {
  if (stroke === 'kan') {
    noise(v, t, offsetFor(v, t), 0.05, 'bandpass', 2800, 1.5, env(v, t, 1.6 * vel, 0.03));
    tone(v, t, 1150, 1050, 0.02, env(v, t, 0.35 * vel, 0.03), 0.08, 'triangle');
  } else {                                     // don: a lower, softer stroke
    noise(v, t, offsetFor(v, t), 0.06, 'bandpass', 1200, 1.2, env(v, t, 0.8 * vel, 0.04));
    tone(v, t, 420, 380, 0.03, env(v, t, 0.3 * vel, 0.06), 0.12);
  }
}

export function taiko(v: Voice, stroke: string, t: number, vel: number): void {
  const k = stroke === 'tsuku' ? 0.5 : 1;      // tsuku: the stick held on the head, muted
  noise(v, t, offsetFor(v, t), 0.015, 'highpass', 1500, 0.7, env(v, t, 0.8 * vel * k, 0.008));
  tone(v, t, 160, 140, 0.1, env(v, t, 0.6 * vel * k, stroke === 'tsuku' ? 0.06 : 0.15), 0.4);
}

// the nohkan's pitches of a phrase (Hz, roughly the ro..kan registers; the nohkan is not tuned
// to a common scale: culturesofjapan.com/noh-flute)
const NOHKAN_NOTES = [740, 830, 988, 1109, 1245, 1397];

export function nohkan(v: Voice, stroke: string, t: number, dur: number, vel: number): void {
  const ctx = v.ctx;
  if (stroke === 'hishigi') {
    const g = ctx.createGain();
    g.gain.setValueAtTime(0, t);
    g.gain.linearRampToValueAtTime(0.25 * vel, t + 0.06);
    g.gain.setValueAtTime(0.25 * vel, t + Math.max(0.07, dur - 0.1));
    g.gain.linearRampToValueAtTime(0, t + dur);
    v.mix.add(g);                                   // g sums two inputs: exact
    tone(v, t, 2900, 3200, Math.max(0.05, dur * 0.7), g, dur);
    noise(v, t, offsetFor(v, t), dur, 'bandpass', 3000, 4, g);
    return;
  }
  const r = mulberry32((v.seed * 7919 + Math.round(t * 1000)) >>> 0);
  const n = Math.max(1, Math.round(dur / 0.6));          // notes of ~0.6 s, sliding between
  const step = dur / n;
  const g = ctx.createGain();
  g.gain.setValueAtTime(0, t);
  g.gain.linearRampToValueAtTime(0.18 * vel, t + 0.12);
  g.gain.setValueAtTime(0.18 * vel, t + Math.max(0.13, dur - 0.2));
  g.gain.linearRampToValueAtTime(0, t + dur);
  v.mix.add(g);
  const sum = new Mixer(ctx, g);
  const partials = [1, 2, 3].map((h, i) => {
    const o = ctx.createOscillator();
    const pg = ctx.createGain(); pg.gain.value = [1, 0.35, 0.12][i];
    o.connect(pg); sum.add(pg);
    return { o, h };
  });
  const breath = ctx.createBiquadFilter();
  breath.type = 'bandpass'; breath.Q.value = 2;
  const bg = ctx.createGain(); bg.gain.value = 0.5;
  breath.connect(bg); sum.add(bg); sum.finish();
  const src = ctx.createBufferSource(); src.buffer = v.noise; src.connect(breath);
  for (let i = 0; i < n; i++) {
    const f = NOHKAN_NOTES[Math.floor(r() * NOHKAN_NOTES.length)];
    const ti = t + i * step;
    for (const p of partials) {
      if (i === 0) p.o.frequency.setValueAtTime(f * p.h, ti);
      else p.o.frequency.setTargetAtTime(f * p.h, ti, 0.03);   // the nohkan slides between notes
    }
    if (i === 0) breath.frequency.setValueAtTime(f, ti); else breath.frequency.setTargetAtTime(f, ti, 0.03);
  }
  for (const p of partials) { p.o.start(t); p.o.stop(t + dur); }
  src.start(t, offsetFor(v, t) % Math.max(0.001, v.noise.duration - dur - 0.01)); src.stop(t + dur);
}

const FORMANTS: Record<string, [number, number, number]> = {       // Peterson & Barney 1952, men
  i: [270, 2290, 3010], o: [570, 840, 2410], a: [730, 1090, 2440], u: [300, 870, 2240], e: [530, 1840, 2480],
};

export function kakegoe(v: Voice, call: string, t: number, vel: number): void {
  const ctx = v.ctx;
  const len = call === 'iya' ? 0.45 : 0.32;
  const [v0, v1] = call === 'iya' ? ['i', 'a'] : call === 'yo' ? ['i', 'o'] : ['o', 'o'];
  const g = ctx.createGain();
  g.gain.setValueAtTime(0, t);
  g.gain.linearRampToValueAtTime(0.5 * vel, t + 0.04);
  g.gain.setValueAtTime(0.5 * vel, t + len * 0.6);
  g.gain.linearRampToValueAtTime(0, t + len);
  v.mix.add(g);
  const sum = new Mixer(ctx, g);
  const src = ctx.createOscillator();
  src.type = 'sawtooth';
  src.frequency.setValueAtTime(call === 'iya' ? 170 : 150, t);
  src.frequency.linearRampToValueAtTime(call === 'iya' ? 210 : 120, t + len);    // the call's pitch contour
  FORMANTS[v0].forEach((f, k) => {
    const bp = ctx.createBiquadFilter();
    bp.type = 'bandpass'; bp.Q.value = 8;
    bp.frequency.setValueAtTime(f, t);
    bp.frequency.linearRampToValueAtTime(FORMANTS[v1][k], t + len * 0.5);
    const fg = ctx.createGain(); fg.gain.value = [1, 0.5, 0.25][k] * 3;
    src.connect(bp); bp.connect(fg); sum.add(fg);
  });
  sum.finish();
  src.start(t); src.stop(t + len);
  if (call === 'ho') {                       // the aspiration just before the vowel (never before time 0)
    const ta = Math.max(0, t - 0.05);
    noise(v, ta, offsetFor(v, t), 0.08, 'highpass', 1000, 0.5, env(v, ta, 0.15 * vel, 0.05, 0.01));
  }
}

/** Voices of the chorus (the jiutai: eight, two rows of four at the jiutai-za). */
export const JIUTAI_VOICES = 8;
// the chant's tones (Hz). Yowagin's main tones, ge / chu / jo, stand a fourth apart (4:3) and
// the voice moves among them and the tone below ge; tsuyogin holds a narrow band around chu
// with a wide vibrato (Tamba, ibid.). Absolute pitch is free in utai; these sit in a male
// chorus's low register (98-196 Hz, G2-G3).
const YOWAGIN = [98, 110, 146.8, 195.8];
const TSUYOGIN = [130.8, 138.6, 146.8];
const CHANT_VOWELS = ['a', 'o', 'u', 'i', 'e', 'o', 'a'];

/** One chorus phrase at t for dur s: the syllables (about 0.4 s each) each take a tone and a
 *  vowel from a generator seeded by (seed, t), so a phrase is the same on every render. */
export function jiutai(v: Voice, stroke: string, t: number, dur: number, vel: number): void {
  const ctx = v.ctx, strong = stroke === 'tsuyogin';
  const r = mulberry32((v.seed * 104729 + Math.round(t * 1000)) >>> 0);
  const len = Math.max(0.2, dur);
  const n = Math.max(1, Math.round(len / 0.4)), step = len / n;
  const tones = strong ? TSUYOGIN : YOWAGIN;
  const f0s: number[] = [], vowels: string[] = [];
  let k = Math.floor(r() * tones.length);
  for (let i = 0; i < n; i++) {               // a walk of at most one tone a syllable: the chant moves by steps
    k = Math.max(0, Math.min(tones.length - 1, k + Math.floor(r() * 3) - 1));
    f0s.push(tones[k]);
    vowels.push(CHANT_VOWELS[Math.floor(r() * CHANT_VOWELS.length)]);
  }
  const g = ctx.createGain();                   // the phrase's envelope: 80 ms swell, 150 ms release
  g.gain.setValueAtTime(0, t);
  g.gain.linearRampToValueAtTime(0.3 * vel, t + 0.08);
  g.gain.setValueAtTime(0.3 * vel, t + Math.max(0.09, len - 0.15));
  g.gain.linearRampToValueAtTime(0, t + len);
  v.mix.add(g);
  // the unison: JIUTAI_VOICES sawtooths, each detuned by up to +-12 cents and with its own vibrato
  const src = ctx.createGain();
  const voices = new Mixer(ctx, src);
  const oscs: OscillatorNode[] = [];
  for (let j = 0; j < JIUTAI_VOICES; j++) {
    const o = ctx.createOscillator();
    o.type = 'sawtooth';
    o.detune.value = (r() * 2 - 1) * 12;
    const lfo = ctx.createOscillator();
    lfo.frequency.value = (strong ? 5.5 : 4.8) + r() * 0.8;
    const depth = ctx.createGain(); depth.gain.value = strong ? 45 : 15;      // cents
    lfo.connect(depth); depth.connect(o.detune);
    const og = ctx.createGain(); og.gain.value = 1 / JIUTAI_VOICES;
    o.connect(og); voices.add(og);
    for (let i = 0; i < n; i++) {
      if (i === 0) o.frequency.setValueAtTime(f0s[0], t);
      else o.frequency.setTargetAtTime(f0s[i], t + i * step, 0.04);           // each voice glides to the next tone
    }
    oscs.push(o, lfo);
  }
  voices.finish();
  // the vocal tract: the low part (fundamental, first harmonics) and three formants, summed exactly
  const tract = new Mixer(ctx, g);
  const low = ctx.createBiquadFilter();
  low.type = 'lowpass'; low.frequency.value = 400; low.Q.value = 0.7;
  const lg = ctx.createGain(); lg.gain.value = 0.6;
  src.connect(low); low.connect(lg); tract.add(lg);
  for (let f = 0; f < 3; f++) {
    const bp = ctx.createBiquadFilter();
    bp.type = 'bandpass'; bp.Q.value = [6, 8, 10][f];
    for (let i = 0; i < n; i++) {
      const hz = FORMANTS[vowels[i]][f];
      if (i === 0) bp.frequency.setValueAtTime(hz, t); else bp.frequency.setTargetAtTime(hz, t + i * step, 0.03);
    }
    const fg = ctx.createGain(); fg.gain.value = [1, 0.5, 0.25][f] * 3;
    src.connect(bp); bp.connect(fg); tract.add(fg);
  }
  tract.finish();
  for (const o of oscs) { o.start(t); o.stop(t + len); }
}
