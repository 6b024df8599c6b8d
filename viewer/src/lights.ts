// Light sets of the bundle (docs/formats/lights.md) -> the BTF shader's uniforms and the
// three.js lights that light the rest of the stage (docs/viewer.md, "Lights").
//
// BTF costume: every light of the static set, the dynamic bonfire frames and the near-field
// fires, summed per pixel (eq. (2)-(4)). Stage (three.js MeshStandardMaterial):
//  - the static set's strongest light (the key sky light) as a shadow-casting DirectionalLight,
//  - the other static lights and the SH correction folded into a LightProbe (order-2 SH
//    irradiance of the directional lights: an approximation for the stage only),
//  - the two strongest fires as shadow-casting SpotLights (PCSS), the others PointLights,
//  - in "paper" fire mode the 20-frame dynamic lights go into the LightProbe instead.
import * as THREE from 'three';
import { BundleError } from './errors';
import { req, vec3 } from './fetching';
import { flickerAt, type FlickerSignal } from './flicker';
import { foldWeakStatic } from './lightCull';
import { blendSets, skyBlend, type SkyBlend } from './sky';

export const MAX_STATIC = 64;
export const MAX_DYN = 32;
export const MAX_FIRES = 8;
/** A light below this fraction of a pixel's total irradiance is shaded diffuse-only by the
 *  BTF shader (its lobes fade in up to twice the fraction): docs/viewer.md "Shader cost". */
export const SPEC_CULL = 0.02;
/** A static light below this fraction of the irradiance at the stage centre joins the SH
 *  correction for the BTF shader (lightCull.ts). */
export const STATIC_FOLD = 0.01;
const lumOf = (v: THREE.Vector3) => 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;

export interface DirLight { dir: THREE.Vector3; E: THREE.Vector3; spread: number; kind: string }
export interface LightSetData { lights: DirLight[]; sh: THREE.Vector3[] | null; units: string }
export interface SkyFrame { t: number; set: LightSetData; timeLocal: string }
export interface Fire {
  name: string; position: THREE.Vector3; intensity: THREE.Vector3; radius: number;
  flameHeight: number; basketDiameter: number; puffHz: number; signal: FlickerSignal;
}
export interface FireData {
  seed: number; fires: Fire[];
  frames: { n: number; rateHz: number; lights: { fire: number; dir: THREE.Vector3; spread: number }[]; irradiance: THREE.Vector3[][] } | null;
}

export function parseLightSet(j: any, part: string): LightSetData {
  if (j?.format !== 'takigi.lightset') throw new BundleError(part, `format is ${JSON.stringify(j?.format)}, expected "takigi.lightset"`);
  if (j.version > 1) throw new BundleError(part, `version ${j.version} is newer than this viewer reads (1)`);
  const lights = req<any[]>(j, 'lights', part, 'array').map((l, i) => {
    const p = `${part}: lights[${i}]`;
    const d = new THREE.Vector3(...vec3(l, 'direction', p));
    if (Math.abs(d.length() - 1) > 1e-3) throw new BundleError(p, `direction must be a unit vector, has length ${d.length().toFixed(4)}`);
    return { dir: d.normalize(), E: new THREE.Vector3(...vec3(l, 'irradiance', p)), spread: Number(l.spread_rad ?? 0), kind: String(l.kind ?? 'region') };
  });
  if (lights.length > MAX_STATIC) throw new BundleError(part, `${lights.length} lights; the viewer takes at most ${MAX_STATIC}`);
  let sh: THREE.Vector3[] | null = null;
  if (Array.isArray(j.sh9_diffuse_correction)) {
    if (j.sh9_diffuse_correction.length !== 9) throw new BundleError(part, 'sh9_diffuse_correction must have 9 RGB rows');
    sh = j.sh9_diffuse_correction.map((r: number[]) => new THREE.Vector3(r[0], r[1], r[2]));
  }
  return { lights, sh, units: String(j.units ?? 'relative') };
}

