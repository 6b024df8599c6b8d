// The N-screen exhibit (docs/exhibit.md): a layout of physical screens in the bundle's world
// frame, each page drawing the off-axis projection of its own rectangle from the eye
// (Kooima 2008; three.js CameraUtils.frameCorners), on the server's shared clock.
//
// The checks mirror src/takigi/view/exhibit_layout.py (`check_layout`): the same tolerances,
// so a layout the CLI refuses is refused here too, naming the screen.
import * as THREE from 'three';
import { frameCorners } from 'three/addons/utils/CameraUtils.js';

export interface ScreenRect { name: string; bl: THREE.Vector3; br: THREE.Vector3; tl: THREE.Vector3; pixels: [number, number] }
export interface Layout { eye: THREE.Vector3; screens: ScreenRect[] }

const MIN_EDGE_M = 1e-3, MAX_COS = 1.75e-3, ASPECT_TOL = 0.01, MIN_EYE_DIST_M = 1e-3, OVERLAP_FRAC = 1e-6;

export class LayoutError extends Error {
  constructor(where: string, reason: string) { super(`layout: ${where}: ${reason}`); this.name = 'LayoutError'; }
}

function vec3(v: unknown, where: string): THREE.Vector3 {
  if (!Array.isArray(v) || v.length !== 3 || !v.every((x) => typeof x === 'number' && Number.isFinite(x))) throw new LayoutError(where, 'must be [x, y, z] in metres');
  return new THREE.Vector3(v[0], v[1], v[2]);
}

/** A checked Layout from the layout file's JSON (takigi.exhibit_layout). */
export function parseLayout(doc: any): Layout {
  if (!doc || typeof doc !== 'object') throw new LayoutError('file', 'must be a JSON object with "eye" and "screens"');
  const eye = vec3(doc.eye, 'eye');
  if (!Array.isArray(doc.screens) || !doc.screens.length) throw new LayoutError('screens', 'must be a non-empty list of screens');
  const names = new Set<string>();
  const screens: ScreenRect[] = doc.screens.map((s: any, i: number) => {
    const name = String(s?.name ?? '');
    if (!/^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$/.test(name)) throw new LayoutError(`screens[${i}]`, `name ${JSON.stringify(s?.name)} must be 1-64 letters, digits, '_', '.', '-'`);
    const w = `screen "${name}"`;
    if (names.has(name)) throw new LayoutError(w, 'two screens have this name');
    names.add(name);
    const px = s.pixels;
    if (!Array.isArray(px) || px.length !== 2 || !px.every((x: unknown) => Number.isInteger(x) && (x as number) >= 16 && (x as number) <= 8192)) throw new LayoutError(w, 'pixels must be [width, height], integers in 16..8192');
    return { name, bl: vec3(s.bottom_left, `${w}: bottom_left`), br: vec3(s.bottom_right, `${w}: bottom_right`), tl: vec3(s.top_left, `${w}: top_left`), pixels: [px[0], px[1]] };
  });
  const layout = { eye, screens };
  checkLayout(layout);
  return layout;
}

const normalOf = (s: ScreenRect) => new THREE.Vector3().subVectors(s.br, s.bl).cross(new THREE.Vector3().subVectors(s.tl, s.bl)).normalize();

