// Live playback in the viewer (docs/music.md, "Live playback"): the hayashi and the fires'
// crackle played on an AudioContext, on the performance clock (the viewer's t: the same clock
// as the motion, the flicker and the flames), HRTF-placed with the listener on the camera.
//
// - Start: browsers start an AudioContext only after a user gesture, so nothing sounds until
//   the visitor presses the "sound" button or clicks / presses a key on the page (?audio=0:
//   no audio at all; render mode never plays).
// - Clock: the audio clock is the context time being heard now (getOutputTimestamp: the
//   contextTime at the output's performanceTime, carried forward to the instant asked), mapped
//   to performance time by an anchor (ctx0, t0, rate) taken at a (re)sync: audioT = t0 + rate x
//   (heard - ctx0), rate the playback speed (performance seconds per second).
// - The sound leads: while it plays on a page with its own clock, each frame's t is the audio
//   clock at the frame's instant (lead(), called by main.ts's loop), never below the last
//   frame's t: the picture shows what is heard and waits for a starved audio thread, as a media
//   player's video follows its audio. Without sound, and on an exhibit screen (the server's
//   clock), the viewer's t runs on its own; each frame compares the audio clock with it and a
//   difference over RESYNC_S (a seek, the loop's wrap, a drifting or starved device) or a new
//   speed re-anchors: the scheduled sounds fade out in 10 ms and scheduling starts again from t
//   at the new rate. A pause silences the sound.
// - Scheduling: every TICK_MS the strokes and crackle chunks that begin in the next
//   LOOKAHEAD_S of audio time are scheduled at ctx0 + (t_e - t0) / rate - lag (lag: the HRTF
//   panner's delay, spatial.ts), independently of the frame rate (a slow frame does not starve
//   it). At a speed other than 1 the strokes keep their own sound (pitch, decay) and only their
//   times (and the held phrases' lengths) scale; the crackle's chunks play at `rate`.
// - Listener: each frame, the camera the frame was drawn from: the desktop camera, the XR
//   head (the XR camera: the eyes' centre) in a WebXR session, the exhibit screen's eye.
import type { App } from '../app';
import { noiseBuffer } from './rng';
import { INSTRUMENTS, MASTER_GAIN, makeOutputs, makeVoices, scheduleCrackle, scheduleEvents, type Outputs,
  type TimedEvent } from './schedule';
import { hrtfDatabaseReady, hrtfLatencyFrames, listenerOf, setListener, soundStage } from './spatial';
import { crackleSeed } from './crackle';
import { timedEvents, type Score } from './score';
import type { FlickerSignal } from '../flicker';
import type { Playback } from '../performance';
import defaultScore from './default_score.json';

export const LOOKAHEAD_S = 0.5;
export const TICK_MS = 50;
export const RESYNC_S = 0.02;
export const CHUNK_S = 0.5;
/** The heard clock's filter (heard()): an offset change up to STEP_S is read jitter, smoothed
 *  with time constant CLOCK_TAU_MS; a larger one is the device losing time and is taken at once. */
export const CLOCK_TAU_MS = 250;
export const STEP_S = 0.005;
/** A device report older than staleMs() (ms, between these: 1.5 reporting periods) means the
 *  device has stalled; AGE_READINGS recent reports estimate its period. The upper bound is what
 *  the picture may lead the sound by when a stall ends (the clock ran on that far past the
 *  last report): under one 60 Hz frame. A device reporting less often than that is held
 *  between its reports, behind the sound by at most its period less STALE_MAX_MS. */
export const STALE_MIN_MS = 10;
export const STALE_MAX_MS = 15;
export const AGE_READINGS = 64;
/** Clock readings (one per TICK_MS) taken before the first sync. */
export const WARM_READINGS = 20;
export const LIVE_SEED = 27;          // takigi.music.render.DEFAULT_SEED: the same noise as the offline render

interface Segment { gains: GainNode[]; voices: ReturnType<typeof makeVoices>; fires: AudioNode[]; until: number; chunk: number }
export interface ClockSample { t: number; audio: number; wallMs: number; state: string; resyncs: number; rate: number;
  heard?: number }

/** The score the live viewer plays: the bundle's score.json where bundle.json lists one (its
 *  `files`), else the default score. */
