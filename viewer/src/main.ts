// Viewer entry: load the bundle named by ?bundle= (default: the one `takigi view` serves at
// bundle/), build the stage, run the loop or, with ?mode=render, wait to be driven by
// `takigi render` (docs/viewer.md, "URL parameters" and "window.takigi").
import * as THREE from 'three';
import GUI from 'lil-gui';
import { loadBundle, type Bundle } from './bundle';
import { App, TONE_MAPPINGS } from './app';
import { showError } from './errors';
import type { FireMode, StaticMode } from './lights';
import { advanceClock, type Playback } from './performance';
import { setupModes } from './modes';
import { checkClothOption, clothWanted, loadCloth } from './cloth/live';
import { setupLiveAudio } from './audio/live';

const q = new URLSearchParams(location.search);
const mode = q.get('mode') === 'render' ? 'render' : 'interactive';
const num = (k: string, d: number) => (q.has(k) ? Number(q.get(k)) : d);

interface TakigiApi {
  ready: Promise<void>;
  error?: string;
  app?: App;
  renderAt(t: number): string;
  renderIdsAt(t: number): string;
  setOption(key: string, value: unknown): void;
  timeFrames(n: number, t0?: number): { ms_per_frame: number; frames: number };
  frameMs(): number;
  /** Read-only test hooks: joint world positions / skinned vertex positions at time t (metres). */
  jointWorldPositions(names: string[], t: number): Record<string, number[]>;
  skinnedVertices(node: string, prim: number, indices: number[], t: number): number[][];
  /** The interactive clock's playback state (?paused= ?speed= ?loop=, the panel's Performance folder). */
  playback: Playback;
  /** Exhibit modes (modes.ts, docs/exhibit.md): renderScreenAt(name, t) with ?layout=, exhibit, xr, quality. */
  renderScreenAt?: (name: string, t: number) => string;
  exhibit?: unknown; xr?: unknown; quality?: unknown;
}

const w = window as unknown as { takigi: TakigiApi };
let resolveReady!: () => void, rejectReady!: (e: unknown) => void;
const ready = new Promise<void>((res, rej) => { resolveReady = res; rejectReady = rej; });
ready.catch(() => undefined);
let app: App | null = null;
let emaMs = 0;

function need(): App { if (!app) throw new Error(w.takigi.error ?? 'viewer not ready'); return app; }

w.takigi = {
  ready,
  renderAt(t: number) { const a = need(); a.setTime(t); a.render(); return a.renderer.domElement.toDataURL('image/png'); },
  renderIdsAt(t: number) { const a = need(); a.setTime(t); a.renderIds(); return a.renderer.domElement.toDataURL('image/png'); },
  setOption(key: string, value: unknown) {
    const a = need();
    switch (key) {
      case 'toneMapping': a.renderer.toneMapping = TONE_MAPPINGS[String(value)] ?? THREE.AgXToneMapping; a.scene.traverse((o) => { const m = (o as THREE.Mesh).material as THREE.Material; if (m) m.needsUpdate = true; }); break;
      case 'exposure': a.setExposureScale(Number(value)); break;
      case 'camera': a.setCamera(String(value)); break;
      case 'costume': a.setCostumeMode(value === 'physical' ? 'physical' : 'btf'); break;
      case 'fireMode': a.rig.state.fireMode = value as FireMode; break;
      case 'staticMode': a.rig.state.staticMode = value as StaticMode; break;
      case 'skyTime': a.rig.state.skyStart = Number(value); break;
      case 'skyRate': a.rig.state.skyRate = Number(value); break;
      case 'btfLevel': a.btfMaterial.uniforms.uBtfForceLevel.value = Number(value); break;
      case 'reflection': a.reflectionOn = Boolean(value); break;
      case 'musicians': if (a.musicians) { a.musicians.visible = Boolean(value); a.setTime(a.time); } break;
      case 'shadows': a.renderer.shadowMap.enabled = Boolean(value); a.scene.traverse((o) => { const m = (o as THREE.Mesh).material as THREE.Material; if (m) m.needsUpdate = true; }); break;
      default: throw new Error(`unknown option ${key}`);
    }
  },
  timeFrames(n: number, t0 = 0) {
    // Frame time: n frames at successive times, each finished by a 1-pixel readback so the
    // GPU work is inside the measurement (gl.finish alone may return early).
    const a = need();
    const gl = a.renderer.getContext();
    const px = new Uint8Array(4);
    a.setTime(t0); a.render(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);  // warm-up (compiles)
    const start = performance.now();
    for (let i = 0; i < n; i++) { a.setTime(t0 + (i + 1) / 60); a.render(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); }
    return { ms_per_frame: (performance.now() - start) / n, frames: n };
  },
  frameMs() { return emaMs; },
  jointWorldPositions(names: string[], t: number) { return need().jointWorldPositions(names, t); },
  skinnedVertices(node: string, prim: number, indices: number[], t: number) { return need().skinnedVertices(node, prim, indices, t); },
  playback: { paused: q.get('paused') === '1', speed: num('speed', 1), loop: q.get('loop') !== '0' },
};
const playback = w.takigi.playback;
if (!(Number.isFinite(playback.speed) && playback.speed >= 0)) playback.speed = 1;