/** Degenerate, non-rectangular, non-square pixels, eye on the plane or behind: LayoutError naming the screen. */
export function checkScreen(s: ScreenRect, eye: THREE.Vector3): void {
  const w = `screen "${s.name}"`;
  const r = new THREE.Vector3().subVectors(s.br, s.bl), u = new THREE.Vector3().subVectors(s.tl, s.bl);
  const W = r.length(), H = u.length();
  if (W < MIN_EDGE_M || H < MIN_EDGE_M) throw new LayoutError(w, `degenerate rectangle: ${W.toPrecision(4)} x ${H.toPrecision(4)} m`);
  const cos = r.dot(u) / (W * H);
  if (Math.abs(cos) > 1 - 1e-9) throw new LayoutError(w, 'degenerate rectangle: its two edges are parallel');
  if (Math.abs(cos) > MAX_COS) throw new LayoutError(w, `not a rectangle: the corner at bottom_left is ${THREE.MathUtils.radToDeg(Math.acos(cos)).toFixed(2)} degrees`);
  if (Math.abs((s.pixels[0] / s.pixels[1]) / (W / H) - 1) > ASPECT_TOL) throw new LayoutError(w, `pixels ${s.pixels[0]}x${s.pixels[1]} do not match the rectangle's aspect ${(W / H).toFixed(4)}`);
  const d = new THREE.Vector3().subVectors(eye, s.bl).dot(normalOf(s));
  if (Math.abs(d) < MIN_EYE_DIST_M) throw new LayoutError(w, 'the eye is on the screen\'s plane');
  if (d < 0) throw new LayoutError(w, 'the eye is behind the screen (its front, right x up, faces away)');
}

type V2 = [number, number];
const area2 = (p: V2[]) => p.length < 3 ? 0 : 0.5 * Math.abs(p.reduce((a, q, i) => { const n = p[(i + 1) % p.length]; return a + q[0] * n[1] - n[0] * q[1]; }, 0));

/** Area on a's plane that rays from the eye through b's interior also cross (exhibit_layout.overlap_area). */
export function overlapArea(a: ScreenRect, b: ScreenRect, eye: THREE.Vector3): number {
  const n = normalOf(a);
  const dist = new THREE.Vector3().subVectors(eye, a.bl).dot(n);
  const c = -n.dot(eye) + 1e-9 * dist;
  const corners = [b.bl, b.br, new THREE.Vector3().subVectors(b.tl, b.bl).add(b.br), b.tl];
  let poly: THREE.Vector3[] = [];
  corners.forEach((p, i) => {                       // keep directions heading towards a's plane
    const q = corners[(i + 1) % 4];
    const dp = -n.dot(p) - c, dq = -n.dot(q) - c;
    if (dp >= 0) poly.push(p);
    if ((dp >= 0) !== (dq >= 0)) poly.push(new THREE.Vector3().subVectors(q, p).multiplyScalar(dp / (dp - dq)).add(p));
  });
  if (poly.length < 3) return 0;
  const ur = new THREE.Vector3().subVectors(a.br, a.bl).normalize(), uu = new THREE.Vector3().subVectors(a.tl, a.bl).normalize();
  let proj: V2[] = poly.map((p) => {
    const d = new THREE.Vector3().subVectors(p, eye);
    const x = d.multiplyScalar(dist / -d.dot(n)).add(eye).sub(a.bl);
    return [x.dot(ur), x.dot(uu)];
  });
  const signed = proj.reduce((s, q, i) => { const m = proj[(i + 1) % proj.length]; return s + q[0] * m[1] - m[0] * q[1]; }, 0);
  if (signed < 0) proj = proj.reverse();
  const W = a.bl.distanceTo(a.br), H = a.bl.distanceTo(a.tl);
  const rect: V2[] = [[0, 0], [W, 0], [W, H], [0, H]];
  let out = proj;
  for (let i = 0; i < 4 && out.length >= 3; i++) {
    const A = rect[i], B = rect[(i + 1) % 4], e: V2 = [B[0] - A[0], B[1] - A[1]];
    const side = (p: V2) => e[0] * (p[1] - A[1]) - e[1] * (p[0] - A[0]);
    const next: V2[] = [];
    out.forEach((p, k) => {
      const q = out[(k + 1) % out.length], sp = side(p), sq = side(q);
      if (sp >= 0) next.push(p);
      if ((sp >= 0) !== (sq >= 0)) { const f = sp / (sp - sq); next.push([p[0] + (q[0] - p[0]) * f, p[1] + (q[1] - p[1]) * f]); }
    });
    out = next;
  }
  return area2(out);
}