export async function loadScore(bundleUrl: string, json: any): Promise<TimedEvent[]> {
  let s: Score = defaultScore as unknown as Score;
  if (json?.files && 'score.json' in json.files) {
    const r = await fetch(new URL('score.json', new URL(bundleUrl, location.href)), { cache: 'no-store' });
    if (!r.ok) throw new Error(`bundle score.json: HTTP ${r.status}`);
    s = await r.json();
  }
  return timedEvents(s);
}

export class LiveAudio {
  ctx: AudioContext | null = null;
  resyncs = 0;
  /** The last frame's two clocks (performance time, the audio clock mapped to it). */
  last: ClockSample | null = null;
  private outs: Outputs | null = null;
  private noise: AudioBuffer | null = null;
  private lag = 0;
  private anchor = { ctx: 0, t: 0, rate: 1 };
  /** The viewer's playback state (main.ts's window.takigi.playback: paused, speed); without it
   *  the sound plays only at the speed tick() is told is 1. */
  playback: Playback | null = null;
  /** Test hook: the last strokes scheduled, {t: score time, at: the context time its voice
   *  starts at (schedule.ts's), seg: the anchor it was scheduled on (one more at every sync)}. */
  scheduled: { t: number; at: number; instrument: string; rate: number; seg: number }[] = [];
  private seg: Segment | null = null;
  private signals: (FlickerSignal | null)[] = [];
  private waiters: ((s: ClockSample) => void)[] = [];
  private timer = 0;
  private meter: AnalyserNode | null = null;
  private starting: Promise<void> | null = null;

  constructor(readonly app: App, readonly events: TimedEvent[], readonly seed = LIVE_SEED) {
    const b = app.bundle;
    this.signals = b.fireSites.map((s) => b.fire.fires[s.fireIndex]?.signal ?? null);
  }

  /** Start (or resume) the sound: call from a user gesture's handler. */
  start(): Promise<void> {
    if (this.ctx) return this.ctx.resume();
    const ctx = new AudioContext({ latencyHint: 'interactive' });
    this.ctx = ctx;
    const resumed = ctx.resume();                  // inside the gesture
    this.starting = (async () => {
      await resumed;
      // the HRTF database loaded on this (realtime) context before the delay is measured on an
      // OfflineAudioContext: an offline HRTF render begun while it loads can deadlock Chromium's
      // loader (spatial.ts hrtfDatabaseReady; docs/music.md, "The offline stall")
      await hrtfDatabaseReady(ctx);
      this.lag = (await hrtfLatencyFrames(ctx.sampleRate)) / ctx.sampleRate;
      const master = new GainNode(ctx, { gain: MASTER_GAIN });
      master.connect(ctx.destination);
      this.meter = new AnalyserNode(ctx, { fftSize: 2048 });
      master.connect(this.meter);
      const stage = soundStage(this.app.bundle.json);
      this.outs = makeOutputs(ctx, master, { stage, listener: listenerOf(this.app.camera.matrixWorld) },
        Math.min(stage.fires.length, this.signals.length), false);
      this.noise = noiseBuffer(ctx, 4, this.seed);
      this.timer = window.setInterval(() => this.pump(), TICK_MS);
    })();
    return this.starting;
  }

  /** Suspend the sound (the button's second press). */
  async stop(): Promise<void> { this.cut(); this.offEma = null; this.offN = 0; this.ages = []; if (this.ctx) await this.ctx.suspend(); }

  get running(): boolean { return !!this.ctx && this.ctx.state === 'running' && !!this.outs; }

  /** The context time being heard at performance.now() = `ms`, as the device reports it:
   *  getOutputTimestamp's (contextTime, performanceTime) carried forward to `ms`; `age`: ms
   *  since that report (NaN without getOutputTimestamp). */
  heardRaw(ms = performance.now()): { heard: number; ctx: number; age: number } {
    const c = this.ctx!;
    const ts = c.getOutputTimestamp?.();
    if (ts && (ts.contextTime ?? 0) > 0 && (ts.performanceTime ?? 0) > 0) {
      return { heard: ts.contextTime! + (ms - ts.performanceTime!) / 1000, ctx: ts.contextTime!, age: ms - ts.performanceTime! };
    }
    const h = c.currentTime - (c.outputLatency || c.baseLatency || 0) + (ms - performance.now()) / 1000;
    return { heard: h, ctx: h, age: NaN };
  }

