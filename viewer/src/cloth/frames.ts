// Normals and weft tangents of the deformed cloth mesh, for the main thread (cloth/live.ts)
// and the step's worker (cloth/worker.ts): takigi.cloth.frames' rule (docs/cloth.md, "BTF frames").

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
