// The cloth step on typed arrays: the TypeScript port of takigi.cloth.solver (Python,
// src/takigi/cloth/solver.py, the reference; docs/cloth.md). XPBD distance constraints
// (Macklin, Mueller, Chentanez 2016) with one iteration per substep and the multipliers
// reset each substep (Macklin et al. 2019, "Small steps in physics simulation"), long
// range attachments (Kim, Chentanez, Mueller 2012), capsules with an early-out bounding
// sphere and a per-step candidate list (culling that never changes the result), the floor;
// optionally each warp and weft thread solved whole (a tridiagonal system: solveLines).
// Float64Array throughout and the same operations in the same order as the Python kernel,
// so the two agree to rounding (tests/cloth/test_ts_port.py).

/** Passes over the capsules a substep for a vertex the previous pass moved (solver.py's COLLISION_PASSES). */
const COLLISION_PASSES = 3;

/** The garment and its constraints, as the Python Solver holds them. */
export interface ClothModel {
  /** start positions (V * 3), metres */
  positions: Float64Array;
  /** inverse masses (V), 0 for a pinned vertex */
  invMass: Float64Array;
  /** constraint vertex pairs (K * 2), rest lengths (K) m, compliances (K) m/N */
  pairs: Int32Array;
  rest: Float64Array;
  compliance: Float64Array;
  /** tethers: vertex (N), pinned anchor (N), length (N) m */
  tetherVertex: Int32Array;
  tetherAnchor: Int32Array;
  tetherLength: Float64Array;
  /** vertex group bits (V) and each capsule's mask (C) */
  group: Int32Array;
  capsuleMask: Int32Array;
  /** the pinned vertices (P), in the order of the pins' targets */
  pinIndex: Int32Array;
  /** [first, end) of the soft constraints (shear, bend) in `pairs`, which the step solves
   * every `softEvery`-th substep; absent: softEvery must be 1 */
  softRange?: Int32Array;
  /** the threads solved as lines (solver.py's threads = 'lines', thread_lines): [first, end) of
   * the warp and weft constraints in `pairs` (the lines are solved after the sweep reaches the
   * end), and the lines, which the sweep then leaves out: line l is the constraints
   * lineK[lineStart[l] .. lineStart[l + 1]) in the thread's order; absent: every constraint in
   * the sweep */
  threadRange?: Int32Array;
  lineStart?: Int32Array;
  lineK?: Int32Array;
}

export interface ClothSettings {
  dt: number;
  substeps: number;
  drag: number;
  /** beta (s): XPBD damping of the compliant constraints */
  damping: number;
  floorY: number;
  margin: number;
  friction: number;
  gravity: [number, number, number];
  /** m: how far a vertex may move in a step before the capsules culled for it at the
   * step's start are tested again (0: no culling; the positions are the same either way);
   * absent: 0.03, the Python default */
  cullSlack?: number;
  /** shear and bend every n-th substep (solver.py's soft_every); absent: 1 */
  softEvery?: number;
}

/** How a step's work is laid out (fixed at construction, so a step allocates nothing): per
 * constraint its two vertices' offsets (3 i, 3 j), and stride-4 records of the rest length,
 * the damping gamma = alpha beta / h and the inverse XPBD denominator, which are fixed over
 * every step (the Python kernel computes the same numbers at each step's start). */
const REC = 6;

export class ClothSolver {
  readonly x: Float64Array;
  readonly v: Float64Array;
  private readonly p: Float64Array;
  private readonly pins: Float64Array;
  private readonly caps: Float64Array;
  private hasCaps: boolean;
  private readonly capsNow: Float64Array;
  private readonly sphere: Float64Array;
  private readonly hit: Uint8Array;
  private readonly xs: Float64Array;
  private readonly candBits: Uint32Array;
  private readonly fullBits: Uint32Array;
  private readonly ij: Int32Array;
  private readonly rec: Float64Array;
  private readonly tv3: Int32Array;
  private readonly ta3: Int32Array;
  private readonly pin3: Int32Array;
  private readonly lineIJ: Int32Array;
  private readonly lineRec: Float64Array;
  private readonly lineScratch: Float64Array[];