  private offEma: number | null = null;
  private offN = 0;
  private offAt = 0;
  private ages: number[] = [];
  /** The context time being heard at `ms`. The offset of the device's reports (contextTime -
   *  performanceTime) holds to 0.1 ms between reports, blips by up to 3 ms on a loaded machine,
   *  and steps down by multiples of the device's 10 ms buffer when its thread misses its turn
   *  (the sound really is heard that much later; docs/music.md, "The clock"): a change over
   *  STEP_S is taken at once, a smaller one low-passed (CLOCK_TAU_MS), so a real rate
   *  difference passes. A report older than the device's reporting period (staleMs) means the
   *  device has stopped: the heard time is not carried past the report by more than that, so a
   *  stall holds the clock instead of running ahead of the sound. After a suspend the filter
   *  starts again (stop()). */
  heard(ms = performance.now()): number {
    const r = this.heardRaw(ms), off = r.heard - ms / 1000;
    if (this.offEma === null || !(Math.abs(off - this.offEma) <= STEP_S)) this.offEma = off;
    else this.offEma += (1 - Math.exp(-Math.max(0, ms - this.offAt) / CLOCK_TAU_MS)) * (off - this.offEma);
    this.offN++;
    this.offAt = Math.max(this.offAt, ms);
    const h = ms / 1000 + this.offEma;
    if (!Number.isFinite(r.age)) return h;
    this.ages.push(r.age);
    if (this.ages.length > AGE_READINGS) this.ages.shift();
    return Math.min(h, r.ctx + this.staleMs() / 1000);
  }

  /** How long after a report the device still plays without reporting again: 1.5 x its
   *  reporting period, estimated as four times the lower quartile of the ages of the reports
   *  read (reports read at random instants are aged evenly over one period; the lower quartile,
   *  not the median, so that late reports on a loaded machine do not stretch it),
   *  clamped to [STALE_MIN_MS, STALE_MAX_MS]. */
  staleMs(): number {
    if (this.ages.length < 8) return Infinity;
    const a = this.ages.slice().sort((x, y) => x - y);
    return Math.min(STALE_MAX_MS, Math.max(STALE_MIN_MS, 1.5 * 4 * Math.max(0, a[a.length >> 2])));
  }

  /** The audio clock in performance time at `ms` (NaN before the first sync). */
  audioTime(ms = performance.now()): number {
    return this.seg ? this.anchor.t + this.anchor.rate * (this.heard(ms) - this.anchor.ctx) : NaN;
  }

  /** The t of the last frame tick() compared (null before the first sync, after a pause or a
   *  cut), and whether the frame being drawn took its t from lead(). */
  private tickT: number | null = null;
  private led = false;
  /** The frame's performance time while the sound leads the clock (main.ts's loop, a page
   *  with its own clock): the audio clock at the frame's instant `frameMs`, never below the
   *  last frame's t `tPrev` (a starved audio thread: the picture waits for the sound). Null
   *  where the viewer's own clock must step this frame: no sound playing or not yet synced,
   *  paused, a new speed, a seek since the last frame (t moved off the last frame's), the
   *  loop's wrap at `duration`; the frame's tick() then re-anchors the sound to that t. */
  lead(tPrev: number, frameMs: number, duration: number): number | null {
    this.led = false;
    const rate = this.rateOf(false);
    if (!this.running || !this.seg || !(rate > 0) || rate !== this.anchor.rate || tPrev !== this.tickT) return null;
    const a = this.anchor.t + rate * (this.heard(frameMs) - this.anchor.ctx);
    if (!Number.isFinite(a) || (this.playback?.loop && duration > 0 && a >= duration)) return null;
    this.led = true;
    return Math.max(a, tPrev);
  }

  /** The clock's rate this frame: 1 where the caller says it runs at speed 1 (or follows an
   *  exhibit's clock), else the playback's speed, 0 when paused. */
  rateOf(playing: boolean): number {
    if (playing) return 1;
    const pb = this.playback;
    return pb && !pb.paused && Number.isFinite(pb.speed) && pb.speed > 0 ? pb.speed : 0;
  }

