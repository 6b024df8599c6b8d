// A continuous sky (docs/lighting.md "A continuous sky", docs/formats/lights.md section 2):
// the two sky frames around the sky time mixed with one weight for the light sets, the SH
// correction and the background panorama (so light and background are one sky state), the
// bright stars turned about the celestial pole by the sky time, and the moon with its phase.
import * as THREE from 'three';
import { BundleError } from './errors';
import { fetchBytes, req, vec3, type FileCheck } from './fetching';
import { EXRLoader } from 'three/addons/loaders/EXRLoader.js';
import type { LightSetData, SkyFrame } from './lights';

const lum = (r: number, g: number, b: number) => 0.2126 * r + 0.7152 * g + 0.0722 * b;

/** Where the sky time falls: frames i0 and i1 (= i0 + 1, or i0 at the ends) and the weight f of i1. */
export interface SkyBlend { i0: number; i1: number; f: number }

export function skyBlend(frames: { t: number }[], s: number): SkyBlend {
  const n = frames.length;
  if (n === 1 || s <= frames[0].t) return { i0: 0, i1: 0, f: 0 };
  if (s >= frames[n - 1].t) return { i0: n - 1, i1: n - 1, f: 0 };
  let i0 = 0;
  while (i0 + 1 < n && frames[i0 + 1].t <= s) i0++;
  const t0 = frames[i0].t, t1 = frames[i0 + 1].t;
  return { i0, i1: i0 + 1, f: t1 > t0 ? (s - t0) / (t1 - t0) : 0 };
}

/** The cross-fade of two frames' light sets (lights.md: light i of consecutive frames is not
 *  the same region, so the two sets are summed with weights 1 - f and f; directions are never
 *  interpolated). The SH corrections mix linearly. */
export function blendSets(a: LightSetData, b: LightSetData, f: number): LightSetData {
  if (f <= 0 || a === b) return a;
  if (f >= 1) return b;
  const lights = [
    ...a.lights.map((l) => ({ ...l, E: l.E.clone().multiplyScalar(1 - f) })),
    ...b.lights.map((l) => ({ ...l, E: l.E.clone().multiplyScalar(f) })),
  ];
  let sh: THREE.Vector3[] | null = null;
  if (a.sh || b.sh) sh = Array.from({ length: 9 }, (_, k) => new THREE.Vector3()
    .addScaledVector(a.sh?.[k] ?? new THREE.Vector3(), 1 - f).addScaledVector(b.sh?.[k] ?? new THREE.Vector3(), f));
  return { lights, sh, units: a.units };
}

/** Sun and moon of one frame (skyseries frames[k].sun / .moon). */
export interface SkyBodies { sunDir: THREE.Vector3; moonDir: THREE.Vector3; moonFraction: number; moonRadius: number; moonE: THREE.Vector3 }
export interface SkyStars { pole: THREE.Vector3; rateRadS: number; kExt: number; dirs: Float32Array; E: Float32Array; names: string[] }
export interface SkyPanoramas { width: number; height: number; frames: Float32Array[]; meanUp: number[] }
export interface SkyView { bodies: SkyBodies[]; stars: SkyStars | null; panoramas: SkyPanoramas | null }

/** The skyseries' bodies and stars (the parts lights.ts's parseStatic does not read). */
export function parseSkyExtras(j: any, part: string): { bodies: SkyBodies[]; stars: SkyStars | null } {
  const bodies = (j.frames as any[]).map((f, i) => {
    const p = `${part}: frames[${i}]`;
    const moon = f.moon ?? {};
    return {
      sunDir: new THREE.Vector3(...vec3(req(f, 'sun', p, 'object'), 'direction', `${p}.sun`)).normalize(),
      moonDir: new THREE.Vector3(...vec3(req(f, 'moon', p, 'object'), 'direction', `${p}.moon`)).normalize(),
      moonFraction: Number(moon.illuminated_fraction ?? 0),
      moonRadius: THREE.MathUtils.degToRad(Number(moon.angular_radius_deg ?? 0.259)),
      moonE: Array.isArray(moon.irradiance) ? new THREE.Vector3(...vec3(moon, 'irradiance', `${p}.moon`)) : new THREE.Vector3(),
    };
  });
  let stars: SkyStars | null = null;
  if (j.stars) {
    const p = `${part}: stars`;
    const list = req<any[]>(j.stars, 'stars', p, 'array');
    const dirs = new Float32Array(list.length * 3), E = new Float32Array(list.length * 3);
    list.forEach((s, i) => {
      dirs.set(vec3(s, 'direction', `${p}[${i}]`), 3 * i);
      E.set(vec3(s, 'irradiance', `${p}[${i}]`), 3 * i);
    });
    stars = {
      pole: new THREE.Vector3(...vec3(j.stars, 'pole_direction', p)).normalize(),
      rateRadS: THREE.MathUtils.degToRad(req<number>(j.stars, 'sidereal_rate_deg_s', p, 'number')),
      kExt: Number(j.stars.extinction_mag_per_airmass ?? 0.2), dirs, E, names: list.map((s) => String(s.name)),
    };
  }
  return { bodies, stars };
}

