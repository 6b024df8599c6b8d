// The live cloth's step in a Web Worker (docs/cloth.md, "The step in a worker"). The worker
// owns the solver state, the checkpoints and the baked tracks; the main thread (cloth/live.ts)
// sends it the clock's step (`goal`) every frame and draws the last finished step it got back.
// A finished step comes back as one transferred buffer (positions, normals, weft tangents,
// float32: what the drawn mesh's attributes hold); the worker owns two such buffers and the
// main thread hands each back once it has copied it (double buffering: the worker fills one
// while the other is in flight). The state at step k is the last checkpoint at or before k
// stepped to k, every step the reference's (solver.ts on the baked tracks). A goal that comes
// while the worker is idle (caught up: the clock paused, a seek, a worker that keeps up) and
// the goal a reset starts from are stepped to exactly, however far; only lag that builds up
// while the worker is busy and the clock runs on is bounded: more than `maxLag` steps behind a
// goal beyond that target, the worker skips ahead (inexact until the next checkpoint), so the
// drawn cloth, and the figure posed at its step, stay within maxLag steps of the clock.
import { ClothSolver, type ClothModel, type ClothSettings } from './solver';
import { normalsAndTangents } from './frames';
import { checkpointFor } from './schedule';

export interface ClothWorkerInit {
  type: 'init';
  model: ClothModel;
  settings: ClothSettings;
  faces: Int32Array;
  uv: Float32Array;
  checkpoints: Float64Array;
  steps: number[];
  /** pins' targets (P * 3) then capsules (C * 7) per step, from step tracksFirst */
  tracks: Float64Array;
  tracksFirst: number;
  maxLag: number;
}
/** The step the drawn cloth should be at (the clock's), every frame the main thread draws. */
export interface ClothWorkerGoal { type: 'goal'; k: number }
/** A frame buffer handed back after its contents were copied. */
export interface ClothWorkerBuffer { type: 'buffer'; buf: ArrayBuffer }
/** A finished step: buf holds V*3 positions, V*3 normals, V*4 tangents (float32). */
export interface ClothWorkerFrame {
  type: 'frame'; k: number; exact: boolean; buf: ArrayBuffer;
  steps: number; stepMs: number; skipped: number; resets: number;
}
export interface ClothWorkerError { type: 'error'; message: string }

/** Bytes of one frame buffer for V vertices. */
export function frameBytes(V: number): number { return V * 10 * 4; }

interface State {
  init: ClothWorkerInit;
  solver: ClothSolver | null;
  k: number;
  base: number;
  exact: boolean;
  goal: number;
  /** the goal stepped to without skipping (set by a reset and by a goal that found the worker idle) */
  exactTo: number;
  posted: number;
  free: ArrayBuffer[];
  pins: Float64Array;
  caps: Float64Array;
  n: Float64Array; t: Float64Array; b: Float64Array;
  steps: number; stepMs: number; skipped: number; resets: number;
}

const scope = self as unknown as {
  postMessage(m: unknown, transfer?: Transferable[]): void;
  onmessage: ((e: MessageEvent) => void) | null;
};
let st: State | null = null;
// a zero-delay turn of the event loop between steps (setTimeout(0) is clamped to 4 ms when
// nested), so that goals and buffers sent meanwhile are seen before the next step
const tick = new MessageChannel();
let scheduled = false;
tick.port1.onmessage = () => { scheduled = false; guarded(pump); };
function schedule(): void { if (!scheduled) { scheduled = true; tick.port2.postMessage(0); } }

function tracksAt(s: State, k: number): void {
  const P3 = s.pins.length, C7 = s.caps.length, j = k - s.init.tracksFirst, tr = s.init.tracks;
  if (j < 0 || (j + 1) * (P3 + C7) > tr.length)
    throw new Error(`cloth worker: step ${k} is outside the bundle's tracks (steps ${s.init.tracksFirst} to ${s.init.tracksFirst + tr.length / (P3 + C7) - 1}); rebuild the bundle`);
  s.pins.set(tr.subarray(j * (P3 + C7), j * (P3 + C7) + P3));
  s.caps.set(tr.subarray(j * (P3 + C7) + P3, (j + 1) * (P3 + C7)));
}