  /** Each frame, after it is drawn: the listener to the camera, the clocks compared. `t` is the
   *  frame's performance time, taken at performance.now() = `frameMs`; at rate r the
   *  performance clock now is t + r (performance.now() - frameMs) / 1000, the instant the audio
   *  clock is read at (a frame that took long to draw is not a clock difference). `playing`:
   *  the clock runs at speed 1 (main.ts); otherwise the rate is the playback's (rateOf). */
  tick(t: number, playing: boolean, frameMs = performance.now()): void {
    if (!this.running) return;
    const xr = this.app.renderer.xr;
    const cam = xr.enabled && xr.isPresenting ? xr.getCamera() : this.app.camera;
    setListener(this.ctx!, listenerOf(cam.matrixWorld), 0.02);
    const rate = this.rateOf(playing);
    if (!(rate > 0)) {                 // paused: silence; the frame's waiters still hear of it
      this.cut(); this.lastFrame = null; this.led = false;
      const s: ClockSample = { t, audio: NaN, wallMs: performance.now(), state: this.ctx!.state, resyncs: this.resyncs, rate: 0 };
      for (const w of this.waiters.splice(0)) w(s);
      return;
    }
    this.lastFrame = { t, ms: frameMs, rate };
    const perfNow = () => t + rate * (performance.now() - frameMs) / 1000;
    if (!this.seg && this.offN < WARM_READINGS) { this.heard(); this.led = false; return; }   // the filter first settles
    // a frame whose t the sound gave (lead) is on the audio clock by construction: a difference
    // there is the picture waiting for a starved audio thread, not a reason to re-anchor
    const led = this.led && !!this.seg && rate === this.anchor.rate;
    this.led = false;
    if (!this.seg || rate !== this.anchor.rate || (!led && !(Math.abs(this.audioTime() - perfNow()) <= RESYNC_S))) {
      this.sync(perfNow(), rate);
    }
    this.tickT = t;
    const wallMs = performance.now(), audio = this.audioTime();
    const s: ClockSample = { t: t + rate * (wallMs - frameMs) / 1000, audio, wallMs, state: this.ctx!.state,
      resyncs: this.resyncs, rate };
    this.last = s;
    for (const w of this.waiters.splice(0)) w(s);
  }

  private lastFrame: { t: number; ms: number; rate: number } | null = null;
  /** Both clocks now (performance time): the viewer's (the last frame's t carried forward at its
   *  rate) and the audio clock, and the context time heard now (`heard`); a test hook. */
  sample(): ClockSample | null {
    if (!this.lastFrame || !this.seg) return null;
    const wallMs = performance.now(), f = this.lastFrame;
    return { t: f.t + f.rate * (wallMs - f.ms) / 1000, audio: this.audioTime(), wallMs,
      state: this.ctx!.state, resyncs: this.resyncs, rate: f.rate, heard: this.heard() };
  }

  /** Test hook: the RMS of the last 2048 samples the context played (the master bus). */
  level(): number {
    if (!this.meter) return 0;
    const b = new Float32Array(this.meter.fftSize);
    this.meter.getFloatTimeDomainData(b);
    let e = 0;
    for (const x of b) e += x * x;
    return Math.sqrt(e / b.length);
  }

  /** Test hook: the clocks at the next frame. */
  nextFrame(): Promise<ClockSample> { return new Promise((res) => this.waiters.push(res)); }

  private sync(t: number, rate: number): void {
    if (this.seg) this.resyncs++;        // a re-anchoring while playing (not the first sync, nor one after a pause)
    this.cut();
    const ctx = this.ctx!;
    this.anchor = { ctx: this.heard(), t, rate };    // t: the performance clock at this instant
    // this segment's gains in front of the panners: a resync fades them out, whatever is scheduled
    const perInst: Record<string, GainNode> = {};
    for (const k of INSTRUMENTS) { perInst[k] = new GainNode(ctx); perInst[k].connect(this.outs!.inst[k]); }
    const fires = this.outs!.fires.map((p) => { const g = new GainNode(ctx); g.connect(p); return g; });
    const until = this.perfAt(ctx.currentTime + 0.01);
    this.nSeg++;
    this.seg = { gains: [...Object.values(perInst), ...fires], voices: makeVoices(ctx, perInst, this.noise!, this.seed, false),
      fires, until, chunk: Math.floor(until / CHUNK_S) };
    this.pump();
  }

