// The maiginu as live cloth in the viewer (docs/cloth.md, "Where it runs"; bundle file:
// docs/formats/cloth.md, "Live cloth in the bundle"). Each frame: the pins' targets and the
// capsules from the posed skeleton (R_j (x - B_j) + p_j, with R_j, p_j the bone's pose in the
// performer frame), ClothSolver.step at the fixed dt of the bundle's clock, and the drawn mesh
// (the simulation mesh itself, TEXCOORD_0 = fabric_uv_m / layout) updated with normals and weft
// tangents of the deformed triangles (takigi.cloth.frames' rule: area-weighted face normals and
// dP/du, Gram-Schmidt, w = handedness).
//
// Determinism: the state at time T is the last checkpoint (baked by Python) at or before T,
// stepped to the first step at or after T; every input of a step (the pose at its time, the
// checkpoint's bits) is a pure function of the step index, so the same T gives the same bits
// whatever was computed before. In the interactive loop (maxSteps set) the step runs in a Web
// Worker (cloth/worker.ts; docs/cloth.md, "The step in a worker"): the main thread sends it the
// clock's step, draws the last step it finished, and poses the figure at that step's time
// (poseTime), so the pins stay on their bones; without a worker (none in this browser, a
// bundle without tracks, ?clothworker=0) a frame takes at most maxSteps steps here. Either way
// a cloth that falls behind skips ahead (and is exact again from the next checkpoint on).
import * as THREE from 'three';
import { BundleError } from '../errors';
import { fetchBytes, fetchJson, req } from '../fetching';
import { ClothSolver, type ClothModel, type ClothSettings } from './solver';
import { normalsAndTangents } from './frames';
import { checkpointFor, stepOf, timeOf, type ClothClock } from './schedule';
import type { ClothWorkerFrame, ClothWorkerInit } from './worker';
import type { Performance } from '../performance';

export { normalsAndTangents };

/** Steps the worker may fall behind the clock before it skips ahead (0.1 s at 60 Hz). */
const WORKER_MAX_LAG = 6;

type Arr = Float64Array | Float32Array | Int32Array | Uint8Array;

export interface ClothData {
  header: any;
  arrays: Record<string, Arr>;
  checkpoints: Float64Array;
  steps: number[];
  /** The reference's pins' targets and capsules per step from tracksFirst (null: none in the bundle). */
  tracks: Float64Array | null;
  tracksFirst: number;
}

const CTOR: Record<string, { new (b: ArrayBuffer, o: number, n: number): Arr; BYTES_PER_ELEMENT: number }> = {
  float64: Float64Array, float32: Float32Array, int32: Int32Array, uint8: Uint8Array,
};

function inside(rel: unknown, part: string): string {
  if (typeof rel !== 'string' || !rel || rel.startsWith('/') || /^[a-z]+:/i.test(rel) || rel.split('/').includes('..'))
    throw new BundleError(part, `path ${JSON.stringify(rel)} must be relative and inside the bundle`);
  return rel;
}