export function parseStatic(j: any, part: string): { set: LightSetData | null; sky: SkyFrame[] | null } {
  if (j?.format === 'takigi.lightset') return { set: parseLightSet(j, part), sky: null };
  if (j?.format === 'takigi.skyseries') {
    if (j.version > 1) throw new BundleError(part, `version ${j.version} is newer than this viewer reads (1)`);
    const frames = req<any[]>(j, 'frames', part, 'array').map((f, i) => ({
      t: Number(f.t_s ?? 0), timeLocal: String(f.time_local ?? ''), set: parseLightSet(f.lightset, `${part}: frames[${i}].lightset`) }));
    if (!frames.length) throw new BundleError(part, 'has no frames');
    return { set: null, sky: frames };
  }
  throw new BundleError(part, `format is ${JSON.stringify(j?.format)}, expected "takigi.lightset" or "takigi.skyseries"`);
}

export function parseFire(j: any, part: string): FireData {
  if (j?.format !== 'takigi.fire') throw new BundleError(part, `format is ${JSON.stringify(j?.format)}, expected "takigi.fire"`);
  if (j.version > 1) throw new BundleError(part, `version ${j.version} is newer than this viewer reads (1)`);
  const rate = req<number>(j, 'sample_rate_hz', part, 'number');
  const loop = req<number>(j, 'loop_s', part, 'number');
  const fires = req<any[]>(j, 'fires', part, 'array').map((f, i) => {
    const p = `${part}: fires[${i}]`;
    const sig = req<number[]>(f, 'signal', p, 'array');
    if (sig.length < 2 || !sig.every((x) => typeof x === 'number' && x >= 0)) throw new BundleError(p, 'signal must be >= 2 non-negative numbers');
    if (j.n_samples !== undefined && sig.length !== j.n_samples) throw new BundleError(p, `signal has ${sig.length} samples, n_samples says ${j.n_samples}`);
    return {
      name: String(f.name ?? `fire${i}`), position: new THREE.Vector3(...vec3(f, 'position_m', p)),
      intensity: new THREE.Vector3(...vec3(f, 'intensity_w_sr', p)), radius: Number(f.sphere_radius_m ?? 0.2),
      flameHeight: Number(f.flame_height_m ?? 0.8), basketDiameter: Number(f.basket_diameter_m ?? 0.5),
      puffHz: Number(f.puffing_hz ?? 2.0), signal: { sampleRateHz: rate, loopS: loop, samples: Float64Array.from(sig) },
    };
  });
  if (fires.length > MAX_FIRES) throw new BundleError(part, `${fires.length} fires; the viewer takes at most ${MAX_FIRES}`);
  let frames: FireData['frames'] = null;
  const pf = j.panorama_frames;
  if (pf) {
    const p = `${part}: panorama_frames`;
    const lights = req<any[]>(pf, 'lights', p, 'array').map((l, i) => ({
      fire: Number(l.fire ?? 0), dir: new THREE.Vector3(...vec3(l, 'direction', `${p}: lights[${i}]`)).normalize(), spread: Number(l.spread_rad ?? 0) }));
    const irr = req<any[]>(pf, 'irradiance', p, 'array').map((fr: number[][], k) => {
      if (!Array.isArray(fr) || fr.length !== lights.length) throw new BundleError(`${p}: irradiance[${k}]`, `must have ${lights.length} RGB rows`);
      return fr.map((r) => new THREE.Vector3(r[0], r[1], r[2]));
    });
    if (lights.length > MAX_DYN) throw new BundleError(p, `${lights.length} lights; the viewer takes at most ${MAX_DYN}`);
    frames = { n: irr.length, rateHz: req<number>(pf, 'frame_rate_hz', p, 'number'), lights, irradiance: irr };
  }
  return { seed: Number(j.seed ?? 0), fires, frames };
}

export type StaticMode = 'panorama' | 'sky';
export type FireMode = 'near_field' | 'paper_frames' | 'off';

export interface LightState {
  staticMode: StaticMode; fireMode: FireMode; staticScale: number; fireScale: number;
  /** Sky time (s into the series) = skyStart + skyRate x the viewer clock, clamped to the
   *  series: the sky runs on the one clock of the performance, flicker and flames. skyTime is
   *  derived from them in update(t). */
  skyTime: number; skyStart: number; skyRate: number;
}