/** A URL parameter that cannot apply to this bundle: the page's error, never a silent ignore
 *  (docs/viewer.md, "Options that cannot apply"; the CLI's twin is takigi.view.options). */
export class OptionError extends Error {
  constructor(param: string, reason: string) { super(`URL parameter ${param}: ${reason}`); this.name = 'OptionError'; }
}

function checkOptions(b: Bundle): void {
  const statics = [b.panorama ? 'panorama' : '', b.sky ? 'sky' : ''].filter(Boolean).join(' and ') || 'no static light';
  const st = q.get('static');
  if (st !== null) {
    if (st !== 'panorama' && st !== 'sky') throw new OptionError(`static=${st}`, 'use panorama or sky');
    if (st === 'panorama' && !b.panorama) throw new OptionError('static=panorama', `the bundle has no panorama light set (it has ${statics})`);
    if (st === 'sky' && !b.sky) throw new OptionError('static=sky', `the bundle has no sky series (it has ${statics})`);
  }
  for (const k of ['skytime', 'skyrate']) {
    if (!q.has(k)) continue;
    if (!b.sky) throw new OptionError(`${k}=${q.get(k)}`, `the bundle has no sky series to set (it has ${statics})`);
    if (st === 'panorama' || (st === null && b.panorama)) throw new OptionError(`${k}=${q.get(k)}`, 'the static light in force is the panorama set, which has no sky time; add static=sky');
    if (!Number.isFinite(Number(q.get(k)))) throw new OptionError(`${k}=${q.get(k)}`, 'must be a number');
  }
  const fire = q.get('fire');
  if (fire !== null) {
    if (!['near_field', 'paper_frames', 'off'].includes(fire)) throw new OptionError(`fire=${fire}`, 'use near_field, paper_frames or off');
    if (fire === 'paper_frames' && !b.fire.frames) throw new OptionError('fire=paper_frames', 'the bundle\'s fire light has no panorama frames');
  }
  const cam = q.get('camera');
  if (cam !== null && !b.cameras.some((c) => c.name === cam)) {
    throw new OptionError(`camera=${cam}`, `no such camera preset; presets: ${b.cameras.map((c) => c.name).join(', ')}`);
  }
  const tm = q.get('tonemap');
  if (tm !== null && !(tm in TONE_MAPPINGS)) throw new OptionError(`tonemap=${tm}`, `use one of ${Object.keys(TONE_MAPPINGS).join(', ')}`);
  if (q.get('motion') === 'off' && !b.performance) throw new OptionError('motion=off', 'the bundle has no performance to hold still');
  checkClothOption(q, b.json, (p, r) => new OptionError(p, r));
}

async function start(): Promise<void> {
  const bundleUrl = q.get('bundle') ?? 'bundle/';
  const container = document.getElementById('stage')!;
  const bundle = await loadBundle(bundleUrl);
  checkOptions(bundle);
  const cloth = clothWanted(q, bundle.json) ? await loadCloth(bundle.url, bundle.json) : null;
  const render = mode === 'render';
  app = new App(bundle, container, {
    width: q.has('w') ? num('w', 1280) : undefined, height: q.has('h') ? num('h', 720) : undefined,
    pixelRatio: render || q.has('w') ? 1 : undefined, preserveDrawingBuffer: render,
    toneMapping: q.get('tonemap') ?? 'agx', exposure: num('exposure', 1), camera: q.get('camera') ?? undefined,
    fireMode: (q.get('fire') as FireMode) ?? undefined, staticMode: (q.get('static') as StaticMode) ?? undefined,
    seed: q.has('seed') ? num('seed', 0) : undefined, skyTime: q.has('skytime') ? num('skytime', 0) : undefined, skyRate: q.has('skyrate') ? num('skyrate', 1) : undefined, shadows: q.get('shadows') !== '0', reflection: q.get('reflection') !== '0',
    motion: q.get('motion') !== 'off', cloth, clothMaxSteps: render ? undefined : 2,
  });
  w.takigi.app = app;
  const a = app;
  const modes = await setupModes(a, q, render, w.takigi as unknown as Record<string, unknown>);
  a.setTime(modes.clockTime() ?? num('t', 0));
  a.render();
  // a failed program or a lost context is an error the page shows, not a silent black costume
  const gl = a.renderer.getContext();
  if (gl.isContextLost()) throw new Error('the WebGL context was lost while compiling the shaders');
  if (a.shaderErrors.length) throw new Error(`a shader failed to compile (a bug in takigi; please report it):\n${a.shaderErrors[0]}`);
  resolveReady();
  if (render) return;
  // live sound on a user gesture, on this clock, the listener on the camera (audio/live.ts, docs/music.md)
  const live = await setupLiveAudio(a, q, w.takigi as unknown as Record<string, unknown>);

  if (q.get('gui') !== '0') buildGui(a);
  window.addEventListener('resize', () => { if (!q.has('w')) { a.setSize(container.clientWidth, container.clientHeight); modes.resized(); } });
  const ft = document.getElementById('frametime')!;
  const t0 = performance.now();
  let last = t0;
  // renderer.setAnimationLoop: the window's frames on the desktop, the headset's in a WebXR
  // session (xr.ts); the clock is the same either way (an exhibit page's: the server's)
  const loop = (_time: number, frame?: XRFrame) => {
    const now = performance.now();
    const dt = now - last; last = now;
    emaMs = emaMs ? 0.95 * emaMs + 0.05 * dt : dt;
    const shared = modes.clockTime();
    if (shared !== null) a.setTime(shared);
    else if (!playback.paused) {
      // while sound plays the picture follows the heard sound (audio/live.ts lead), else its own steps
      const dur = a.performance?.duration ?? 0;
      a.setTime(live?.lead(a.time, now, dur) ?? advanceClock(a.time, dt / 1000, playback, dur));
    }
    if (!modes.exhibit && !a.renderer.xr.isPresenting) a.controls.update();
    a.render();
    modes.afterRender(frame, dt, now);     // now: the frame's start (XR frame times include the clock step)
    live?.tick(a.time, shared !== null || (!playback.paused && playback.speed === 1), now);
    ft.textContent = `${emaMs.toFixed(1)} ms  ${(1000 / emaMs).toFixed(0)} fps  t=${a.time.toFixed(2)} s${a.tier !== 'high' ? `  ${a.tier}` : ''}`;
  };
  a.renderer.setAnimationLoop(loop);
}