/** Load bundle.json `cloth` (its header and binary files, size and CRC checked). */
export async function loadCloth(base: string, json: any): Promise<ClothData> {
  const files = json.files ?? {};
  const entry = req(json, 'cloth', 'bundle.json', 'object');
  const hp = inside(entry.path, 'bundle.json: cloth.path');
  const header = await fetchJson(base + hp, hp, files[hp]);
  if (header.format !== 'takigi-cloth-live' || header.version !== 1)
    throw new BundleError(hp, `format ${JSON.stringify(header.format)} version ${header.version}; this viewer reads takigi-cloth-live version 1: rebuild the bundle`);
  const bp = inside(header.binary, `${hp}: binary`);
  const cp = inside(header.checkpoints?.path, `${hp}: checkpoints.path`);
  const tp = header.tracks ? inside(header.tracks.path, `${hp}: tracks.path`) : null;
  const [bin, ck, tr] = await Promise.all([fetchBytes(base + bp, bp, files[bp]), fetchBytes(base + cp, cp, files[cp]),
    tp ? fetchBytes(base + tp, tp, files[tp]) : Promise.resolve(null)]);
  if (tr && tr.byteLength !== header.tracks.steps * header.tracks.values_each * 8)
    throw new BundleError(tp!, `has ${tr.byteLength} bytes; ${header.tracks.steps} steps of ${header.tracks.values_each} values need ${header.tracks.steps * header.tracks.values_each * 8}`);
  const arrays: Record<string, Arr> = {};
  for (const [name, a] of Object.entries<any>(req(header, 'arrays', hp, 'object'))) {
    const C = CTOR[a.dtype];
    if (!C) throw new BundleError(hp, `array "${name}" has dtype ${JSON.stringify(a.dtype)}; expected float64, float32, int32 or uint8`);
    if (a.offset % C.BYTES_PER_ELEMENT || a.offset + a.length * C.BYTES_PER_ELEMENT > bin.byteLength)
      throw new BundleError(bp, `array "${name}" (offset ${a.offset}, ${a.length} values) does not fit the file's ${bin.byteLength} bytes`);
    arrays[name] = new C(bin, a.offset, a.length);
  }
  const steps = req<number[]>(header.checkpoints, 'steps', `${hp}: checkpoints`, 'array');
  const V = Number(header.vertices);
  if (ck.byteLength !== steps.length * 2 * V * 3 * 8)
    throw new BundleError(cp, `has ${ck.byteLength} bytes; ${steps.length} checkpoints of ${V} vertices need ${steps.length * 48 * V}`);
  for (const k of ['model.positions', 'pinBone', 'pinOffset', 'capsuleBoneA', 'capsuleBoneB', 'faces', 'uv'])
    if (!arrays[k]) throw new BundleError(hp, `array "${k}" is missing; rebuild the bundle`);
  return { header, arrays, checkpoints: new Float64Array(ck), steps, tracks: tr ? new Float64Array(tr) : null,
    tracksFirst: tr ? Number(header.tracks.first_step) : 0 };
}

export interface ClothStats {
  steps: number; stepMs: number; skipped: number; resets: number;
  /** whether the steps run in the worker (stepMs is then the worker's), and the main thread's
   *  mean ms in advanceTo (the cloth's share of its frame: the steps here, the copy there) */
  worker: boolean; mainMs: number; frames: number;
}

export class LiveCloth {
  readonly mesh: THREE.Mesh;
  readonly model: ClothModel;
  readonly settings: ClothSettings;
  solver: ClothSolver | null = null;
  /** The step the solver is at, and the checkpoint it was stepped from (-1: none yet). */
  k = -1;
  base = -1;
  /** false after a skip ahead (interactive mode): not the defined state until the next checkpoint. */
  exact = true;
  /** Use only the first n checkpoints (tests: the state at T from the start). */
  checkpointLimit = Infinity;
  /** Where a step's pins' targets and capsules come from: 'baked' (the reference's own numbers,
   *  bundle cloth/tracks.bin, wherever it covers the step) or 'skeleton' (always the posed
   *  skeleton). The cloth amplifies a 1e-9 m difference of its inputs to 0.4 mm in 15 steps
   *  (contacts switch), so only 'baked' steps agree with Python to the bit. */
  trackSource: 'baked' | 'skeleton' = 'baked';
  readonly stats: ClothStats = { steps: 0, stepMs: 0, skipped: 0, resets: 0, worker: false, mainMs: 0, frames: 0 };
  /** The step the drawn mesh shows (-1: none yet). */
  drawnStep = -1;
  /** The skinned robe the cloth replaces (attachLiveCloth): drawn until the worker's first step arrives. */
  replaced: THREE.Object3D | null = null;
  private worker: Worker | null = null;
  private goal = -1;
  private pending: ClothWorkerFrame | null = null;
  private waiters: { k: number; resolve: (k: number) => void }[] = [];
  private readonly clock: ClothClock;
  private posed = false;
  private readonly bones: THREE.Object3D[];
  private readonly pins: Float64Array;
  private readonly caps: Float64Array;
  private readonly rel = new THREE.Matrix4();
  private readonly inv = new THREE.Matrix4();
  private readonly boneM: Float64Array;
  private readonly n: Float64Array;
  private readonly t: Float64Array;
  private readonly b: Float64Array;