const Y = [
  (d: THREE.Vector3) => 0.282095, (d: THREE.Vector3) => 0.488603 * d.y, (d: THREE.Vector3) => 0.488603 * d.z,
  (d: THREE.Vector3) => 0.488603 * d.x, (d: THREE.Vector3) => 1.092548 * d.x * d.y, (d: THREE.Vector3) => 1.092548 * d.y * d.z,
  (d: THREE.Vector3) => 0.315392 * (3 * d.z * d.z - 1), (d: THREE.Vector3) => 1.092548 * d.x * d.z,
  (d: THREE.Vector3) => 0.546274 * (d.x * d.x - d.y * d.y),
];

/** Radiance SH (three.js order/basis) of directional lights: c_lm = sum_i E_i Y_lm(omega_i). */
function shOfLights(sh: THREE.SphericalHarmonics3, lights: { dir: THREE.Vector3; E: THREE.Vector3 }[], scale = 1): void {
  for (const l of lights) for (let k = 0; k < 9; k++) sh.coefficients[k].addScaledVector(l.E, Y[k](l.dir) * scale);
}

/** The BTF shader's light uniforms (btf_lights.glsl), zeroed. Shared by reference with
 *  every BTF material, so one LightRig.update() sets them all. */
export function makeLightUniforms() {
  const V = (n: number) => ({ value: Array.from({ length: n }, () => new THREE.Vector3()) });
  const F = (n: number) => ({ value: new Array<number>(n).fill(0) });
  return {
    uStaticDir: V(MAX_STATIC), uStaticE: V(MAX_STATIC), uStaticSpread: F(MAX_STATIC), uNumStatic: { value: 0 },
    uBtfKeyLight: { value: -1 }, uStaticSH: V(9),
    uDynDir: V(MAX_DYN), uDynE: V(MAX_DYN), uDynSpread: F(MAX_DYN), uNumDyn: { value: 0 },
    uFirePos: V(MAX_FIRES), uFireI: V(MAX_FIRES), uFireRadius: F(MAX_FIRES), uNumFires: { value: 0 },
    // specular cull (btf_lights.glsl, docs/viewer.md "Shader cost"): the fraction, and the
    // luminance sum of the static and dynamic lights (set in LightRig.update)
    uBtfCull: { value: SPEC_CULL }, uLumStaticDyn: { value: 0 },
    // per-draw fold of weak static lights into the SH (lightCull.ts; not a GLSL uniform)
    uBtfStaticFold: { value: STATIC_FOLD },
  };
}

/** Everything that lights the scene at a time t. */
export class LightRig {
  state: LightState;
  /** The series' last frame time (s): night. */
  readonly skyEnd: number;
  readonly key = new THREE.DirectionalLight(0xffffff, 0);
  readonly probe = new THREE.LightProbe();
  readonly fireLights: (THREE.SpotLight | THREE.PointLight)[] = [];
  readonly group = new THREE.Group();
  /** The BTF shader's light uniforms (shared by reference with every BTF material). */
  readonly uniforms = makeLightUniforms();
  /** Fires ordered strongest first: the first two cast (PCSS) shadows. */
  readonly fireOrder: number[];

