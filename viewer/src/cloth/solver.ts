// The cloth step on typed arrays: the TypeScript port of takigi.cloth.solver (Python,
// src/takigi/cloth/solver.py, the reference; docs/cloth.md). XPBD distance constraints
// (Macklin, Mueller, Chentanez 2016) with one iteration per substep and the multipliers
// reset each substep (Macklin et al. 2019, "Small steps in physics simulation"), long
// range attachments (Kim, Chentanez, Mueller 2012), capsules with an early-out bounding
// sphere and a per-step candidate list (culling that never changes the result), the floor. Float64Array throughout and the same operations in the same order
// as the Python kernel, so the two agree to rounding (tests/cloth/test_ts_port.py).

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

export class ClothSolver {
  readonly x: Float64Array;
  readonly v: Float64Array;
  private readonly p: Float64Array;
  private pins: Float64Array;
  private caps: Float64Array | null;
  private readonly capsNow: Float64Array;
  private readonly sphere: Float64Array;
  private readonly hit: Uint8Array;
  private readonly gam: Float64Array;
  private readonly invDen: Float64Array;
  private readonly xs: Float64Array;
  private readonly candBits: Uint32Array;
  private readonly fullBits: Uint32Array;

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
    this.caps = caps0 ? Float64Array.from(caps0) : null;
    const C = model.capsuleMask.length;
    this.capsNow = new Float64Array(C * 7);
    this.sphere = new Float64Array(C * 4);
    this.hit = new Uint8Array(V);
    this.gam = new Float64Array(model.rest.length);
    this.invDen = new Float64Array(model.rest.length);
    this.xs = new Float64Array(V * 3);
    // capsule candidate bits per vertex, two 31-bit words (up to 62 capsules, as the Python kernel)
    this.candBits = new Uint32Array(V * 2);
    this.fullBits = new Uint32Array(V * 2);
  }

  /** One dt, to where the pins' targets (P * 3) and the capsules (C * 7) are at its end. */
  step(pins1: Float64Array, caps1: Float64Array): void {
    const m = this.model;
    const s = this.settings;
    const x = this.x, v = this.v, p = this.p, w = m.invMass;
    const V = x.length / 3;
    const K = m.rest.length;
    const C = m.capsuleMask.length;
    const P = m.pinIndex.length;
    const T = m.tetherVertex.length;
    const caps0 = this.caps ?? caps1;
    const pins0 = this.pins;
    const h = s.dt / s.substeps;
    const nSub = s.substeps;
    const [gx, gy, gz] = s.gravity;
    const damp = 1.0 - s.drag * h;
    const beta = s.damping;
    const invH = 1.0 / h;
    const invH2 = invH * invH;
    const margin = s.margin;
    const floorY = s.floorY;
    const caps = this.capsNow, sphere = this.sphere, hit = this.hit;
    const keep = 1.0 - s.friction;
    // per constraint, fixed over the step: gamma = alpha beta / h and the inverse XPBD
    // denominator (0: both ends pinned, skipped), as the Python kernel computes them
    // (the soft ones, solved every softEvery-th substep, with alpha / (n h^2): solver.py)
    const gam = this.gam, invDen = this.invDen;
    const softEvery = s.softEvery ?? 1;
    const soft0 = m.softRange ? m.softRange[0] : 0, soft1 = m.softRange ? m.softRange[1] : 0;
    const invH2s = invH2 / softEvery;
    for (let k = 0; k < K; k++) {
      gam[k] = m.compliance[k] * beta * invH;
      const wsum = w[m.pairs[2 * k]] + w[m.pairs[2 * k + 1]];
      invDen[k] = wsum === 0.0 ? 0.0
        : 1.0 / ((1.0 + gam[k]) * wsum + m.compliance[k] * (soft0 <= k && k < soft1 ? invH2s : invH2));
    }
    // capsule candidates for the step, as the Python kernel: capsule c can touch vertex i only
    // if i starts within `slack` of the sphere bounding the capsule over the whole step; a
    // vertex farther than `slack` from its start is tested against all its group's capsules
    const slack = s.cullSlack ?? 0.03;
    const cull = C <= 62 && slack > 0.0;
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
        for (let i = 0; i < V; i++) {
          if ((m.group[i] & m.capsuleMask[c]) === 0 || w[i] === 0.0) continue;
          full[2 * i + word] |= bit;
          const sx = x[3 * i] - cx, sy = x[3 * i + 1] - cy, sz = x[3 * i + 2] - cz;
          if (sx * sx + sy * sy + sz * sz < rb2) cand[2 * i + word] |= bit;
        }
      }
    }
    for (let sub = 0; sub < nSub; sub++) {
      const a = (sub + 1.0) / nSub;
      for (let i = 0; i < V; i++) {
        const o = i * 3;
        if (w[i] > 0.0) {
          v[o] = (v[o] + h * gx) * damp;
          v[o + 1] = (v[o + 1] + h * gy) * damp;
          v[o + 2] = (v[o + 2] + h * gz) * damp;
        }
        p[o] = x[o] + h * v[o];
        p[o + 1] = x[o + 1] + h * v[o + 1];
        p[o + 2] = x[o + 2] + h * v[o + 2];
      }
      for (let k = 0; k < P; k++) {
        const i = m.pinIndex[k] * 3;
        for (let d = 0; d < 3; d++) p[i + d] = pins0[k * 3 + d] + a * (pins1[k * 3 + d] - pins0[k * 3 + d]);
      }
      const skip = (sub + 1) % softEvery === 0 ? 0 : soft1 - soft0;
      for (let kk = 0; kk < K - skip; kk++) {
        const k = kk < soft0 ? kk : kk + skip;
        const i = m.pairs[2 * k], j = m.pairs[2 * k + 1];
        if (invDen[k] === 0.0) continue;
        const oi = i * 3, oj = j * 3;
        const dx = p[oi] - p[oj];
        const dy = p[oi + 1] - p[oj + 1];
        const dz = p[oi + 2] - p[oj + 2];
        const length = Math.sqrt(dx * dx + dy * dy + dz * dz);
        if (length < 1e-12) continue;
        const invLen = 1.0 / length;
        const rate = (dx * ((p[oi] - x[oi]) - (p[oj] - x[oj])) + dy * ((p[oi + 1] - x[oi + 1]) - (p[oj + 1] - x[oj + 1]))
          + dz * ((p[oi + 2] - x[oi + 2]) - (p[oj + 2] - x[oj + 2]))) * invLen;
        const dl = -((length - m.rest[k]) + gam[k] * rate) * invDen[k];
        const f = dl * invLen;
        p[oi] += w[i] * f * dx;
        p[oi + 1] += w[i] * f * dy;
        p[oi + 2] += w[i] * f * dz;
        p[oj] -= w[j] * f * dx;
        p[oj + 1] -= w[j] * f * dy;
        p[oj + 2] -= w[j] * f * dz;
      }
      for (let k = 0; k < T; k++) {
        const oi = m.tetherVertex[k] * 3, oj = m.tetherAnchor[k] * 3;
        const dx = p[oi] - p[oj];
        const dy = p[oi + 1] - p[oj + 1];
        const dz = p[oi + 2] - p[oj + 2];
        const d2 = dx * dx + dy * dy + dz * dz;
        const L = m.tetherLength[k];
        if (d2 <= L * L) continue;
        const f = L / Math.sqrt(d2);
        p[oi] = p[oj] + f * dx;
        p[oi + 1] = p[oj + 1] + f * dy;
        p[oi + 2] = p[oj + 2] + f * dz;
      }
      for (let c = 0; c < C; c++) {
        for (let d = 0; d < 7; d++) caps[c * 7 + d] = caps0[c * 7 + d] + a * (caps1[c * 7 + d] - caps0[c * 7 + d]);
        const ex = caps[c * 7 + 3] - caps[c * 7];
        const ey = caps[c * 7 + 4] - caps[c * 7 + 1];
        const ez = caps[c * 7 + 5] - caps[c * 7 + 2];
        const rb = 0.5 * Math.sqrt(ex * ex + ey * ey + ez * ez) + caps[c * 7 + 6] + margin;
        sphere[c * 4] = caps[c * 7] + 0.5 * ex;
        sphere[c * 4 + 1] = caps[c * 7 + 1] + 0.5 * ey;
        sphere[c * 4 + 2] = caps[c * 7 + 2] + 0.5 * ez;
        sphere[c * 4 + 3] = rb * rb;
      }
      for (let i = 0; i < V; i++) {
        hit[i] = 0;
        if (w[i] === 0.0) continue;
        const o = i * 3;
        let m0 = cand[2 * i], m1 = cand[2 * i + 1];
        if (cull) {
          const ux = p[o] - xs[o], uy = p[o + 1] - xs[o + 1], uz = p[o + 2] - xs[o + 2];
          if (ux * ux + uy * uy + uz * uz > slack2) { m0 = full[2 * i]; m1 = full[2 * i + 1]; }
        }
        // up to COLLISION_PASSES passes, while a pass moved the vertex (the crook of an elbow)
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
            const ax = caps[c * 7], ay = caps[c * 7 + 1], az = caps[c * 7 + 2];
            const bx = caps[c * 7 + 3] - ax;
            const by = caps[c * 7 + 4] - ay;
            const bz = caps[c * 7 + 5] - az;
            const r = caps[c * 7 + 6] + margin;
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
            if (d2 >= r * r || d2 < 1e-24) continue;
            const f = r / Math.sqrt(d2);
            p[o] = ax + t * bx + f * dx;
            p[o + 1] = ay + t * by + f * dy;
            p[o + 2] = az + t * bz + f * dz;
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
      for (let i = 0; i < V; i++) {
        const o = i * 3;
        for (let d = 0; d < 3; d++) {
          v[o + d] = (p[o + d] - x[o + d]) * invH;
          x[o + d] = p[o + d];
        }
        if (hit[i] === 1) for (let d = 0; d < 3; d++) v[o + d] = v[o + d] * keep;
      }
    }
    this.pins = Float64Array.from(pins1);
    this.caps = Float64Array.from(caps1);
  }
}