  constructor(readonly data: ClothData, readonly root: THREE.Object3D, readonly performance: Performance,
              material: THREE.Material, readonly maxSteps?: number, useWorker = false) {
    const h = data.header, A = data.arrays;
    const model: Record<string, Arr> = {};
    for (const [name, a] of Object.entries(A)) if (name.startsWith('model.')) model[name.slice(6)] = a;
    this.model = model as unknown as ClothModel;      // every array field, by name (bundle_io.py)
    this.settings = h.settings as ClothSettings;
    this.bones = (h.bones as string[]).map((name) => {
      const o = root.getObjectByName(name);
      if (!o) throw new BundleError('bundle.json: cloth', `the garment rides on bone "${name}", which the performer does not have; rebuild the bundle`);
      return o;
    });
    this.clock = { tStart: Number(h.clock.t_start_s), dt: Number(h.clock.dt_s),
      tEnd: Number(h.clock.clip_duration_s) + Number(h.clock.hold_s) };
    this.pins = new Float64Array(A.pinBone.length * 3);
    this.caps = new Float64Array(A.capsuleBoneA.length * 7);
    this.boneM = new Float64Array(this.bones.length * 16);
    const V = A['model.positions'].length / 3;
    this.n = new Float64Array(V * 3); this.t = new Float64Array(V * 3); this.b = new Float64Array(V * 3);
    const g = new THREE.BufferGeometry();
    const dyn = (n: number) => new THREE.BufferAttribute(new Float32Array(V * n), n).setUsage(THREE.DynamicDrawUsage);
    g.setAttribute('position', dyn(3));
    g.setAttribute('normal', dyn(3));
    g.setAttribute('tangent', dyn(4));
    g.setAttribute('uv', new THREE.BufferAttribute(Float32Array.from(A.uv), 2));
    g.setIndex(new THREE.BufferAttribute(Uint32Array.from(A.faces), 1));
    this.mesh = new THREE.Mesh(g, material);
    this.mesh.name = 'garment_cloth';
    this.mesh.frustumCulled = false;
    this.mesh.castShadow = true; this.mesh.receiveShadow = true;
    this.writeMesh(A['model.positions'] as Float64Array);
    if (useWorker && data.tracks && typeof Worker !== 'undefined') this.startWorker();
  }

  timeOf(k: number): number { return timeOf(this.clock, k); }

  /** The first step at or after time t (Python's Run.advance_to), t clamped to [0, clip end + hold]. */
  stepOf(t: number): number { return stepOf(this.clock, t); }

  /** Whether the steps run in the worker. */
  get inWorker(): boolean { return this.worker !== null; }

  private startWorker(): void {
    const w = new Worker(new URL('./worker.ts', import.meta.url), { type: 'module' });
    const A = this.data.arrays;
    const init: ClothWorkerInit = { type: 'init', model: this.model, settings: this.settings,
      faces: A.faces as Int32Array, uv: A.uv as Float32Array, checkpoints: this.data.checkpoints,
      steps: this.data.steps, tracks: this.data.tracks!, tracksFirst: this.data.tracksFirst, maxLag: WORKER_MAX_LAG };
    w.onmessage = (e: MessageEvent) => {
      const m = e.data;
      if (m.type === 'frame') {
        if (this.pending) w.postMessage({ type: 'buffer', buf: this.pending.buf }, [this.pending.buf]);
        this.pending = m as ClothWorkerFrame;
      } else if (m.type === 'error') this.stopWorker(String(m.message));
    };
    w.onerror = (e: ErrorEvent) => { e.preventDefault(); this.stopWorker(e.message || 'the worker failed to load'); };
    w.postMessage(init);            // a copy: render mode and a fallback still step here
    this.worker = w;
    this.stats.worker = true;
    this.mesh.visible = false;      // until the first step arrives (attachLiveCloth shows the robe meanwhile)
  }