/** bundle.json environment.sky_frames: every frame's panorama, stacked top to bottom in one EXR. */
export async function loadSkyPanoramas(entry: any, url: string, rel: string, check: FileCheck | undefined, nFrames: number): Promise<SkyPanoramas> {
  const part = 'environment.sky_frames';
  const n = req<number>(entry, 'frames', part, 'number'), w = req<number>(entry, 'frame_width', part, 'number'), h = req<number>(entry, 'frame_height', part, 'number');
  if (n !== nFrames) throw new BundleError(rel, `has ${n} frames, the sky series ${nFrames}; rebuild the bundle`);
  const buf = await fetchBytes(url, rel, check);
  let data: any;
  try {
    const loader = new EXRLoader();
    loader.setDataType(THREE.FloatType);
    data = loader.parse(buf as ArrayBuffer);
  } catch (e) {
    throw new BundleError(rel, `is not a readable OpenEXR image (${(e as Error).message})`);
  }
  if (data.width !== w || data.height !== n * h) throw new BundleError(rel, `is ${data.width} x ${data.height}, bundle.json says ${n} frames of ${w} x ${h}`);
  const all = data.data as Float32Array, ch = all.length / (w * n * h);
  // EXRLoader returns the rows bottom first (the texture convention: flipY false); frame k is
  // rows k h .. (k + 1) h - 1 counted from the top of the file
  const frames: Float32Array[] = [], meanUp: number[] = [];
  for (let k = 0; k < n; k++) {
    const fr = new Float32Array(w * h * 4);
    let acc = 0, wsum = 0;
    for (let r = 0; r < h; r++) {
      const srcRow = n * h - 1 - (k * h + r);          // file row k h + r, from the bottom
      const el = Math.PI / 2 - (r + 0.5) * Math.PI / h;   // row r from the top: elevation
      const wRow = Math.cos(el) * Math.sin(el);          // solid angle x cos: the mean over the dome
      for (let c = 0; c < w; c++) {
        const s = (srcRow * w + c) * ch, d = ((h - 1 - r) * w + c) * 4;   // stored bottom-up again
        fr[d] = all[s]; fr[d + 1] = all[s + 1]; fr[d + 2] = all[s + 2]; fr[d + 3] = 1;
        if (el > 0) { acc += wRow * lum(all[s], all[s + 1], all[s + 2]); wsum += wRow; }
      }
    }
    frames.push(fr);
    meanUp.push(wsum > 0 ? acc / wsum : 0);
  }
  return { width: w, height: h, frames, meanUp };
}

const STAR_VS = /* glsl */ `
attribute vec3 aDir;
attribute vec3 aE;
uniform mat3 uRot;
uniform float uPixSr;
uniform float uScale;
uniform float uKext;
varying vec3 vL;
const float SIZE = 2.0;
void main() {
  vec3 d = normalize(uRot * aDir);
  float h = degrees(asin(clamp(d.y, -1.0, 1.0)));
  // Kasten and Young (1989) air mass; extinction 10^(-0.4 k X) (stars.py)
  float X = 1.0 / (sin(radians(max(h, 0.0))) + 0.50572 * pow(max(h + 6.07995, 1e-3), -1.6364));
  float T = h > 0.0 ? pow(10.0, -0.4 * uKext * X) : 0.0;
  vL = aE * T * uScale / (uPixSr * SIZE * SIZE);   // the star's irradiance over SIZE x SIZE pixels
  gl_PointSize = SIZE;
  gl_Position = projectionMatrix * viewMatrix * vec4(cameraPosition + d * 150.0, 1.0);
}`;
const STAR_FS = /* glsl */ `
varying vec3 vL;
void main() {
  gl_FragColor = vec4(vL, 1.0);
  #include <tonemapping_fragment>
  #include <colorspace_fragment>
}`;
const MOON_VS = /* glsl */ `
uniform vec3 uDir;
uniform float uSizePx;
void main() {
  gl_PointSize = uSizePx;
  gl_Position = projectionMatrix * viewMatrix * vec4(cameraPosition + uDir * 150.0, 1.0);
}`;
const MOON_FS = /* glsl */ `
uniform vec3 uL;
uniform vec3 uSun;     // the sun's direction in the sprite's frame (x right, y up, z to the viewer)
void main() {
  vec2 p = vec2(2.0 * gl_PointCoord.x - 1.0, 1.0 - 2.0 * gl_PointCoord.y);
  float r2 = dot(p, p);
  if (r2 > 1.0) discard;
  vec3 n = vec3(p, sqrt(1.0 - r2));
  if (dot(n, uSun) <= 0.0) discard;    // the night side of the moon (earthshine left out)
  gl_FragColor = vec4(uL, 1.0);
  #include <tonemapping_fragment>
  #include <colorspace_fragment>
}`;