function buildGui(a: App): void {
  const gui = new GUI({ title: 'takigi' });
  const p = {
    toneMapping: 'agx', exposure: a.renderer.toneMappingExposure / a.baseExposure, camera: a.bundle.defaultCamera,
    staticMode: a.rig.state.staticMode, fireMode: a.rig.state.fireMode, fireScale: 1, staticScale: 1,
    btfLevel: -1, shadows: a.renderer.shadowMap.enabled, reflection: a.reflectionOn, costume: 'btf',
  };
  const img = gui.addFolder('Image');
  img.add(p, 'toneMapping', { 'AgX': 'agx', 'Khronos Neutral': 'neutral', 'ACES': 'aces', 'none': 'none' }).onChange((v: string) => w.takigi.setOption('toneMapping', v));
  img.add(p, 'exposure', 0.05, 20, 0.01).name('exposure (x auto)').onChange((v: number) => w.takigi.setOption('exposure', v));
  img.add(p, 'camera', a.cameraPresets().map((c) => c.name)).onChange((v: string) => a.setCamera(v));
  const li = gui.addFolder('Light');
  const statics: string[] = [];
  if (a.bundle.panorama) statics.push('panorama');
  if (a.bundle.sky) statics.push('sky');
  li.add(p, 'staticMode', statics).name('static light').onChange((v: StaticMode) => (a.rig.state.staticMode = v));
  li.add(p, 'staticScale', 0, 4, 0.01).name('static x').onChange((v: number) => (a.rig.state.staticScale = v));
  li.add(p, 'fireMode', { 'near-field fires': 'near_field', "paper's 20 frames": 'paper_frames', 'off': 'off' }).name('bonfire light').onChange((v: FireMode) => (a.rig.state.fireMode = v));
  li.add(p, 'fireScale', 0, 4, 0.01).name('bonfire x').onChange((v: number) => (a.rig.state.fireScale = v));
  if (a.bundle.sky) {
    li.add(a.rig.state, 'skyStart', 0, a.rig.skyEnd, 1).name('sky time at t = 0 (s)');
    li.add(a.rig.state, 'skyRate', 0, 60, 0.1).name('sky s per clock s');
  }
  const sc = gui.addFolder('Scene');
  sc.add(p, 'shadows').name('PCSS shadows').onChange((v: boolean) => w.takigi.setOption('shadows', v));
  sc.add(p, 'reflection').name('floor reflection').onChange((v: boolean) => (a.reflectionOn = v));
  sc.add(p, 'btfLevel', -1, 10, 1).name('BTF level (-1 auto)').onChange((v: number) => w.takigi.setOption('btfLevel', v));
  sc.add(p, 'costume', { 'BTF (takigi)': 'btf', 'MeshPhysical (baseline)': 'physical' }).onChange((v: string) => a.setCostumeMode(v as 'btf' | 'physical'));
  // Performance: one clock for the motion, the flicker and the flames; scrubbing sets it
  const pf = gui.addFolder('Performance');
  const dur = a.performance?.duration ?? 0;
  const clock = { get time() { return a.time; }, set time(v: number) { a.setTime(v); } };
  pf.add(playback, 'paused').name('pause').listen();
  pf.add(clock, 'time', 0, Math.max(dur, 60), 0.01).name(dur ? `time (s, of ${dur.toFixed(1)})` : 'time (s)').listen();
  pf.add(playback, 'speed', 0, 4, 0.05).name('speed');
  pf.add(playback, 'loop').name(dur ? 'loop the performance' : 'loop');
  if (a.bundle.performance?.title) pf.add({ title: a.bundle.performance.title }, 'title').disable();
}

start().catch((e) => { const msg = showError(e); rejectReady(new Error(msg)); });
