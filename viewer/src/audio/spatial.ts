// Where each sound comes from (docs/music.md, "Spatial sound"): the hayashi seated across the
// ato-za behind the performer, each fire's crackle at its basket, the listener on the camera.
// One function of bundle.json, so the live viewer and the offline render (audio.html, handed
// the same bundle.json parts by takigi.music.render) place them identically.
//
// The bundle's frame (docs/conventions.md): metres, +Y up, the audience at +Z (front), west
// -X, the main stage's centre at x = z = 0. The ato-za spans x in +-(span/2 + floor margin)
// and z in [-span/2 - atoza_depth, -span/2]; the four hayashi sit along its middle line,
// from the audience's right (east, +x): nohkan, kotsuzumi, otsuzumi, taiko
// (culturesofjapan.com/noh-flute; JPARC, "Musicians"), at 0.6, 0.2, -0.2, -0.6 of the
// half-width; heights above the floor are those of a seated player's instrument: the fue at
// the mouth 0.9 m, the kotsuzumi on the right shoulder 1.0 m, the otsuzumi on the left hip
// 0.6 m, the taiko on its stand 0.45 m; the kakegoe from the two hand drummers' mouths
// (between them, 0.95 m). The chorus (jiutai) at the middle of the jiutai-za (east of the main
// stage: x in [span/2 + margin, + jiutai_width], z from the rear pillar line to the front edge,
// as takigi.scene.musicians lays its two rows of four) at a kneeling singer's mouth, 0.85 m.
//
// Each source is a PannerNode, panningModel 'HRTF' (Chromium's built-in HRTF set),
// distanceModel 'inverse', refDistance 3 m: gain 3 / d beyond 3 m, so a voice 17 m away (the
// ato-za from the Shiro-shoin) is 0.18 of itself at 3 m.
export type Vec3 = [number, number, number];
export interface Listener { position: Vec3; forward: Vec3; up: Vec3 }
export interface SoundStage { sources: Record<string, Vec3>; fires: { name: string; position: Vec3 }[] }

export const REF_DISTANCE_M = 3;
const SEATS: Record<string, [number, number]> = {     // x as a fraction of the half-width, height above the floor
  nohkan: [0.6, 0.9], kotsuzumi: [0.2, 1.0], otsuzumi: [-0.2, 0.6], taiko: [-0.6, 0.45], kakegoe: [0, 0.95],
};

/** A kneeling chorus singer's mouth above the floor (m). */
export const JIUTAI_MOUTH_M = 0.85;

const num = (v: unknown, d: number) => (typeof v === 'number' && Number.isFinite(v) ? v : d);

/** The sources' positions from bundle.json (`stage.dimensions` / `parameters`, `bonfires.fires`);
 *  missing stage numbers take takigi.scene.stage.StageParams' defaults. */
export function soundStage(json: any): SoundStage {
  const st = json?.stage ?? {}, dims = st.dimensions ?? {}, par = st.parameters ?? {};
  const span = num(dims.span_m ?? st.span_m, 5.91), fy = num(dims.floor_height_m ?? st.floor_height_m, 0.9);
  const depth = num(dims.atoza_depth_m ?? par.atoza_depth_m, 2.4), margin = num(par.floor_margin_m, 0.12);
  const jw = num(dims.jiutai_width_m ?? par.jiutai_width_m, 1.2);
  const hw = span / 2 + margin, z = -span / 2 - depth / 2;
  const sources: Record<string, Vec3> = {};
  for (const [k, [fx, h]] of Object.entries(SEATS)) sources[k] = [fx * hw, fy + h, z];
  sources.jiutai = [hw + jw / 2, fy + JIUTAI_MOUTH_M, 0.5 * (-span / 2 + hw)];
  const fires = (Array.isArray(json?.bonfires?.fires) ? json.bonfires.fires : []).map((f: any, i: number) => ({
    name: String(f.name ?? `fire${i}`), position: (f.flame_center_m ?? [0, 1.3, 0]).map(Number) as Vec3 }));
  return { sources, fires };
}

/** A camera's listener: its position, looking along -Z of its frame, +Y up. */
export function listenerOf(m: { elements: ArrayLike<number> }): Listener {
  const e = m.elements;       // a column-major world matrix (three.js Matrix4)
  return { position: [e[12], e[13], e[14]], forward: [-e[8], -e[9], -e[10]], up: [e[4], e[5], e[6]] };
}