  /** Back to stepping on the main thread (maxSteps a frame), after a worker error (reported). */
  private stopWorker(reason: string): void {
    console.error(`cloth worker: ${reason}; the cloth steps on the main thread instead`);
    this.worker?.terminate();
    this.worker = null; this.pending = null; this.stats.worker = false;
    this.solver = null; this.k = -1; this.base = -1;
    this.mesh.visible = true;
    if (this.replaced) this.replaced.visible = false;
  }

  dispose(): void { this.worker?.terminate(); this.worker = null; }

  /** The time to pose the figure at so that it wears the drawn cloth: the drawn step's in the
   *  worker (which is a frame or so behind the clock), else t. */
  poseTime(t: number): number { return this.worker && this.drawnStep >= 0 ? this.timeOf(this.drawnStep) : t; }

  /** Resolves with the drawn step once the drawn mesh shows the step of time t (the worker's
   *  result for it has been drawn by advanceTo); at once on the main thread's path (tests). */
  whenDrawn(t: number): Promise<number> {
    const k = this.stepOf(t);
    if (!this.worker) { this.advanceTo(t); return Promise.resolve(this.k); }
    if (this.drawnStep === k) return Promise.resolve(k);
    return new Promise((resolve) => this.waiters.push({ k, resolve }));
  }

  /** The worker's path of advanceTo: post the goal, draw the last finished step. */
  private advanceWorker(t: number): void {
    const kT = this.stepOf(t);
    if (kT !== this.goal) { this.goal = kT; this.worker!.postMessage({ type: 'goal', k: kT }); }
    const f = this.pending;
    if (!f) return;
    this.pending = null;
    const V = this.model.positions.length / 3, g = this.mesh.geometry;
    const pos = g.getAttribute('position') as THREE.BufferAttribute, nor = g.getAttribute('normal') as THREE.BufferAttribute;
    const tan = g.getAttribute('tangent') as THREE.BufferAttribute;
    (pos.array as Float32Array).set(new Float32Array(f.buf, 0, 3 * V));
    (nor.array as Float32Array).set(new Float32Array(f.buf, 12 * V, 3 * V));
    (tan.array as Float32Array).set(new Float32Array(f.buf, 24 * V, 4 * V));
    pos.needsUpdate = true; nor.needsUpdate = true; tan.needsUpdate = true;
    g.computeBoundingSphere();
    this.worker!.postMessage({ type: 'buffer', buf: f.buf }, [f.buf]);
    this.drawnStep = f.k; this.k = f.k; this.exact = f.exact;
    Object.assign(this.stats, { steps: f.steps, stepMs: f.stepMs, skipped: f.skipped, resets: f.resets });
    if (!this.mesh.visible) { this.mesh.visible = true; if (this.replaced) this.replaced.visible = false; }
    const done = this.waiters.filter((w) => w.k === f.k);
    this.waiters = this.waiters.filter((w) => w.k !== f.k);
    for (const w of done) w.resolve(f.k);
  }

  /** Pins' targets (P * 3) and capsules (C * 7) at step k: baked, or from the posed skeleton. */
  tracks(k: number): void {
    const tr = this.data.tracks, j = k - this.data.tracksFirst, P3 = this.pins.length, C7 = this.caps.length;
    if (this.trackSource === 'baked' && tr && j >= 0 && (j + 1) * (P3 + C7) <= tr.length) {
      this.pins.set(tr.subarray(j * (P3 + C7), j * (P3 + C7) + P3));
      this.caps.set(tr.subarray(j * (P3 + C7) + P3, (j + 1) * (P3 + C7)));
      return;
    }
    this.skeletonTracks(k);
  }