  constructor(readonly model: ClothModel, readonly settings: ClothSettings, pins0: Float64Array | null = null,
              caps0: Float64Array | null = null) {
    const V = model.positions.length / 3;
    if (!(settings.dt >= 1 / 1000 && settings.dt <= 1 / 30)) {
      throw new Error(`cloth: time step ${settings.dt} s is out of range; use 1/1000 to 1/30 s`);
    }
    if (!Number.isInteger(settings.substeps) || settings.substeps < 1 || settings.substeps > 64) {
      throw new Error(`cloth: substeps ${settings.substeps} must be an integer from 1 to 64`);
    }
    const se = settings.softEvery ?? 1;
    if (!Number.isInteger(se) || se < 1 || settings.substeps % se !== 0 || (se > 1 && !model.softRange)) {
      throw new Error(`cloth: softEvery ${se} must divide the substeps (${settings.substeps}) and needs model.softRange`);
    }
    this.x = Float64Array.from(model.positions);
    this.v = new Float64Array(V * 3);
    this.p = new Float64Array(V * 3);
    const P = model.pinIndex.length;
    this.pins = new Float64Array(P * 3);
    if (pins0) this.pins.set(pins0);
    else for (let k = 0; k < P; k++) for (let d = 0; d < 3; d++) this.pins[k * 3 + d] = this.x[model.pinIndex[k] * 3 + d];
    const C = model.capsuleMask.length;
    this.caps = new Float64Array(C * 7);
    this.hasCaps = caps0 !== null;
    if (caps0) this.caps.set(caps0);
    this.capsNow = new Float64Array(C * 7);
    this.sphere = new Float64Array(C * 4);
    this.hit = new Uint8Array(V);
    this.xs = new Float64Array(V * 3);
    // capsule candidate bits per vertex, two 31-bit words (up to 62 capsules, as the Python kernel)
    this.candBits = new Uint32Array(V * 2);
    this.fullBits = new Uint32Array(V * 2);
    // per constraint, fixed over every step: gamma = alpha beta / h and the inverse XPBD
    // denominator (0: both ends pinned, skipped), as the Python kernel computes them (the soft
    // ones, solved every softEvery-th substep, with alpha / (n h^2): solver.py)
    const K = model.rest.length, w = model.invMass;
    const invH = 1.0 / (settings.dt / settings.substeps);
    const invH2 = invH * invH, invH2s = invH2 / se;
    const soft0 = model.softRange ? model.softRange[0] : 0, soft1 = model.softRange ? model.softRange[1] : 0;
    this.ij = new Int32Array(K * 2);
    this.rec = new Float64Array(K * REC);
    for (let k = 0; k < K; k++) {
      const i = model.pairs[2 * k], j = model.pairs[2 * k + 1];
      const gam = model.compliance[k] * settings.damping * invH;
      const wsum = w[i] + w[j];
      this.ij[2 * k] = 3 * i;
      this.ij[2 * k + 1] = 3 * j;
      this.rec[REC * k] = model.rest[k];
      this.rec[REC * k + 1] = gam;
      this.rec[REC * k + 2] = wsum === 0.0 ? 0.0
        : 1.0 / ((1.0 + gam) * wsum + model.compliance[k] * (soft0 <= k && k < soft1 ? invH2s : invH2));
      this.rec[REC * k + 3] = w[i];
      this.rec[REC * k + 4] = w[j];
    }
    // the thread lines' constraints: offsets and records of the rest length, gamma, the inverse
    // denominator and (1 + gamma) w_i, (1 + gamma) w_j times it (solver.py's ldat)
    const LK = model.lineK ?? new Int32Array(0), LS = model.lineStart ?? new Int32Array(1);
    if ((LK.length > 0) !== (model.threadRange !== undefined)) {
      throw new Error('cloth: a model with thread lines needs threadRange, lineStart and lineK');
    }
    this.lineIJ = new Int32Array(LK.length * 2);
    this.lineRec = new Float64Array(LK.length * 5);
    for (let e = 0; e < LK.length; e++) {
      const k = LK[e];
      const i = model.pairs[2 * k], j = model.pairs[2 * k + 1];
      const gam = this.rec[REC * k + 1], invDen = this.rec[REC * k + 2];
      this.lineIJ[2 * e] = 3 * i;
      this.lineIJ[2 * e + 1] = 3 * j;
      this.lineRec[5 * e] = model.rest[k];
      this.lineRec[5 * e + 1] = gam;
      this.lineRec[5 * e + 2] = invDen;
      this.lineRec[5 * e + 3] = (1.0 + gam) * w[i] * invDen;
      this.lineRec[5 * e + 4] = (1.0 + gam) * w[j] * invDen;
    }
    let longest = 1;
    for (let l = 0; l + 1 < LS.length; l++) longest = Math.max(longest, LS[l + 1] - LS[l]);
    for (let e = 0; e < LK.length; e++) this.rec[REC * LK[e] + 2] = 0.0;   // out of the sweep
    this.lineScratch = Array.from({ length: 8 }, () => new Float64Array(longest));
    this.tv3 = Int32Array.from(model.tetherVertex, (i) => 3 * i);
    this.ta3 = Int32Array.from(model.tetherAnchor, (i) => 3 * i);
    this.pin3 = Int32Array.from(model.pinIndex, (i) => 3 * i);
  }