  /** The anchors taken so far (the `seg` of the scheduled strokes). */
  private nSeg = 0;
  /** The performance time whose sound starts at context time c. */
  private perfAt(c: number): number { return this.anchor.t + this.anchor.rate * (c + this.lag - this.anchor.ctx); }

  private cut(): void {
    const seg = this.seg;
    this.tickT = null;
    if (!seg || !this.ctx) { this.seg = null; return; }
    const now = this.ctx.currentTime;
    for (const g of seg.gains) {
      g.gain.setValueAtTime(1, now);
      g.gain.linearRampToValueAtTime(0, now + 0.01);
      setTimeout(() => g.disconnect(), 100);
    }
    this.seg = null;
  }

  private pump(): void {
    const seg = this.seg, ctx = this.ctx;
    if (ctx && ctx.state === 'running' && this.outs) this.heard();      // the clock filter's readings, every tick
    if (!seg || !ctx || ctx.state !== 'running') return;
    const rate = this.anchor.rate, off = this.anchor.ctx - this.lag;
    const horizon = this.audioTime() + LOOKAHEAD_S * rate;        // LOOKAHEAD_S of audio time, in performance time
    if (horizon > seg.until) {
      const n = this.nSeg;
      scheduleEvents(seg.voices, this.events, seg.until, horizon, this.anchor.t, off, null, rate,
        (e, at) => this.scheduled.push({ t: e.t, at, instrument: e.instrument, rate, seg: n }));
      if (this.scheduled.length > 4096) this.scheduled.splice(0, this.scheduled.length - 4096);
      seg.until = horizon;
    }
    for (; seg.chunk * CHUNK_S < horizon; seg.chunk++) {
      const t0 = seg.chunk * CHUNK_S;
      let when = off + (t0 - this.anchor.t) / rate, offset = 0;      // offset: buffer seconds (performance time)
      const early = ctx.currentTime + 0.005;
      if (when < early) { offset = (early - when) * rate; when = early; }
      if (offset >= CHUNK_S) continue;
      seg.fires.forEach((dest, i) => scheduleCrackle(ctx, dest, this.signals[i], i, crackleSeed(this.seed), t0, CHUNK_S, when,
        offset, rate));
    }
  }
}

/** The sound button and the first-gesture start (main.ts calls this in interactive mode). */
export async function setupLiveAudio(app: App, q: URLSearchParams, api: Record<string, unknown>): Promise<LiveAudio | null> {
  if (q.get('audio') === '0') return null;
  // a screen of an exhibit wall shows the scene only: sound there only with ?audio=1 (one
  // screen, the one whose machine drives the speakers; its listener is that screen's eye)
  if (q.has('layout') && q.get('audio') !== '1') return null;
  const live = new LiveAudio(app, await loadScore(app.bundle.url, app.bundle.json));
  live.playback = (api.playback as Playback | undefined) ?? null;      // main.ts's: the speed and the pause
  const btn = document.createElement('button');
  btn.id = 'takigi-sound';
  btn.textContent = 'sound on';
  btn.title = 'the hayashi and the fires (browsers start sound only on a click)';
  btn.style.cssText = 'position:fixed;left:8px;bottom:8px;z-index:20;font:12px sans-serif;padding:4px 8px;opacity:0.8';
  document.body.appendChild(btn);
  let on = false;
  const toggle = async () => {
    on = !on;
    btn.textContent = on ? 'sound off' : 'sound on';
    if (on) await live.start(); else await live.stop();
  };
  btn.addEventListener('click', (e) => { e.stopPropagation(); void toggle(); });
  const first = (e: Event) => { if (e.target !== btn && !on && !live.ctx) void toggle(); };
  window.addEventListener('pointerdown', first, { once: true });
  window.addEventListener('keydown', first, { once: true });
  api.audio = {
    live, state: () => ({ ctx: live.ctx?.state ?? 'none', running: live.running, resyncs: live.resyncs, last: live.last,
      lag: live.ctx ? (live as unknown as { lag: number }).lag : null, sampleRate: live.ctx?.sampleRate ?? null }),
    nextFrame: () => live.nextFrame(),
    sample: () => live.sample(),
    level: () => live.level(),
    scheduled: () => live.scheduled.slice(),
  };
  return live;
}