  /** Pins' targets and capsules at step k from the skeleton posed at its time: R_j (x - B_j) + p_j. */
  skeletonTracks(k: number): void {
    this.performance.pose(this.timeOf(k));
    this.posed = true;
    this.root.updateWorldMatrix(true, false);
    this.inv.copy(this.root.matrixWorld).invert();
    for (let j = 0; j < this.bones.length; j++) {
      this.bones[j].updateWorldMatrix(true, false);
      this.rel.multiplyMatrices(this.inv, this.bones[j].matrixWorld);
      this.boneM.set(this.rel.elements, j * 16);
    }
    const A = this.data.arrays, M = this.boneM;
    const carry = (bone: number, off: Arr, o: number, out: Float64Array, w: number) => {
      const m = bone * 16, x = off[o], y = off[o + 1], z = off[o + 2];
      out[w] = M[m] * x + M[m + 4] * y + M[m + 8] * z + M[m + 12];
      out[w + 1] = M[m + 1] * x + M[m + 5] * y + M[m + 9] * z + M[m + 13];
      out[w + 2] = M[m + 2] * x + M[m + 6] * y + M[m + 10] * z + M[m + 14];
    };
    for (let i = 0; i < A.pinBone.length; i++) carry(A.pinBone[i], A.pinOffset, 3 * i, this.pins, 3 * i);
    for (let c = 0; c < A.capsuleBoneA.length; c++) {
      carry(A.capsuleBoneA[c], A.capsuleOffsetA, 3 * c, this.caps, 7 * c);
      carry(A.capsuleBoneB[c], A.capsuleOffsetB, 3 * c, this.caps, 7 * c + 3);
      this.caps[7 * c + 6] = A.capsuleRadius[c];
    }
  }

  /** The pins' targets and capsules at step k, from the skeleton and as baked (tests). */
  trackPair(k: number): { skeleton: number[]; baked: number[] } {
    this.skeletonTracks(k);
    const skeleton = [...this.pins, ...this.caps];
    const src = this.trackSource;
    this.trackSource = 'baked'; this.tracks(k); this.trackSource = src;
    return { skeleton, baked: [...this.pins, ...this.caps] };
  }

  private checkpointFor(k: number): number { return checkpointFor(this.data.steps, k, this.checkpointLimit); }

  private reset(c: number): void {
    const k = this.data.steps[c];
    this.tracks(k);
    const s = new ClothSolver(this.model, this.settings, this.pins, this.caps);
    const V3 = this.model.positions.length, off = c * 2 * V3;
    s.x.set(this.data.checkpoints.subarray(off, off + V3));
    s.v.set(this.data.checkpoints.subarray(off + V3, off + 2 * V3));
    this.solver = s; this.k = k; this.base = c; this.exact = true;
    this.stats.resets++;
  }

  /** Whether the skeleton was posed at a step's time since the last call (the caller then poses it at t again). */
  takePosed(): boolean { const p = this.posed; this.posed = false; return p; }

  /** The cloth at performance time t (tracks from the skeleton leave it posed at the last
   *  step's time: see takePosed). Returns the steps taken. */
  advanceTo(t: number): number {
    const tm = performance.now();
    const n = this.worker ? (this.advanceWorker(t), 0) : this.advanceHere(t);
    const ms = performance.now() - tm;
    this.stats.mainMs = this.stats.frames ? 0.9 * this.stats.mainMs + 0.1 * ms : ms;
    this.stats.frames++;
    return n;
  }