  /** One dt, to where the pins' targets (P * 3) and the capsules (C * 7) are at its end. */
  step(pins1: Float64Array, caps1: Float64Array): void {
    const m = this.model;
    const s = this.settings;
    const x = this.x, v = this.v, p = this.p, w = m.invMass;
    const V = x.length / 3;
    const K = m.rest.length;
    const C = m.capsuleMask.length;
    const group = m.group, capsuleMask = m.capsuleMask;
    if (!this.hasCaps) { this.caps.set(caps1); this.hasCaps = true; }
    const caps0 = this.caps;
    const pins0 = this.pins;
    const h = s.dt / s.substeps;
    const nSub = s.substeps;
    const gx = s.gravity[0], gy = s.gravity[1], gz = s.gravity[2];
    const damp = 1.0 - s.drag * h;
    const invH = 1.0 / h;
    const margin = s.margin;
    const floorY = s.floorY;
    const caps = this.capsNow, sphere = this.sphere, hit = this.hit;
    const keep = 1.0 - s.friction;
    const ij = this.ij, rec = this.rec;
    const softEvery = s.softEvery ?? 1;
    const soft0 = m.softRange ? m.softRange[0] : 0, soft1 = m.softRange ? m.softRange[1] : 0;
    const linesAt = m.threadRange ? m.threadRange[1] : 0;
    // capsule candidates for the step, as the Python kernel: capsule c can touch vertex i only
    // if i starts within `slack` of the sphere bounding the capsule over the whole step; a
    // vertex farther than `slack` from its start is tested against all its group's capsules
    const slack = s.cullSlack ?? 0.03;
    const cull = C <= 62 && slack > 0.0;
    const oneWord = cull && C <= 31;
    const slack2 = slack * slack;
    const cand = this.candBits, full = this.fullBits, xs = this.xs;
    xs.set(x);
    cand.fill(0);
    full.fill(0);
    if (cull) {
      for (let c = 0; c < C; c++) {
        const word = c < 31 ? 0 : 1;
        const bit = 1 << (c < 31 ? c : c - 31);
        const o = c * 7;
        const ex0 = caps0[o + 3] - caps0[o], ey0 = caps0[o + 4] - caps0[o + 1], ez0 = caps0[o + 5] - caps0[o + 2];
        const ex1 = caps1[o + 3] - caps1[o], ey1 = caps1[o + 4] - caps1[o + 1], ez1 = caps1[o + 5] - caps1[o + 2];
        const r0 = 0.5 * Math.sqrt(ex0 * ex0 + ey0 * ey0 + ez0 * ez0) + caps0[o + 6];
        const r1 = 0.5 * Math.sqrt(ex1 * ex1 + ey1 * ey1 + ez1 * ez1) + caps1[o + 6];
        const c0x = caps0[o] + 0.5 * ex0, c0y = caps0[o + 1] + 0.5 * ey0, c0z = caps0[o + 2] + 0.5 * ez0;
        const c1x = caps1[o] + 0.5 * ex1, c1y = caps1[o + 1] + 0.5 * ey1, c1z = caps1[o + 2] + 0.5 * ez1;
        const mx = c1x - c0x, my = c1y - c0y, mz = c1z - c0z;
        const rb = 0.5 * Math.sqrt(mx * mx + my * my + mz * mz) + Math.max(r0, r1) + margin + slack;
        const rb2 = rb * rb;
        const cx = c0x + 0.5 * mx, cy = c0y + 0.5 * my, cz = c0z + 0.5 * mz;
        const cm = capsuleMask[c];
        for (let i = 0; i < V; i++) {
          if ((group[i] & cm) === 0 || w[i] === 0.0) continue;
          full[2 * i + word] |= bit;
          const o3 = 3 * i;
          const sx = x[o3] - cx, sy = x[o3 + 1] - cy, sz = x[o3 + 2] - cz;
          if (sx * sx + sy * sy + sz * sz < rb2) cand[2 * i + word] |= bit;
        }
      }
    }
    const P3 = this.pin3.length * 3, pin3 = this.pin3;
    const tv3 = this.tv3, ta3 = this.ta3, tl = m.tetherLength, T = tv3.length;
    for (let sub = 0; sub < nSub; sub++) {
      const a = (sub + 1.0) / nSub;
      for (let i = 0, o = 0; i < V; i++, o += 3) {
        if (w[i] > 0.0) {
          // drag, then gravity: v (1 - c h) + h g (solver.py's _predict)
          v[o] = v[o] * damp + h * gx;
          v[o + 1] = v[o + 1] * damp + h * gy;
          v[o + 2] = v[o + 2] * damp + h * gz;
        }
        p[o] = x[o] + h * v[o];
        p[o + 1] = x[o + 1] + h * v[o + 1];
        p[o + 2] = x[o + 2] + h * v[o + 2];
      }
      for (let q = 0, k = 0; q < P3; q += 3, k++) {
        const i = pin3[k];
        p[i] = pins0[q] + a * (pins1[q] - pins0[q]);
        p[i + 1] = pins0[q + 1] + a * (pins1[q + 1] - pins0[q + 1]);
        p[i + 2] = pins0[q + 2] + a * (pins1[q + 2] - pins0[q + 2]);
      }
      // the constraints in their fixed order; the soft ones [soft0, soft1) only every softEvery-th
      // substep; with thread lines, the lines after the constraints before the threads' end
      // (solver.py's _step; the lines' own constraints have inverse denominator 0 in the sweep)
      const softNow = (sub + 1) % softEvery === 0;
      for (let seg = 0; seg < 3; seg++) {
        const k0 = seg === 0 ? 0 : seg === 1 ? linesAt : (softNow ? K : soft1);
        const k1 = seg === 0 ? linesAt : seg === 1 ? (softNow ? K : soft0) : K;
        if (seg === 1 && linesAt > 0) this.solveLines();
        for (let k = k0; k < k1; k++) {
          const r = REC * k;
          const invDen = rec[r + 2];
          if (invDen === 0.0) continue;
          const oi = ij[2 * k], oj = ij[2 * k + 1];
          const pix = p[oi], piy = p[oi + 1], piz = p[oi + 2];
          const pjx = p[oj], pjy = p[oj + 1], pjz = p[oj + 2];
          const dx = pix - pjx;
          const dy = piy - pjy;
          const dz = piz - pjz;
          const length = Math.sqrt(dx * dx + dy * dy + dz * dz);
          if (length < 1e-12) continue;
          const invLen = 1.0 / length;
          const rate = (dx * ((pix - x[oi]) - (pjx - x[oj])) + dy * ((piy - x[oi + 1]) - (pjy - x[oj + 1]))
            + dz * ((piz - x[oi + 2]) - (pjz - x[oj + 2]))) * invLen;
          const dl = -((length - rec[r]) + rec[r + 1] * rate) * invDen;
          const f = dl * invLen;
          // w_i f dx as the Python kernel groups it: (w_i f) dx
          const fi = rec[r + 3] * f, fj = rec[r + 4] * f;
          p[oi] = pix + fi * dx;
          p[oi + 1] = piy + fi * dy;
          p[oi + 2] = piz + fi * dz;
          p[oj] = pjx - fj * dx;
          p[oj + 1] = pjy - fj * dy;
          p[oj + 2] = pjz - fj * dz;
        }
      }
      for (let k = 0; k < T; k++) {
        const oi = tv3[k], oj = ta3[k];
        const qx = p[oj], qy = p[oj + 1], qz = p[oj + 2];
        const dx = p[oi] - qx;
        const dy = p[oi + 1] - qy;
        const dz = p[oi + 2] - qz;
        const d2 = dx * dx + dy * dy + dz * dz;
        const L = tl[k];
        if (d2 <= L * L) continue;
        const f = L / Math.sqrt(d2);
        p[oi] = qx + f * dx;
        p[oi + 1] = qy + f * dy;
        p[oi + 2] = qz + f * dz;
      }
      for (let c = 0; c < C; c++) {
        const o = c * 7;
        for (let d = 0; d < 7; d++) caps[o + d] = caps0[o + d] + a * (caps1[o + d] - caps0[o + d]);
        const ex = caps[o + 3] - caps[o];
        const ey = caps[o + 4] - caps[o + 1];
        const ez = caps[o + 5] - caps[o + 2];
        const rb = 0.5 * Math.sqrt(ex * ex + ey * ey + ez * ez) + caps[o + 6] + margin;
        sphere[c * 4] = caps[o] + 0.5 * ex;
        sphere[c * 4 + 1] = caps[o + 1] + 0.5 * ey;
        sphere[c * 4 + 2] = caps[o + 2] + 0.5 * ez;
        sphere[c * 4 + 3] = rb * rb;
      }
      if (oneWord) this.collideOneWord(slack2);
      else this.collideAny(cull, slack2);
      for (let o = 0, i = 0; i < V; i++, o += 3) {
        const px = p[o], py = p[o + 1], pz = p[o + 2];
        let vx = (px - x[o]) * invH, vy = (py - x[o + 1]) * invH, vz = (pz - x[o + 2]) * invH;
        if (hit[i] === 1) { vx = vx * keep; vy = vy * keep; vz = vz * keep; }
        v[o] = vx; v[o + 1] = vy; v[o + 2] = vz;
        x[o] = px; x[o + 1] = py; x[o + 2] = pz;
      }
    }
    this.pins.set(pins1);
    this.caps.set(caps1);
  }