/** The sky drawn behind the stage: background panorama (mixed), stars and moon. */
export class SkyBackdrop {
  /** The mixed panorama (equirectangular, half float) ... */
  readonly texture: THREE.DataTexture | null;
  /** ... and the cube map drawn as scene.background: three.js converts an equirectangular
   *  background to a cube once per texture (WebGLEnvironments), so the viewer converts the
   *  mixed panorama itself whenever the sky state changes. */
  readonly cube: THREE.WebGLCubeRenderTarget | null;
  readonly stars: THREE.Points | null = null;
  readonly moon: THREE.Points;
  readonly group = new THREE.Group();
  private readonly pixels: Uint16Array | null;
  private last = '';
  /** Mean luminance of the upper hemisphere (cos-weighted) of the mixed background, W m^-2 sr^-1. */
  meanUp = 0;
  private readonly starMat: THREE.ShaderMaterial | null = null;
  private readonly moonMat: THREE.ShaderMaterial;

  constructor(public view: SkyView, public frames: SkyFrame[]) {
    const pv = view.panoramas;
    this.pixels = pv ? new Uint16Array(pv.width * pv.height * 4) : null;
    if (pv) {
      const tex = new THREE.DataTexture(this.pixels, pv.width, pv.height, THREE.RGBAFormat, THREE.HalfFloatType);
      tex.colorSpace = THREE.LinearSRGBColorSpace;
      tex.flipY = false;      // rows are stored bottom-up (loadSkyPanoramas)
      tex.minFilter = THREE.LinearFilter; tex.magFilter = THREE.LinearFilter; tex.generateMipmaps = false;
      tex.mapping = THREE.EquirectangularReflectionMapping;
      this.texture = tex;
      this.cube = new THREE.WebGLCubeRenderTarget(pv.height, { type: THREE.HalfFloatType });
    } else { this.texture = null; this.cube = null; }
    const st = view.stars;
    if (st) {
      const g = new THREE.BufferGeometry();
      g.setAttribute('aDir', new THREE.BufferAttribute(st.dirs, 3));
      g.setAttribute('aE', new THREE.BufferAttribute(st.E, 3));
      g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(st.dirs.length), 3));
      this.starMat = new THREE.ShaderMaterial({
        name: 'takigi-stars', vertexShader: STAR_VS, fragmentShader: STAR_FS, transparent: true, depthWrite: false,
        blending: THREE.AdditiveBlending, toneMapped: true,
        uniforms: { uRot: { value: new THREE.Matrix3() }, uPixSr: { value: 1e-6 }, uScale: { value: 1 }, uKext: { value: st.kExt } },
      });
      this.stars = new THREE.Points(g, this.starMat);
      this.stars.name = 'stars';
      this.stars.frustumCulled = false;
      this.stars.renderOrder = -1;
      this.stars.onBeforeRender = (r, _s, cam) => { this.starMat!.uniforms.uPixSr.value = pixelSr(r, cam as THREE.PerspectiveCamera); };
      this.group.add(this.stars);
    }
    const mg = new THREE.BufferGeometry();
    mg.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3), 3));
    this.moonMat = new THREE.ShaderMaterial({
      name: 'takigi-moon', vertexShader: MOON_VS, fragmentShader: MOON_FS, transparent: true, depthWrite: false, toneMapped: true,
      uniforms: { uDir: { value: new THREE.Vector3(0, 1, 0) }, uSizePx: { value: 2 }, uL: { value: new THREE.Vector3() }, uSun: { value: new THREE.Vector3(0, 0, 1) } },
    });
    this.moon = new THREE.Points(mg, this.moonMat);
    this.moon.name = 'moon';
    this.moon.frustumCulled = false;
    this.moon.visible = false;
    this.moon.onBeforeRender = (r, _s, cam) => this.placeMoon(r, cam as THREE.PerspectiveCamera);
    this.group.add(this.moon);
  }

  private bodies: { moonDir: THREE.Vector3; sunDir: THREE.Vector3; moonE: THREE.Vector3; moonRadius: number; moonFraction: number } | null = null;

  /** Set the sky state for sky time s (seconds into the series) and blend b. */
  update(renderer: THREE.WebGLRenderer, s: number, b: SkyBlend): void {
    const key = `${b.i0}:${b.i1}:${b.f}`;
    const pv = this.view.panoramas;
    if (pv && this.pixels && key !== this.last) {
      const A = pv.frames[b.i0], B = pv.frames[b.i1], f = b.f, px = this.pixels;
      for (let i = 0; i < A.length; i++) px[i] = THREE.DataUtils.toHalfFloat(A[i] + (B[i] - A[i]) * f);
      this.texture!.needsUpdate = true;
      this.cube!.fromEquirectangularTexture(renderer, this.texture!);
      this.meanUp = pv.meanUp[b.i0] * (1 - f) + pv.meanUp[b.i1] * f;
    }
    this.last = key;
    const st = this.view.stars;
    if (st && this.starMat) this.starMat.uniforms.uRot.value.copy(diurnalRotation(st.pole, -st.rateRadS * s));
    const A = this.view.bodies[b.i0], B = this.view.bodies[b.i1];
    if (A && B) {
      this.bodies = {
        moonDir: A.moonDir.clone().lerp(B.moonDir, b.f).normalize(), sunDir: A.sunDir.clone().lerp(B.sunDir, b.f).normalize(),
        moonE: A.moonE.clone().lerp(B.moonE, b.f), moonRadius: A.moonRadius + (B.moonRadius - A.moonRadius) * b.f,
        moonFraction: A.moonFraction + (B.moonFraction - A.moonFraction) * b.f,
      };
      this.moon.visible = this.bodies.moonDir.y > 0 && lum(this.bodies.moonE.x, this.bodies.moonE.y, this.bodies.moonE.z) > 0;
    }
  }

  /** The scale of the background, stars and moon against the scene's exposure (adaptation.ts). */
  setScale(k: number): void {
    if (this.starMat) this.starMat.uniforms.uScale.value = k;
    this.moonScale = k;
  }
  private moonScale = 1;

  /** Moon sprite: its true angular size (at least 3 pixels, the radiance scaled to keep its
   *  irradiance), the lit side towards the sun. */
  private placeMoon(r: THREE.WebGLRenderer, cam: THREE.PerspectiveCamera): void {
    const m = this.bodies;
    if (!m) return;
    const u = this.moonMat.uniforms;
    u.uDir.value.copy(m.moonDir);
    const pxRad = r.getDrawingBufferSize(new THREE.Vector2()).y / (2 * Math.tan(THREE.MathUtils.degToRad(cam.fov) / 2));
    const diam = 2 * m.moonRadius * pxRad, size = Math.max(3, diam);
    u.uSizePx.value = size;
    const disk = Math.PI * m.moonRadius * m.moonRadius;                 // sr
    const lit = Math.max(m.moonFraction, 0.02);
    const L = m.moonE.clone().multiplyScalar(this.moonScale / (disk * lit) * (diam * diam) / (size * size));
    u.uL.value.copy(L);
    // sun direction in the sprite's frame (view space: x right, y up, z towards the viewer)
    const view = cam.matrixWorldInverse;
    const mv = m.moonDir.clone().transformDirection(view), sv = m.sunDir.clone().transformDirection(view);
    const z = mv.clone().negate();
    const x = new THREE.Vector3(0, 1, 0).cross(z).normalize();
    const y = z.clone().cross(x);
    u.uSun.value.set(sv.dot(x), sv.dot(y), sv.dot(z));
  }
}

/** Solid angle of one pixel at the centre of the view (sr). */
function pixelSr(r: THREE.WebGLRenderer, cam: THREE.PerspectiveCamera): number {
  const h = r.getDrawingBufferSize(new THREE.Vector2()).y;
  const a = 2 * Math.tan(THREE.MathUtils.degToRad(cam.fov) / 2) / h;
  return a * a;
}

/** Rotation by angle a (radians, right-handed) about unit axis k, as a Matrix3 (Rodrigues);
 *  stars.py's rotate_about_pole is the same with a = -omega t. */
export function diurnalRotation(k: THREE.Vector3, a: number): THREE.Matrix3 {
  const c = Math.cos(a), s = Math.sin(a), t = 1 - c;
  const m = new THREE.Matrix3();
  m.set(
    t * k.x * k.x + c, t * k.x * k.y - s * k.z, t * k.x * k.z + s * k.y,
    t * k.x * k.y + s * k.z, t * k.y * k.y + c, t * k.y * k.z - s * k.x,
    t * k.x * k.z - s * k.y, t * k.y * k.z + s * k.x, t * k.z * k.z + c,
  );
  return m;
}
