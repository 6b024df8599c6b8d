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
// whatever was computed before. In the interactive loop (maxSteps set) a frame takes at most
// maxSteps steps; a cloth that falls further behind skips ahead (and is exact again from the
// next checkpoint on).
import * as THREE from 'three';
import { BundleError } from '../errors';
import { fetchBytes, fetchJson, req } from '../fetching';
import { ClothSolver, type ClothModel, type ClothSettings } from './solver';
import type { Performance } from '../performance';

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

export interface ClothStats { steps: number; stepMs: number; skipped: number; resets: number }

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
  readonly stats: ClothStats = { steps: 0, stepMs: 0, skipped: 0, resets: 0 };
  private posed = false;
  private readonly bones: THREE.Object3D[];
  private readonly tStart: number;
  private readonly dt: number;
  private readonly tEnd: number;
  private readonly pins: Float64Array;
  private readonly caps: Float64Array;
  private readonly rel = new THREE.Matrix4();
  private readonly inv = new THREE.Matrix4();
  private readonly boneM: Float64Array;
  private readonly n: Float64Array;
  private readonly t: Float64Array;
  private readonly b: Float64Array;

  constructor(readonly data: ClothData, readonly root: THREE.Object3D, readonly performance: Performance,
              material: THREE.Material, readonly maxSteps?: number) {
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
    this.tStart = Number(h.clock.t_start_s); this.dt = Number(h.clock.dt_s);
    this.tEnd = Number(h.clock.clip_duration_s) + Number(h.clock.hold_s);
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
  }

  timeOf(k: number): number { return this.tStart + k * this.dt; }

  /** The first step at or after time t (Python's Run.advance_to), t clamped to [0, clip end + hold]. */
  stepOf(t: number): number {
    const tc = Math.min(Math.max(t, 0), this.tEnd);
    let k = Math.max(0, Math.ceil((tc - this.tStart) / this.dt) - 1);
    while (this.timeOf(k) < tc - 1e-9) k++;
    while (k > 0 && this.timeOf(k - 1) >= tc - 1e-9) k--;
    return k;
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

  private checkpointFor(k: number): number {
    let c = -1;
    const n = Math.min(this.data.steps.length, this.checkpointLimit);
    for (let i = 0; i < n; i++) if (this.data.steps[i] <= k) c = i;
    return Math.max(c, 0);
  }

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

/** takigi.cloth.frames.normals_and_tangents (Lengyel's per-triangle dP/du, dP/dv; area-weighted
 *  vertex sums; Gram-Schmidt; w = sign of (n x t) . dP/dv). The uv's scale (layout) does not
 *  change the directions. n, t, b: scratch (V * 3); out: normals (V * 3), tangents (V * 4). */
export function normalsAndTangents(x: ArrayLike<number>, f: ArrayLike<number>, uv: ArrayLike<number>, n: Float64Array,
                                   t: Float64Array, b: Float64Array, outN: Float32Array, outT: Float32Array): void {
  n.fill(0); t.fill(0); b.fill(0);
  for (let k = 0; k < f.length; k += 3) {
    const i0 = f[k], i1 = f[k + 1], i2 = f[k + 2];
    const e1x = x[3 * i1] - x[3 * i0], e1y = x[3 * i1 + 1] - x[3 * i0 + 1], e1z = x[3 * i1 + 2] - x[3 * i0 + 2];
    const e2x = x[3 * i2] - x[3 * i0], e2y = x[3 * i2 + 1] - x[3 * i0 + 1], e2z = x[3 * i2 + 2] - x[3 * i0 + 2];
    const d1u = uv[2 * i1] - uv[2 * i0], d1v = uv[2 * i1 + 1] - uv[2 * i0 + 1];
    const d2u = uv[2 * i2] - uv[2 * i0], d2v = uv[2 * i2 + 1] - uv[2 * i0 + 1];
    let det = d1u * d2v - d2u * d1v;
    if (Math.abs(det) < 1e-300) det = 1e-300;
    const fx = e1y * e2z - e1z * e2y, fy = e1z * e2x - e1x * e2z, fz = e1x * e2y - e1y * e2x;
    const area = Math.hypot(fx, fy, fz);
    let ux = (e1x * d2v - e2x * d1v) / det, uy = (e1y * d2v - e2y * d1v) / det, uz = (e1z * d2v - e2z * d1v) / det;
    let vx = (e2x * d1u - e1x * d2u) / det, vy = (e2y * d1u - e1y * d2u) / det, vz = (e2z * d1u - e1z * d2u) / det;
    const lu = area / Math.max(Math.hypot(ux, uy, uz), 1e-300), lv = area / Math.max(Math.hypot(vx, vy, vz), 1e-300);
    ux *= lu; uy *= lu; uz *= lu; vx *= lv; vy *= lv; vz *= lv;
    for (let c = 0; c < 3; c++) {
      const o = 3 * f[k + c];
      n[o] += fx; n[o + 1] += fy; n[o + 2] += fz;
      t[o] += ux; t[o + 1] += uy; t[o + 2] += uz;
      b[o] += vx; b[o + 1] += vy; b[o + 2] += vz;
    }
  }
  const V = n.length / 3;
  for (let i = 0; i < V; i++) {
    const o = 3 * i;
    const ln = 1 / Math.max(Math.hypot(n[o], n[o + 1], n[o + 2]), 1e-300);
    const nx = n[o] * ln, ny = n[o + 1] * ln, nz = n[o + 2] * ln;
    const d = nx * t[o] + ny * t[o + 1] + nz * t[o + 2];
    let tx = t[o] - nx * d, ty = t[o + 1] - ny * d, tz = t[o + 2] - nz * d;
    const lt = 1 / Math.max(Math.hypot(tx, ty, tz), 1e-300);
    tx *= lt; ty *= lt; tz *= lt;
    const cx = ny * tz - nz * ty, cy = nz * tx - nx * tz, cz = nx * ty - ny * tx;
    const w = cx * b[o] + cy * b[o + 1] + cz * b[o + 2] < 0 ? -1 : 1;
    outN[o] = nx; outN[o + 1] = ny; outN[o + 2] = nz;
    outT[4 * i] = tx; outT[4 * i + 1] = ty; outT[4 * i + 2] = tz; outT[4 * i + 3] = w;
  }
}

/** Hook for App: replace the skinned robe (node `replaces_mesh`) by the live cloth mesh under
 *  the performer node; `fabric` (the meshes drawn with the BTF) gets the new mesh instead. */
export function attachLiveCloth(data: ClothData, performerScene: THREE.Object3D, performance: Performance,
                                material: THREE.Material, fabric: THREE.Mesh[], maxSteps?: number): LiveCloth {
  const root = performerScene.getObjectByName('performer');
  if (!root) throw new BundleError('bundle.json: cloth', 'the performer glTF has no node "performer" to hang the garment from');
  const cloth = new LiveCloth(data, root, performance, material, maxSteps);
  const old = performerScene.getObjectByName(String(data.header.replaces_mesh ?? 'garment'));
  if (old) {
    old.visible = false;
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