  /** Each thread line solved as one linearised XPBD system (tridiagonal along the thread, the
   *  Thomas algorithm), the same operations in the same order as solver.py's _lines. */
  private solveLines(): void {
    const p = this.p, x = this.x, w = this.model.invMass;
    const LS = this.model.lineStart!, ij = this.lineIJ, rec = this.lineRec;
    const [ex, ey, ez, il, cc, rhs, cp, dp] = this.lineScratch;
    for (let l = 0; l + 1 < LS.length; l++) {
      const e0 = LS[l], M = LS[l + 1] - e0;
      for (let m = 0; m < M; m++) {
        const e = e0 + m;
        const oi = ij[2 * e], oj = ij[2 * e + 1];
        const pix = p[oi], piy = p[oi + 1], piz = p[oi + 2];
        const pjx = p[oj], pjy = p[oj + 1], pjz = p[oj + 2];
        const dx = pix - pjx;
        const dy = piy - pjy;
        const dz = piz - pjz;
        ex[m] = dx; ey[m] = dy; ez[m] = dz;
        const length = Math.sqrt(dx * dx + dy * dy + dz * dz);
        if (length < 1e-12) {
          il[m] = 0.0;
          rhs[m] = 0.0;
        } else {
          const invLen = 1.0 / length;
          il[m] = invLen;
          const rate = (dx * ((pix - x[oi]) - (pjx - x[oj])) + dy * ((piy - x[oi + 1]) - (pjy - x[oj + 1]))
            + dz * ((piz - x[oi + 2]) - (pjz - x[oj + 2]))) * invLen;
          rhs[m] = -((length - rec[5 * e]) + rec[5 * e + 1] * rate) * rec[5 * e + 2];
        }
        if (m > 0) cc[m - 1] = (ex[m - 1] * dx + ey[m - 1] * dy + ez[m - 1] * dz) * il[m - 1] * il[m];
      }
      for (let m = 0; m < M; m++) {
        const e = e0 + m;
        const up = m + 1 < M ? -(rec[5 * e + 4] * cc[m]) : 0.0;
        if (m === 0) {
          cp[m] = up;
          dp[m] = rhs[m];
        } else {
          const lo = -(rec[5 * e + 3] * cc[m - 1]);
          const r = 1.0 / (1.0 - lo * cp[m - 1]);
          cp[m] = up * r;
          dp[m] = (rhs[m] - lo * dp[m - 1]) * r;
        }
      }
      let lam = 0.0;
      for (let m = M - 1; m >= 0; m--) {
        const e = e0 + m;
        lam = dp[m] - cp[m] * lam;
        const f = lam * il[m];
        const oi = ij[2 * e], oj = ij[2 * e + 1];
        const fi = w[oi / 3] * f, fj = w[oj / 3] * f;
        p[oi] = p[oi] + fi * ex[m];
        p[oi + 1] = p[oi + 1] + fi * ey[m];
        p[oi + 2] = p[oi + 2] + fi * ez[m];
        p[oj] = p[oj] - fj * ex[m];
        p[oj + 1] = p[oj + 1] - fj * ey[m];
        p[oj + 2] = p[oj + 2] - fj * ez[m];
      }
    }
  }