  constructor(public panorama: LightSetData | null, public sky: SkyFrame[] | null, public fire: FireData, stageCenter: THREE.Vector3) {
    if (!panorama && !sky) throw new BundleError('lights.static', 'no static light set');
    // A sky series starts at its last frame: night, when the bonfires carry the scene
    // (Takigi Noh's moment); the panel's sky time goes back to dusk.
    const skyEnd = sky && sky.length ? Math.max(...sky.map((f) => f.t)) : 0;
    this.skyEnd = skyEnd;
    this.state = { staticMode: panorama ? 'panorama' : 'sky', fireMode: 'near_field', skyTime: skyEnd, skyStart: skyEnd, skyRate: 1,
                   staticScale: 1, fireScale: 1 };
    const lum = (v: THREE.Vector3) => 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;
    this.fireOrder = fire.fires.map((_, i) => i).sort((a, b) => lum(fire.fires[b].intensity) - lum(fire.fires[a].intensity));
    // Key sky light: a shadow-casting directional light covering the stage (+-9 m).
    this.key.castShadow = true;
    this.key.shadow.mapSize.set(1024, 1024);
    const c = this.key.shadow.camera as THREE.OrthographicCamera;
    c.left = -9; c.right = 9; c.top = 9; c.bottom = -9; c.near = 0.5; c.far = 60;
    this.key.shadow.bias = -0.0005;
    this.key.target.position.copy(stageCenter);
    this.group.add(this.key, this.key.target, this.probe);
    // Fires: shadow-casting spot lights first (three.js orders shadow casters first, and
    // the BTF shader reads spot shadows 0 and 1 as fires fireOrder[0], fireOrder[1]).
    this.fireOrder.forEach((fi, rank) => {
      const f = fire.fires[fi];
      let light: THREE.SpotLight | THREE.PointLight;
      if (rank < 2) {
        // A spot light only so its shadow map is one 2D map (PCSS); the wide cone (81 deg
        // half-angle) with a soft edge (penumbra 0.4) stands in for the sphere light's
        // all-round emission on the glTF stage (approximation: the ground far outside the
        // cone gets less of this fire than a point light would give; the BTF sums are exact).
        const s = new THREE.SpotLight(0xffffff, 0, 0, Math.PI * 0.45, 0.4, 2);
        s.castShadow = true;
        s.shadow.mapSize.set(2048, 2048);
        s.shadow.camera.near = 0.25; s.shadow.camera.far = 40;  // = TAKIGI_SPOT_NEAR/FAR (pcss.glsl)
        s.shadow.bias = -0.0008;
        s.target.position.copy(stageCenter);
        // PCSS light size (pcss.glsl): sphere radius / (2 tan(fov/2)), fov = 2 * angle
        s.shadow.radius = f.radius / (2 * Math.tan(s.angle));
        this.group.add(s.target);
        light = s;
      } else {
        light = new THREE.PointLight(0xffffff, 0, 0, 2);
      }
      light.position.copy(f.position);
      this.group.add(light);
      this.fireLights.push(light);
    });
  }

  /** The last sky frame at or before the sky time (the light in force is the blend of it and
   *  the next one: skyBlendNow, staticSet). */
  skyFrame(): SkyFrame | null {
    const sky = this.sky ?? [];
    if (!sky.length) return null;
    let best = sky[0];
    for (const f of sky) if (f.t <= this.state.skyTime) best = f;
    return best;
  }

  /** The two sky frames around the sky time and the weight of the later one (sky.ts). */
  skyBlendNow(): SkyBlend | null {
    return this.sky && this.sky.length ? skyBlend(this.sky, this.state.skyTime) : null;
  }

  private blendCache: { key: string; set: LightSetData } | null = null;

  /** The static light set in force at the current state: under a sky series the cross-fade of
   *  the two frames around the sky time (lights.md: light i of consecutive frames is not the
   *  same region, so their contributions are summed with weights, directions never interpolated). */
  staticSet(): LightSetData {
    if (this.state.staticMode === 'panorama' && this.panorama) return this.panorama;
    const b = this.skyBlendNow();
    if (!b) return this.panorama!;
    const key = `${b.i0}:${b.i1}:${b.f}`;
    if (this.blendCache?.key !== key) this.blendCache = { key, set: blendSets(this.sky![b.i0].set, this.sky![b.i1].set, b.f) };
    return this.blendCache.set;
  }

  /** Set every uniform and three.js light for viewer time t (seconds). */
  /** The sky time at viewer clock t (state.skyStart + skyRate t, within the series). */
  skyTimeAt(t: number): number {
    const st = this.state;
    return Math.min(Math.max(st.skyStart + st.skyRate * t, 0), this.skyEnd);
  }

