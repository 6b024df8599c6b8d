// Schedule a timed score (takigi.music.score.timed_events: {instrument, stroke, t, dur,
// velocity}) and the fires' crackle on a BaseAudioContext (docs/music.md). `start` is the
// score time that maps to the context's time 0 (offline) or to `ctxOffset` (live).
//
// Placement: with `spatial` (the default of `takigi render --audio`), an HRTF PannerNode per
// instrument at its seat on the ato-za and one per fire at its basket, the listener on the
// camera (spatial.ts); without it, the stereo stand-in: a StereoPanner per instrument by its
// seat seen from the audience (from the audience's right: the chorus at the jiutai-za, then
// fue, kotsuzumi, otsuzumi, taiko).
import { noiseBuffer } from './rng';
import { Mixer, DirectSum, type Sum } from './mix';
import { jiutai, kakegoe, kotsuzumi, nohkan, otsuzumi, taiko, type Voice } from './instruments';
import { makePanner, setListener, type Listener, type SoundStage } from './spatial';
import { crackleBuffer, crackleSeed } from './crackle';
import type { FlickerSignal } from '../flicker';

export interface TimedEvent { instrument: string; stroke: string; t: number; dur: number; velocity: number }
export interface Spatial { stage: SoundStage; listener: Listener }
export interface ScheduleOptions {
  start: number; duration: number; seed: number; only?: string[] | null; ctxOffset?: number;
  /** HRTF placement (null: the stereo stand-in). */
  spatial?: Spatial | null;
  /** Each fire's flicker signal, in `spatial.stage.fires` order (crackle: none where absent). */
  flicker?: (FlickerSignal | null)[] | null;
}

export const PAN: Record<string, number> = { nohkan: 0.45, kotsuzumi: 0.15, otsuzumi: -0.15, taiko: -0.45, kakegoe: 0,
  jiutai: 0.75 };       // the jiutai-za, on the audience's right of the main stage
export const INSTRUMENTS = Object.keys(PAN);
export const MASTER_GAIN = 0.5;
/** The crackle's level into its panner (its pops peak at 1 before this). */
export const CRACKLE_GAIN = 0.35;

/** The graph's fixed part: one output node per instrument and per fire, summed into `dest`. */
export interface Outputs { inst: Record<string, AudioNode>; fires: AudioNode[]; finish(): void }

export function makeOutputs(ctx: BaseAudioContext, dest: AudioNode, spatial: Spatial | null | undefined, nFires: number,
                            exact: boolean): Outputs {
  const bus: Sum & { finish?: () => void } = exact ? new Mixer(ctx, dest) : new DirectSum(dest);
  const inst: Record<string, AudioNode> = {};
  for (const [k, pan] of Object.entries(PAN)) {
    const p: AudioNode = spatial ? makePanner(ctx, spatial.stage.sources[k]) : new StereoPannerNode(ctx, { pan });
    bus.add(p);
    inst[k] = p;
  }
  const fires: AudioNode[] = [];
  for (let i = 0; i < nFires; i++) {
    const pos = spatial?.stage.fires[i]?.position ?? [0, 1, 0];
    const p: AudioNode = spatial ? makePanner(ctx, pos) : new StereoPannerNode(ctx, { pan: Math.max(-1, Math.min(1, pos[0] / 6)) });
    bus.add(p);
    fires.push(p);
  }
  if (spatial) setListener(ctx, spatial.listener);
  return { inst, fires, finish: () => bus.finish?.() };
}

/** Voices whose strokes go into `outs` (bit-exact Mixers offline, direct connections live). */
export function makeVoices(ctx: BaseAudioContext, outs: Record<string, AudioNode>, noise: AudioBuffer, seed: number,
                           exact: boolean): Record<string, Voice & { mix: Sum & { finish?: () => void } }> {
  const v: Record<string, Voice & { mix: Sum & { finish?: () => void } }> = {};
  for (const inst of INSTRUMENTS) {
    v[inst] = { ctx, mix: exact ? new Mixer(ctx, outs[inst]) : new DirectSum(outs[inst]), noise, seed: (seed * 31 + inst.length) >>> 0 };
  }
  return v;
}