  /** Push out of one capsule: returns whether vertex offset o was inside capsule c (+ margin). */
  private static pushOut(p: Float64Array, o: number, caps: Float64Array, c: number, r: number): boolean {
    const ax = caps[c * 7], ay = caps[c * 7 + 1], az = caps[c * 7 + 2];
    const bx = caps[c * 7 + 3] - ax;
    const by = caps[c * 7 + 4] - ay;
    const bz = caps[c * 7 + 5] - az;
    const qx = p[o] - ax;
    const qy = p[o + 1] - ay;
    const qz = p[o + 2] - az;
    const bb = bx * bx + by * by + bz * bz;
    let t = 0.0;
    if (bb > 0.0) {
      t = (qx * bx + qy * by + qz * bz) / bb;
      if (t < 0.0) t = 0.0;
      else if (t > 1.0) t = 1.0;
    }
    const dx = qx - t * bx;
    const dy = qy - t * by;
    const dz = qz - t * bz;
    const d2 = dx * dx + dy * dy + dz * dz;
    if (d2 >= r * r || d2 < 1e-24) return false;
    const f = r / Math.sqrt(d2);
    p[o] = ax + t * bx + f * dx;
    p[o + 1] = ay + t * by + f * dy;
    p[o + 2] = az + t * bz + f * dz;
    return true;
  }