function reset(s: State, c: number): void {
  const k = s.init.steps[c];
  tracksAt(s, k);
  const solver = new ClothSolver(s.init.model, s.init.settings, s.pins, s.caps);
  const V3 = s.init.model.positions.length, off = c * 2 * V3;
  solver.x.set(s.init.checkpoints.subarray(off, off + V3));
  solver.v.set(s.init.checkpoints.subarray(off + V3, off + 2 * V3));
  s.solver = solver; s.k = k; s.base = c; s.exact = true; s.resets++;
  s.exactTo = s.goal; s.posted = -1;
}

function post(s: State): void {
  const buf = s.free.pop()!;
  const V = s.init.model.positions.length / 3;
  const pos = new Float32Array(buf, 0, 3 * V), nor = new Float32Array(buf, 12 * V, 3 * V);
  const tan = new Float32Array(buf, 24 * V, 4 * V);
  pos.set(s.solver!.x);
  normalsAndTangents(s.solver!.x, s.init.faces, s.init.uv, s.n, s.t, s.b, nor, tan);
  s.posted = s.k;
  const m: ClothWorkerFrame = { type: 'frame', k: s.k, exact: s.exact, buf, steps: s.steps, stepMs: s.stepMs,
    skipped: s.skipped, resets: s.resets };
  scope.postMessage(m, [buf]);
}

/** At most one step per turn: reset from the goal's checkpoint (a new one, or a goal behind the
 *  state), skip lag beyond maxLag (see the head of this file), step, post if a buffer is free. */
function pump(): void {
  const s = st;
  if (!s || s.goal < 0) return;
  const c = checkpointFor(s.init.steps, s.goal);
  if (!s.solver || s.base !== c || s.k > s.goal) reset(s, c);
  if (s.goal > s.exactTo && s.goal - s.k > s.init.maxLag) {
    const skip = s.goal - s.k - s.init.maxLag;
    s.k += skip; s.skipped += skip; s.exact = false;
  }
  if (s.k < s.goal) {
    tracksAt(s, s.k + 1);
    const t0 = performance.now();
    s.solver!.step(s.pins, s.caps);
    const ms = performance.now() - t0;
    s.stepMs = s.steps ? 0.9 * s.stepMs + 0.1 * ms : ms;
    s.steps++; s.k++;
  }
  if (s.posted !== s.k && s.free.length) post(s);
  if (s.k < s.goal) schedule();
}

/** Run f; an error goes to the main thread as a message (it then steps on its own thread). */
function guarded(f: () => void): void {
  try {
    f();
  } catch (err) {
    st = null;
    const msg: ClothWorkerError = { type: 'error', message: String((err as Error)?.message ?? err) };
    scope.postMessage(msg);
  }
}

scope.onmessage = (e: MessageEvent) => guarded(() => {
  const m = e.data as ClothWorkerInit | ClothWorkerGoal | ClothWorkerBuffer;
  if (m.type === 'init') {
    const V = m.model.positions.length / 3;
    st = { init: m, solver: null, k: -1, base: -1, exact: true, goal: -1, exactTo: -1, posted: -1,
      free: [new ArrayBuffer(frameBytes(V)), new ArrayBuffer(frameBytes(V))],
      pins: new Float64Array(m.model.pinIndex.length * 3), caps: new Float64Array(m.model.capsuleMask.length * 7),
      n: new Float64Array(V * 3), t: new Float64Array(V * 3), b: new Float64Array(V * 3),
      steps: 0, stepMs: 0, skipped: 0, resets: 0 };
  } else if (m.type === 'goal') {
    if (!st) throw new Error('cloth worker: a goal before init');
    if (!st.solver || st.k >= st.goal) st.exactTo = m.k;      // idle: a fresh target, stepped exactly
    st.goal = m.k;
    schedule();
  } else if (m.type === 'buffer') {
    if (!st) throw new Error('cloth worker: a buffer before init');
    st.free.push(m.buf);
    schedule();
  }
});
