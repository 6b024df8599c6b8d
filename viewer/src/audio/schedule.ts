// Schedule a timed score (takigi.music.score.timed_events: {instrument, stroke, t, dur,
// velocity}) on a BaseAudioContext (docs/music.md). `start` is the score time that maps to
// the context's time 0 (offline) or to `ctxOffset` (live). Each instrument has a stereo
// position from its seat at the ato-za, seen from the audience: from the audience's right,
// fue, kotsuzumi, otsuzumi, taiko (culturesofjapan.com/noh-flute) - a StereoPanner stand-in
// until the HRTF panners of issue 27's step 3.
import { noiseBuffer } from './rng';
import { Mixer } from './mix';
import { kakegoe, kotsuzumi, nohkan, otsuzumi, taiko, type Voice } from './instruments';

export interface TimedEvent { instrument: string; stroke: string; t: number; dur: number; velocity: number }
export interface ScheduleOptions { start: number; duration: number; seed: number; only?: string[]; ctxOffset?: number }

export const PAN: Record<string, number> = { nohkan: 0.45, kotsuzumi: 0.15, otsuzumi: -0.15, taiko: -0.45, kakegoe: 0 };
export const MASTER_GAIN = 0.5;

export function scheduleScore(ctx: BaseAudioContext, events: TimedEvent[], o: ScheduleOptions): number {
  const master = ctx.createGain();
  master.gain.value = MASTER_GAIN;
  master.connect(ctx.destination);
  const noise = noiseBuffer(ctx, 4, o.seed);
  const voices: Record<string, Voice> = {};
  const bus = new Mixer(ctx, master);          // bit-exact sums everywhere (mix.ts)
  for (const [inst, pan] of Object.entries(PAN)) {
    const p = ctx.createStereoPanner();
    p.pan.value = pan;
    bus.add(p);
    voices[inst] = { ctx, mix: new Mixer(ctx, p), noise, seed: (o.seed * 31 + inst.length) >>> 0 };
  }
  bus.finish();
  const off = o.ctxOffset ?? 0;
  let n = 0;
  for (const e of events) {
    if (o.only && !o.only.includes(e.instrument)) continue;
    const t = e.t - o.start + off;
    // events that begin in [start, start + duration); one begun before the window (a nohkan
    // phrase, a stroke's ring) is not rendered into it (docs/music.md, "Not done")
    if (e.t < o.start || e.t >= o.start + o.duration) continue;
    const v = voices[e.instrument];
    switch (e.instrument) {
      case 'kotsuzumi': kotsuzumi(v, e.stroke, t, e.velocity); break;
      case 'otsuzumi': otsuzumi(v, e.stroke, t, e.velocity); break;
      case 'taiko': taiko(v, e.stroke, t, e.velocity); break;
      case 'nohkan': nohkan(v, e.stroke, t, e.dur, e.velocity); break;
      case 'kakegoe': kakegoe(v, e.stroke, t, e.velocity); break;
      default: throw new Error(`unknown instrument ${e.instrument}`);
    }
    n++;
  }
  for (const v of Object.values(voices)) v.mix.finish();
  return n;
}