  private advanceHere(t: number): number {
    const kT = this.stepOf(t);
    const c = this.checkpointFor(kT);
    const bounded = this.maxSteps !== undefined;
    if (!this.solver || this.base !== c || this.k > kT || (!this.exact && !bounded)) this.reset(c);
    if (bounded && kT - this.k > this.maxSteps!) {
      const skip = kT - this.k - this.maxSteps!;       // interactive and too slow: skip ahead
      this.k += skip; this.stats.skipped += skip; this.exact = false;
    }
    const t0 = performance.now();
    let n = 0;
    while (this.k < kT) {
      this.tracks(this.k + 1);
      this.solver!.step(this.pins, this.caps);
      this.k++; n++;
    }
    if (n) {
      const ms = (performance.now() - t0) / n;
      this.stats.stepMs = this.stats.steps ? 0.9 * this.stats.stepMs + 0.1 * ms : ms;
      this.stats.steps += n;
    }
    this.writeMesh(this.solver!.x);
    return n;
  }

  /** Positions into the drawn mesh, with normals and weft tangents of the deformed triangles. */
  writeMesh(x: Float64Array | Float32Array): void {
    const g = this.mesh.geometry;
    const pos = g.getAttribute('position') as THREE.BufferAttribute, nor = g.getAttribute('normal') as THREE.BufferAttribute;
    const tan = g.getAttribute('tangent') as THREE.BufferAttribute;
    (pos.array as Float32Array).set(x);
    normalsAndTangents(x, this.data.arrays.faces as Int32Array, this.data.arrays.uv as Float32Array, this.n, this.t, this.b,
      nor.array as Float32Array, tan.array as Float32Array);
    pos.needsUpdate = true; nor.needsUpdate = true; tan.needsUpdate = true;
    g.computeBoundingSphere();
  }
}

/** Hook for App: replace the skinned robe (node `replaces_mesh`) by the live cloth mesh under
 *  the performer node; `fabric` (the meshes drawn with the BTF) gets the new mesh instead. */
export function attachLiveCloth(data: ClothData, performerScene: THREE.Object3D, performance: Performance,
                                material: THREE.Material, fabric: THREE.Mesh[], maxSteps?: number): LiveCloth {
  const root = performerScene.getObjectByName('performer');
  if (!root) throw new BundleError('bundle.json: cloth', 'the performer glTF has no node "performer" to hang the garment from');
  const q = new URLSearchParams(globalThis.location?.search ?? '');
  const cloth = new LiveCloth(data, root, performance, material, maxSteps, maxSteps !== undefined && q.get('clothworker') !== '0');
  const old = performerScene.getObjectByName(String(data.header.replaces_mesh ?? 'garment'));
  if (old) {
    cloth.replaced = old;
    old.visible = cloth.inWorker;       // the robe until the worker's first step

    old.traverse((o) => { const i = fabric.indexOf(o as THREE.Mesh); if (i >= 0) fabric.splice(i, 1); });
  }
  root.add(cloth.mesh);
  fabric.push(cloth.mesh);
  return cloth;
}

/** ?cloth=live|off against the bundle (the viewer's twin of takigi.view.options): live needs
 *  bundle.json `cloth` and a performance that moves (not motion=off). */
export function checkClothOption(q: URLSearchParams, json: any, err: (param: string, reason: string) => Error): void {
  const v = q.get('cloth');
  if (v === null) return;
  if (v !== 'live' && v !== 'off') throw err(`cloth=${v}`, 'use live or off');
  if (v === 'live' && !json.cloth) throw err('cloth=live', 'the bundle has no live garment (bundle.json cloth); build it with `takigi scene build` (the generated performer, with a performance)');
  if (v === 'live' && q.get('motion') === 'off') throw err('cloth=live', 'the cloth follows the performance, which motion=off holds still; drop one of them');
}

/** Live cloth unless ?cloth=off, the bundle has none, or the motion is held still. */
export function clothWanted(q: URLSearchParams, json: any): boolean {
  return Boolean(json.cloth) && q.get('cloth') !== 'off' && q.get('motion') !== 'off' && Boolean(json.performance);
}