  update(t: number): void {
    const u = this.uniforms;
    const st = this.state;
    st.skyTime = this.skyTimeAt(t);
    const set = this.staticSet();
    const n = set.lights.length;
    let key = -1, keyLum = -1;
    set.lights.forEach((l, i) => {
      u.uStaticDir.value[i].copy(l.dir);
      u.uStaticE.value[i].copy(l.E).multiplyScalar(st.staticScale);
      u.uStaticSpread.value[i] = l.spread;
      const lum = 0.2126 * l.E.x + 0.7152 * l.E.y + 0.0722 * l.E.z;
      if (l.dir.y > 0 && lum > keyLum) { keyLum = lum; key = i; }
    });
    u.uNumStatic.value = n;
    u.uBtfKeyLight.value = key;
    for (let k = 0; k < 9; k++) u.uStaticSH.value[k].set(0, 0, 0);
    if (set.sh) for (let k = 0; k < 9; k++) u.uStaticSH.value[k].copy(set.sh[k]).multiplyScalar(st.staticScale);
    // three.js lights for the stage
    const probeSH = this.probe.sh;
    probeSH.zero();
    if (set.sh) for (let k = 0; k < 9; k++) probeSH.coefficients[k].addScaledVector(set.sh[k], st.staticScale);
    shOfLights(probeSH, set.lights.filter((_, i) => i !== key), st.staticScale);
    if (key >= 0) {
      const kl = set.lights[key];
      const E = kl.E.clone().multiplyScalar(st.staticScale);
      const m = Math.max(E.x, E.y, E.z, 1e-12);
      this.key.color.setRGB(E.x / m, E.y / m, E.z / m, THREE.LinearSRGBColorSpace);
      this.key.intensity = m;       // three.js: directional intensity = irradiance at normal incidence
      this.key.position.copy(this.key.target.position).addScaledVector(kl.dir, 25);
      // PCSS light size for the directional key (pcss.glsl): depth range * tan(spread) / width
      const cam = this.key.shadow.camera as THREE.OrthographicCamera;
      this.key.shadow.radius = (cam.far - cam.near) * Math.tan(Math.max(kl.spread, 0.004)) / (cam.right - cam.left);
    } else this.key.intensity = 0;
    // dynamic bonfire frames (the paper's 20-frame panorama form)
    const fr = this.fire.frames;
    if (st.fireMode === 'paper_frames' && fr) {
      const period = fr.n / fr.rateHz;
      const x = (((t % period) + period) % period) * fr.rateHz;
      const i0 = Math.floor(x) % fr.n, i1 = (i0 + 1) % fr.n, f = x - Math.floor(x);
      fr.lights.forEach((l, i) => {
        u.uDynDir.value[i].copy(l.dir);
        u.uDynSpread.value[i] = l.spread;
        // light identity is fixed across frames (lights.md), so irradiances interpolate
        u.uDynE.value[i].copy(fr.irradiance[i0][i]).multiplyScalar(1 - f).addScaledVector(fr.irradiance[i1][i], f).multiplyScalar(st.fireScale);
      });
      u.uNumDyn.value = fr.lights.length;
      shOfLights(probeSH, fr.lights.map((l, i) => ({ dir: l.dir, E: u.uDynE.value[i] })));
    } else u.uNumDyn.value = 0;
    // the lights every pixel shares, for the specular cull's total (btf_lights.glsl)
    let lumSD = 0;
    for (let i = 0; i < n; i++) lumSD += lumOf(u.uStaticE.value[i]);
    for (let i = 0; i < u.uNumDyn.value; i++) lumSD += lumOf(u.uDynE.value[i]);
    u.uLumStaticDyn.value = lumSD;
    // near-field fires
    const near = st.fireMode === 'near_field';
    u.uNumFires.value = near ? this.fire.fires.length : 0;
    this.fireOrder.forEach((fi, rank) => {
      const f = this.fire.fires[fi];
      const s = flickerAt(f.signal, t) * st.fireScale;
      u.uFirePos.value[rank].copy(f.position);
      u.uFireI.value[rank].copy(f.intensity).multiplyScalar(s);
      u.uFireRadius.value[rank] = f.radius;
      const light = this.fireLights[rank];
      const m = Math.max(f.intensity.x, f.intensity.y, f.intensity.z, 1e-12);
      light.color.setRGB(f.intensity.x / m, f.intensity.y / m, f.intensity.z / m, THREE.LinearSRGBColorSpace);
      light.intensity = near ? m * s : 0;   // three.js point/spot intensity = radiant intensity (decay 2: E = I / d^2)
      light.visible = near;
    });
    // BTF shader: weak static lights join the SH (after the fires are set: they count)
    foldWeakStatic(u, this.key.target.position, u.uBtfStaticFold.value);
  }

  /** The flicker s(t) of fire i (bundle order), for the flames. */
  signal(i: number, t: number): number { return flickerAt(this.fire.fires[i].signal, t); }
}