  /** The capsules and the floor, culled, up to 31 capsules: each vertex's candidate bits
   *  walked lowest first (the same capsules in the same order as collideAny). */
  private collideOneWord(slack2: number): void {
    const p = this.p, w = this.model.invMass, hit = this.hit, xs = this.xs;
    const cand = this.candBits, full = this.fullBits, caps = this.capsNow, sphere = this.sphere;
    const margin = this.settings.margin, floor = this.settings.floorY + margin;
    const V = w.length;
    for (let i = 0, o = 0; i < V; i++, o += 3) {
      hit[i] = 0;
      if (w[i] === 0.0) continue;
      const f0 = full[2 * i];
      let m0 = cand[2 * i];
      const ux = p[o] - xs[o], uy = p[o + 1] - xs[o + 1], uz = p[o + 2] - xs[o + 2];
      if (ux * ux + uy * uy + uz * uz > slack2) m0 = f0;
      // up to COLLISION_PASSES passes, while a pass moved the vertex (the crook of an elbow)
      for (let rep = 0; rep < COLLISION_PASSES; rep++) {
        let pushed = false;
        let left = m0;
        while (left !== 0) {
          const c = 31 - Math.clz32(left & -left);
          left &= left - 1;
          const sx = p[o] - sphere[c * 4];
          const sy = p[o + 1] - sphere[c * 4 + 1];
          const sz = p[o + 2] - sphere[c * 4 + 2];
          if (sx * sx + sy * sy + sz * sz >= sphere[c * 4 + 3]) continue;
          if (!ClothSolver.pushOut(p, o, caps, c, caps[c * 7 + 6] + margin)) continue;
          hit[i] = 1;
          pushed = true;
          if (m0 !== f0) {
            const qx = p[o] - xs[o], qy = p[o + 1] - xs[o + 1], qz = p[o + 2] - xs[o + 2];
            if (qx * qx + qy * qy + qz * qz > slack2) { m0 = f0; left = (f0 >>> (c + 1)) << (c + 1); }
          }
        }
        if (!pushed) break;
      }
      if (p[o + 1] < floor) {
        p[o + 1] = floor;
        hit[i] = 1;
      }
    }
  }