/** The listener looking from `eye` at `target` (a camera preset). */
export function listenerLookAt(eye: Vec3, target: Vec3): Listener {
  const f = [target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]];
  const n = Math.hypot(f[0], f[1], f[2]) || 1;
  return { position: eye, forward: [f[0] / n, f[1] / n, f[2] / n], up: [0, 1, 0] };
}

export function makePanner(ctx: BaseAudioContext, p: Vec3): PannerNode {
  return new PannerNode(ctx, {
    panningModel: 'HRTF', distanceModel: 'inverse', refDistance: REF_DISTANCE_M, rolloffFactor: 1, maxDistance: 10000,
    positionX: p[0], positionY: p[1], positionZ: p[2],
  });
}

/** Put the context's listener at `l` (at once, offline; `smooth` s live, so a moving camera
 *  does not click). */
export function setListener(ctx: BaseAudioContext, l: Listener, smooth = 0): void {
  const L = ctx.listener, t = ctx.currentTime;
  const vals: [AudioParam, number][] = [
    [L.positionX, l.position[0]], [L.positionY, l.position[1]], [L.positionZ, l.position[2]],
    [L.forwardX, l.forward[0]], [L.forwardY, l.forward[1]], [L.forwardZ, l.forward[2]],
    [L.upX, l.up[0]], [L.upY, l.up[1]], [L.upZ, l.up[2]]];
  for (const [p, v] of vals) {
    if (smooth > 0) p.setTargetAtTime(v, t, smooth); else p.setValueAtTime(v, t);
  }
}

/** Resolves once Chromium's HRTF database for `ctx.sampleRate` is loaded, seen on the realtime
 *  context `ctx` (running): a probe tone through an HRTF panner, polled until it is not silent.
 *
 *  Why (docs/music.md, "The offline stall"): Chromium loads the database on its own thread
 *  (HRTFDatabaseLoader, one per sample rate per renderer process, shared by every context) and
 *  an OfflineAudioContext's panner that finds it not yet loaded waits for that thread while
 *  holding the loader's lock, which the load task needs too: if the loader thread has not begun
 *  its load when the offline render reaches the panner (a loaded machine), both wait forever. A
 *  realtime context's panner never waits (it outputs silence until the database is there), so
 *  loading it here first, and starting offline HRTF renders only after, avoids the race.
 *  `ctx` must stay alive while offline renders at its rate run (it holds the loader). */
export async function hrtfDatabaseReady(ctx: AudioContext, pollMs = 20): Promise<void> {
  const tone = new OscillatorNode(ctx, { frequency: 1000 });
  const an = new AnalyserNode(ctx, { fftSize: 2048 });
  const mute = new GainNode(ctx, { gain: 0 });            // pulled by the destination, heard by no one
  tone.connect(makePanner(ctx, [0, 0, -REF_DISTANCE_M])).connect(an).connect(mute).connect(ctx.destination);
  tone.start();
  const buf = new Float32Array(an.fftSize);
  try {
    for (;;) {
      an.getFloatTimeDomainData(buf);
      if (buf.some((x) => x !== 0)) return;
      await new Promise((r) => setTimeout(r, pollMs));
    }
  } finally {
    tone.stop(); tone.disconnect(); mute.disconnect();
  }
}

/** The HRTF panner's delay (frames at `sampleRate`): an impulse through a panner straight
 *  ahead of the listener, onset = its first sample above a tenth of its peak (the onset rule of
 *  tests/music/test_audio.py). Chromium's HRTFPanner convolves in FFT blocks, which delays
 *  its output; offline renders start that many frames late and drop them, and live playback
 *  schedules that much early, so a stroke is heard at its score time (docs/music.md). */
export async function hrtfLatencyFrames(sampleRate: number): Promise<number> {
  const n = 8192, ctx = new OfflineAudioContext({ numberOfChannels: 2, length: n, sampleRate });
  const imp = ctx.createBuffer(1, 128, sampleRate);
  imp.getChannelData(0)[0] = 1;
  const src = new AudioBufferSourceNode(ctx, { buffer: imp });
  src.connect(makePanner(ctx, [0, 0, -REF_DISTANCE_M])).connect(ctx.destination);
  src.start(0);
  const b = await ctx.startRendering();
  const l = b.getChannelData(0), r = b.getChannelData(1);
  let peak = 0;
  for (let i = 0; i < n; i++) peak = Math.max(peak, Math.abs(0.5 * (l[i] + r[i])));
  for (let i = 0; i < n; i++) if (Math.abs(0.5 * (l[i] + r[i])) > 0.1 * peak) return i;
  return 0;
}