/** Schedule the events with score time in [t0, t1) at context time (e.t - start) / rate + off;
 *  returns how many. `rate`: performance seconds per context second (live playback at a speed
 *  other than 1): the strokes' times and the held phrases' lengths scale, each stroke keeps its
 *  own sound (its pitch and decay). An event begun before t0 (a held nohkan phrase, a stroke's
 *  ring) is not rendered. `started`: told each event and the context time its voice starts at. */
export function scheduleEvents(voices: Record<string, Voice>, events: TimedEvent[], t0: number, t1: number, start: number,
                               off: number, only?: string[] | null, rate = 1,
                               started?: (e: TimedEvent, at: number) => void): number {
  let n = 0;
  for (const e of events) {
    if (only && !only.includes(e.instrument)) continue;
    if (e.t < t0 || e.t >= t1) continue;
    const v = voices[e.instrument], t = (e.t - start) / rate + off, dur = e.dur / rate;
    switch (e.instrument) {
      case 'kotsuzumi': kotsuzumi(v, e.stroke, t, e.velocity); break;
      case 'otsuzumi': otsuzumi(v, e.stroke, t, e.velocity); break;
      case 'taiko': taiko(v, e.stroke, t, e.velocity); break;
      case 'nohkan': nohkan(v, e.stroke, t, dur, e.velocity); break;
      case 'kakegoe': kakegoe(v, e.stroke, t, e.velocity); break;
      case 'jiutai': jiutai(v, e.stroke, t, dur, e.velocity); break;
      default: throw new Error(`unknown instrument ${e.instrument}`);
    }
    started?.(e, t);
    n++;
  }
  return n;
}

/** Fire i's crackle for performance time [t0, t0 + seconds) into `dest`, starting at context
 *  time `when` (an AudioBufferSource of crackle.ts's samples, through a CRACKLE_GAIN), `offset`
 *  s into it; played at `rate` (live playback at a speed other than 1: the fire's time runs
 *  `rate` times as fast, so its pops come `rate` times as often and sound `rate` times higher). */
export function scheduleCrackle(ctx: BaseAudioContext, dest: AudioNode, sig: FlickerSignal | null, fire: number,
                                seed: number, t0: number, seconds: number, when: number, offset = 0,
                                rate = 1): AudioBufferSourceNode {
  const src = new AudioBufferSourceNode(ctx, { buffer: crackleBuffer(ctx, sig, fire, seed, t0, seconds), playbackRate: rate });
  const g = new GainNode(ctx, { gain: CRACKLE_GAIN });
  src.connect(g); g.connect(dest);
  src.start(when, offset);
  return src;
}

/** The whole offline render's graph: returns the number of events scheduled. */
export function scheduleScore(ctx: BaseAudioContext, events: TimedEvent[], o: ScheduleOptions): number {
  const master = new GainNode(ctx, { gain: MASTER_GAIN });
  master.connect(ctx.destination);
  // the crackle: one voice per fire with a flicker signal (at its basket with `spatial`, else centred)
  const withCrackle = !!o.flicker && (!o.only || o.only.includes('crackle'));
  const nFires = withCrackle ? o.flicker!.length : 0;
  const outs = makeOutputs(ctx, master, o.spatial, nFires, true);
  const voices = makeVoices(ctx, outs.inst, noiseBuffer(ctx, 4, o.seed), o.seed, true);
  const off = o.ctxOffset ?? 0;
  const n = scheduleEvents(voices, events, o.start, o.start + o.duration, o.start, off, o.only?.filter((x) => x !== 'crackle'));
  for (const v of Object.values(voices)) v.mix.finish?.();
  for (let i = 0; i < nFires; i++) {
    if (o.flicker![i] === undefined) continue;
    scheduleCrackle(ctx, outs.fires[i], o.flicker![i], i, crackleSeed(o.seed), o.start, o.duration, off);
  }
  outs.finish();
  return n;
}