export function checkLayout(l: Layout): void {
  for (const s of l.screens) checkScreen(s, l.eye);
  for (let i = 0; i < l.screens.length; i++) for (let j = i + 1; j < l.screens.length; j++) {
    const a = l.screens[i], b = l.screens[j];
    const area = Math.max(overlapArea(a, b, l.eye), overlapArea(b, a, l.eye));
    const small = Math.min(...[a, b].map((s) => new THREE.Vector3().subVectors(s.br, s.bl).cross(new THREE.Vector3().subVectors(s.tl, s.bl)).length()));
    if (area > OVERLAP_FRAC * small) throw new LayoutError(`screen "${a.name}"`, `overlaps screen "${b.name}" as seen from the eye`);
  }
}

/** Put `camera` at the eye with the off-axis projection of screen `s` (do not call
 *  updateProjectionMatrix afterwards: frameCorners sets the matrix itself). */
export function applyScreen(camera: THREE.PerspectiveCamera, layout: Layout, s: ScreenRect): void {
  camera.position.copy(layout.eye);
  camera.near = Math.min(0.05, 0.5 * Math.abs(new THREE.Vector3().subVectors(layout.eye, s.bl).dot(normalOf(s))));
  camera.aspect = s.pixels[0] / s.pixels[1];
  frameCorners(camera, s.bl, s.br, s.tl, false);
  camera.updateMatrixWorld(true);
}

/** The server's clock (takigi.view.exhibit.ExhibitClock) as seen from this page: the offset
 *  of the server's wall clock from this page's, from the request with the shortest round trip
 *  of `samples` (Cristian 1989; error <= rtt / 2). `skewMs` (?clock_skew_ms=, tests only)
 *  shifts this page's own clock, as a machine whose clock is wrong would. */
export class SharedClock {
  offsetMs = 0; rttMs = Infinity; epochMs = 0; t0 = 0; speed = 1; loop = true;
  constructor(readonly url: string, readonly skewMs = 0) {}
  localMs(): number { return performance.timeOrigin + performance.now() + this.skewMs; }
  async sync(samples = 6): Promise<void> {
    for (let i = 0; i < samples; i++) {
      const sent = this.localMs();
      const r = await fetch(this.url, { cache: 'no-store' });
      if (!r.ok) throw new Error(`exhibit clock ${this.url}: HTTP ${r.status}; start the page from \`takigi exhibit\``);
      const j = await r.json();
      const got = this.localMs();
      if (got - sent <= this.rttMs) { this.rttMs = got - sent; this.offsetMs = j.server_ms - (sent + got) / 2; }
      this.epochMs = j.epoch_ms; this.t0 = j.t0; this.speed = j.speed; this.loop = j.loop;
    }
  }
  serverMs(): number { return this.localMs() + this.offsetMs; }
  /** Performance time at server time `serverMs` (wrapped by `duration` when the clock loops). */
  timeAt(serverMs: number, duration: number): number {
    const t = this.t0 + this.speed * (serverMs - this.epochMs) / 1000;
    if (this.loop && duration > 0) return ((t % duration) + duration) % duration;
    return Math.max(t, 0);
  }
}

/** What a screen page reports (GET exhibit/report): its time, the server instant it drew, the
 *  flicker sample index and the performer's Hips. */
export function reportUrl(base: string, screen: string, fields: Record<string, number | string>): string {
  const q = new URLSearchParams({ screen, ...Object.fromEntries(Object.entries(fields).map(([k, v]) => [k, String(v)])) });
  return `${base}?${q}`;
}

export async function loadLayout(url: string): Promise<Layout> {
  const r = await fetch(url, { cache: 'no-store' });
  if (!r.ok) throw new LayoutError(url, `HTTP ${r.status}: ${(await r.text()).slice(0, 300)}`);
  let doc: unknown;
  try { doc = await r.json(); } catch (e) { throw new LayoutError(url, `not valid JSON (${String(e)})`); }
  return parseLayout(doc);
}