  /** The capsules and the floor for any capsule count, culled (two words, up to 62) or not. */
  private collideAny(cull: boolean, slack2: number): void {
    const m = this.model, p = this.p, w = m.invMass, hit = this.hit, xs = this.xs;
    const cand = this.candBits, full = this.fullBits, caps = this.capsNow, sphere = this.sphere;
    const margin = this.settings.margin, floorY = this.settings.floorY;
    const V = w.length, C = m.capsuleMask.length;
    for (let i = 0; i < V; i++) {
      hit[i] = 0;
      if (w[i] === 0.0) continue;
      const o = i * 3;
      let m0 = cand[2 * i], m1 = cand[2 * i + 1];
      if (cull) {
        const ux = p[o] - xs[o], uy = p[o + 1] - xs[o + 1], uz = p[o + 2] - xs[o + 2];
        if (ux * ux + uy * uy + uz * uz > slack2) { m0 = full[2 * i]; m1 = full[2 * i + 1]; }
      }
      for (let rep = 0; rep < COLLISION_PASSES; rep++) {
        let pushed = false;
        for (let c = 0; c < C; c++) {
          if (cull) {
            const mw = c < 31 ? m0 : m1;
            const sh = c < 31 ? c : c - 31;
            if (c >= 31 ? (m1 >>> sh) === 0 : (m0 >>> sh) === 0 && m1 === 0) break;
            if (((mw >>> sh) & 1) === 0) continue;
          } else if ((m.group[i] & m.capsuleMask[c]) === 0) continue;
          const sx = p[o] - sphere[c * 4];
          const sy = p[o + 1] - sphere[c * 4 + 1];
          const sz = p[o + 2] - sphere[c * 4 + 2];
          if (sx * sx + sy * sy + sz * sz >= sphere[c * 4 + 3]) continue;
          if (!ClothSolver.pushOut(p, o, caps, c, caps[c * 7 + 6] + margin)) continue;
          hit[i] = 1;
          pushed = true;
          if (cull && (m0 !== full[2 * i] || m1 !== full[2 * i + 1])) {
            const ux = p[o] - xs[o], uy = p[o + 1] - xs[o + 1], uz = p[o + 2] - xs[o + 2];
            if (ux * ux + uy * uy + uz * uz > slack2) { m0 = full[2 * i]; m1 = full[2 * i + 1]; }
          }
        }
        if (!pushed) break;
      }
      if (p[o + 1] < floorY + margin) {
        p[o + 1] = floorY + margin;
        hit[i] = 1;
      }
    }
  }
}
