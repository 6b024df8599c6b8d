// Loading a scene bundle (docs/formats/bundle.md, version 1) with a clear message for
// every missing or malformed part (docs/viewer.md, "Errors").
import * as THREE from 'three';
import { GLTFLoader, type GLTF } from 'three/addons/loaders/GLTFLoader.js';
import { HDRLoader } from 'three/addons/loaders/HDRLoader.js';
import { EXRLoader } from 'three/addons/loaders/EXRLoader.js';
import { BundleError } from './errors';
import { fetchBytes, fetchJson, req, vec3, type FileCheck } from './fetching';
import { loadBtfWeb, type BtfWeb } from './btfAtlas';
import { parseFire, parseStatic, type FireData, type LightSetData, type SkyFrame } from './lights';
import type { PerformanceInfo } from './performance';
import { loadSkyPanoramas, parseSkyExtras, type SkyView } from './sky';
import { loadMusicians, type MusiciansData } from './musicians';

export interface Slot { index: number; name: string; material: string; diffuse: 'btf' | 'pattern'; scale: THREE.Vector2 }
export interface CameraPreset { name: string; position: THREE.Vector3; target: THREE.Vector3; fov: number; near: number; far: number; kind: string; followJoint?: string }
export interface AnalyticMaterial { gltfMaterial: string; model: 'paper' | 'beckmann'; options: Record<string, boolean>; rhoS: THREE.Vector3; sigma: THREE.Vector2; psi: number }
export interface FireSite { name: string; node: string; center: THREE.Vector3; rimHeight: number; diameter: number; fireIndex: number }

export interface Bundle {
  url: string;
  json: any;
  stage: GLTF; performer: GLTF; bonfires: GLTF;
  floorHeight: number;
  fabricMeshes: string[];
  mask: THREE.Texture; pattern: THREE.Texture;
  slots: Slot[];
  btfs: BtfWeb[];                 // in material-set order, only those the slots use
  panorama: LightSetData | null; sky: SkyFrame[] | null; fire: FireData; fireSites: FireSite[];
  background: THREE.DataTexture | null; backgroundExposure: number; backgroundRotate: number;
  /** The sky series' bodies, stars and per-frame panoramas (null: no sky series). */
  skyView: SkyView | null;
  cameras: CameraPreset[]; defaultCamera: string;
  analytic: AnalyticMaterial[];
  seeds: Record<string, number>;
  performance: PerformanceInfo | null;   // bundle.json `performance` (null: none, or an older bundle)
  musicians: MusiciansData | null;       // bundle.json `musicians` (null: --no-musicians, or an older bundle)
}

function resolve(base: string, rel: string, part: string): string {
  if (typeof rel !== 'string' || !rel) throw new BundleError(part, 'path is missing');
  if (rel.startsWith('/') || /^[a-z]+:/i.test(rel) || rel.split('/').includes('..'))
    throw new BundleError(part, `path ${JSON.stringify(rel)} leaves the bundle; paths must be relative and inside it`);
  return new URL(rel, base).href;
}

async function loadGltf(url: string, part: string, check?: FileCheck): Promise<GLTF> {
  const buf = await fetchBytes(url, part, check);
  try {
    return await new GLTFLoader().parseAsync(buf, new URL('.', url).href);
  } catch (e) {
    throw new BundleError(part, `is not a valid glTF 2.0 file (${(e as Error).message}); rebuild or re-export it`);
  }
}

async function loadImage(url: string, part: string, srgb: boolean, check?: FileCheck): Promise<THREE.Texture> {
  const buf = await fetchBytes(url, part, check);
  let bmp: ImageBitmap;
  try {
    bmp = await createImageBitmap(new Blob([buf], { type: 'image/png' }), { colorSpaceConversion: 'none', premultiplyAlpha: 'none', imageOrientation: 'none' } as ImageBitmapOptions);
  } catch (e) {
    throw new BundleError(part, `is not a readable PNG image (${(e as Error).message})`);
  }
  const tex = new THREE.Texture(bmp as unknown as HTMLImageElement);
  tex.flipY = false;           // glTF convention: row 0 = v = 0 (bundle.md "Image rows and v")
  tex.colorSpace = srgb ? THREE.SRGBColorSpace : THREE.NoColorSpace;
  tex.needsUpdate = true;
  return tex;
}

function requireNode(g: GLTF, name: string, part: string): THREE.Object3D {
  const n = g.scene.getObjectByName(name);
  if (!n) throw new BundleError(part, `has no node named "${name}" (bundle.md, "The glTF files"); rebuild the bundle`);
  return n;
}

/** Load every part of the bundle at `url` (a directory URL ending in '/'). */
export async function loadBundle(url: string, onProgress?: (what: string) => void): Promise<Bundle> {
  const base = new URL(url, location.href).href.replace(/\/?$/, '/');
  const j = await fetchJson(base + 'bundle.json', 'bundle.json');
  const P = 'bundle.json';
  if (j.format !== 'takigi-bundle') throw new BundleError(P, `format is ${JSON.stringify(j.format)}, expected "takigi-bundle"; build one with \`takigi scene build\``);
  if (typeof j.version !== 'number') throw new BundleError(P, 'entry "version" is missing');
  if (j.version > 1) throw new BundleError(P, `version ${j.version} is newer than this viewer reads (1); update takigi`);
  const files: Record<string, FileCheck> = j.files ?? {};
  const part = (rel: string) => rel;
  const get = (obj: any, key: string, p: string) => { const rel = req<string>(obj, key, p, 'string'); return { rel, url: resolve(base, rel, `${p}.${key}`) }; };

  const stageJ = req(j, 'stage', P, 'object');
  const perfJ = req(j, 'performer', P, 'object');
  const fireJ = req(j, 'bonfires', P, 'object');
  const fabJ = req(j, 'fabric', P, 'object');
  const lightsJ = req(j, 'lights', P, 'object');
  const s = get(stageJ, 'gltf', 'stage'), pf = get(perfJ, 'gltf', 'performer'), bf = get(fireJ, 'gltf', 'bonfires');
  onProgress?.('geometry');
  const [stage, performer, bonfires] = await Promise.all([
    loadGltf(s.url, part(s.rel), files[s.rel]), loadGltf(pf.url, part(pf.rel), files[pf.rel]), loadGltf(bf.url, part(bf.rel), files[bf.rel])]);
  requireNode(stage, 'stage', s.rel);
  requireNode(stage, 'butai_floor', s.rel);
  const fabricMeshes = req<string[]>(perfJ, 'fabric_meshes', 'performer', 'array');
  for (const n of fabricMeshes) requireNode(performer, n, pf.rel);

  onProgress?.('fabric');
  const maskJ = req(fabJ, 'mask', 'fabric', 'object');
  const mi = get(maskJ, 'index', 'fabric.mask');
  const pcJ = req(fabJ, 'pattern_color', 'fabric', 'object');
  const pc = get(pcJ, 'path', 'fabric.pattern_color');
  const [mask, pattern] = await Promise.all([loadImage(mi.url, mi.rel, false, files[mi.rel]), loadImage(pc.url, pc.rel, true, files[pc.rel])]);
  mask.minFilter = mask.magFilter = THREE.NearestFilter;
  mask.generateMipmaps = false;
  const mw = (mask.image as ImageBitmap).width, mh = (mask.image as ImageBitmap).height;
  if (maskJ.width !== undefined && (mw !== maskJ.width || mh !== maskJ.height))
    throw new BundleError(mi.rel, `is ${mw}x${mh}, bundle.json fabric.mask says ${maskJ.width}x${maskJ.height}`);
  const slots: Slot[] = req<any[]>(fabJ, 'slots', 'fabric', 'array').map((sl, i) => {
    const p = `bundle.json: fabric.slots[${i}]`;
    const sc = req<number[]>(sl, 'btf_uv_scale', p, 'array');
    const diffuse = sl.diffuse ?? 'btf';
    if (diffuse !== 'btf' && diffuse !== 'pattern') throw new BundleError(p, `diffuse must be "btf" or "pattern", got ${JSON.stringify(diffuse)}`);
    const index = req<number>(sl, 'index', p, 'number');
    if (index < 0 || index >= 8) throw new BundleError(p, `index ${index} out of range 0..7`);
    return { index, name: String(sl.name), material: req<string>(sl, 'material', p, 'string'), diffuse, scale: new THREE.Vector2(sc[0], sc[1]) };
  });

  onProgress?.('materials');
  const ms = get(fabJ, 'material_set', 'fabric');
  const set = await fetchJson(ms.url, ms.rel, files[ms.rel]);
  if (set.format !== 'takigi-material-set') throw new BundleError(ms.rel, `format is ${JSON.stringify(set.format)}, expected "takigi-material-set"`);
  const setMats = req<any[]>(set, 'materials', ms.rel, 'array');
  const used = [...new Set(slots.map((sl) => sl.material))];
  const btfs = await Promise.all(used.map(async (name) => {
    const m = setMats.find((x) => x.name === name);
    if (!m) throw new BundleError(ms.rel, `has no material "${name}", which fabric.slots uses; add it or fix the slot`);
    const rel = req<string>(m, 'btf', `${ms.rel}: ${name}`, 'string');
    const url = resolve(ms.url, rel, `${ms.rel}: ${name}.btf`);
    const relInBundle = new URL(url).href.slice(base.length);
    return loadBtfWeb(url, decodeURIComponent(relInBundle), name);
  }));

  onProgress?.('lights');
  const st = get(req(lightsJ, 'static', 'lights', 'object'), 'path', 'lights.static');
  const fr = get(req(lightsJ, 'fire', 'lights', 'object'), 'path', 'lights.fire');
  const [stJ, frJ] = await Promise.all([fetchJson(st.url, st.rel, files[st.rel]), fetchJson(fr.url, fr.rel, files[fr.rel])]);
  const stat = parseStatic(stJ, st.rel);
  let panorama = stat.set, sky = stat.sky;
  if (lightsJ.sky) {   // an optional second static source (a sky series beside a panorama set)
    const sk = get(lightsJ.sky, 'path', 'lights.sky');
    const skJ = parseStatic(await fetchJson(sk.url, sk.rel, files[sk.rel]), sk.rel);
    panorama = panorama ?? skJ.set; sky = sky ?? skJ.sky;
  }
  const fire = parseFire(frJ, fr.rel);
  const fireSites: FireSite[] = req<any[]>(fireJ, 'fires', 'bonfires', 'array').map((f, i) => {
    const p = `bundle.json: bonfires.fires[${i}]`;
    const fi = req<number>(f, 'fire_index', p, 'number');
    if (fi < 0 || fi >= fire.fires.length) throw new BundleError(p, `fire_index ${fi} does not exist in ${fr.rel} (${fire.fires.length} fires)`);
    return { name: String(f.name), node: String(f.node), center: new THREE.Vector3(...vec3(f, 'flame_center_m', p)),
      rimHeight: Number(f.basket_rim_height_m ?? 1.0), diameter: Number(f.basket_diameter_m ?? 0.5), fireIndex: fi };
  });

  onProgress?.('environment');
  let background: THREE.DataTexture | null = null, bgExp = 1, bgRot = 0;
  const bgJ = j.environment?.background;
  if (bgJ) {
    const b = get(bgJ, 'path', 'environment.background');
    const buf = await fetchBytes(b.url, b.rel, files[b.rel]);
    try {
      const loader = bgJ.format === 'exr' ? new EXRLoader() : new HDRLoader();
      loader.setDataType(THREE.HalfFloatType);
      const data = loader.parse(buf as ArrayBuffer) as any;
      const tex = new THREE.DataTexture(data.data, data.width, data.height, THREE.RGBAFormat, data.type);
      tex.colorSpace = THREE.LinearSRGBColorSpace;
      tex.flipY = true;
      tex.minFilter = THREE.LinearFilter; tex.magFilter = THREE.LinearFilter; tex.generateMipmaps = false;
      tex.mapping = THREE.EquirectangularReflectionMapping;
      tex.needsUpdate = true;
      background = tex;
    } catch (e) {
      throw new BundleError(b.rel, `is not a readable ${bgJ.format === 'exr' ? 'OpenEXR' : 'Radiance HDR'} panorama (${(e as Error).message})`);
    }
    bgExp = Number(bgJ.exposure ?? 1); bgRot = Number(bgJ.rotate_deg ?? 0);
  }
  let skyView: SkyView | null = null;
  if (sky && stat.sky) {   // the continuous sky (sky.ts): bodies, stars, every frame's panorama
    const extras = parseSkyExtras(stJ, st.rel);
    const sfJ = j.environment?.sky_frames;
    let panoramas = null;
    if (sfJ) {
      const sf = get(sfJ, 'path', 'environment.sky_frames');
      panoramas = await loadSkyPanoramas(sfJ, sf.url, sf.rel, files[sf.rel], sky.length);
    }
    skyView = { ...extras, panoramas };
  }

  const cameras: CameraPreset[] = (j.cameras ?? []).map((c: any, i: number) => {
    const p = `bundle.json: cameras[${i}]`;
    return { name: req<string>(c, 'name', p, 'string'), position: new THREE.Vector3(...vec3(c, 'position_m', p)), target: new THREE.Vector3(...vec3(c, 'target_m', p)),
      fov: Number(c.fov_deg ?? 45), near: Number(c.near_m ?? 0.05), far: Number(c.far_m ?? 200), kind: String(c.kind ?? 'orbit'),
      followJoint: c.kind === 'follow' ? String(c.follow_joint ?? 'Hips') : undefined };
  });
  let performance: PerformanceInfo | null = null;
  const peJ = j.performance;
  if (peJ) {
    const p = 'bundle.json: performance';
    const name = req<string>(peJ, 'animation', p, 'string');
    const clip = performer.animations.find((a) => a.name === name);
    if (!clip) throw new BundleError(pf.rel, `has no animation named "${name}" (bundle.json performance.animation); rebuild the bundle`);
    const duration = req<number>(peJ, 'duration_s', p, 'number');
    if (Math.abs(clip.duration - duration) > 1e-3) throw new BundleError(pf.rel, `animation "${name}" lasts ${clip.duration.toFixed(3)} s, bundle.json performance.duration_s says ${duration}; rebuild the bundle`);
    const fan = peJ.fan && Array.isArray(peJ.fan.open_keys) ? { parent: String(peJ.fan.parent ?? 'RightHand'), openKeys: peJ.fan.open_keys as [number, number][] } : null;
    performance = { animation: name, duration, frameRate: Number(peJ.frame_rate_hz ?? 0), source: String(peJ.source ?? ''), title: peJ.title ?? null, fan };
  }
  if (!cameras.length) throw new BundleError(P, 'entry "cameras" is missing or empty; the bundle must name at least one camera preset');
  const musicians = await loadMusicians(j, base, files);
  const analytic: AnalyticMaterial[] = (j.materials?.analytic ?? []).map((a: any, i: number) => {
    const p = `bundle.json: materials.analytic[${i}]`;
    const model = req<string>(a, 'model', p, 'string');
    if (model !== 'paper' && model !== 'beckmann') throw new BundleError(p, `model ${JSON.stringify(model)} is unknown; must be "paper" or "beckmann"`);
    return { gltfMaterial: req<string>(a, 'gltf_material', p, 'string'), model, options: a.model_options ?? {},
      rhoS: new THREE.Vector3(...vec3(a, 'rho_s', p)), sigma: new THREE.Vector2(req<number>(a, 'sigma_x', p, 'number'), req<number>(a, 'sigma_y', p, 'number')),
      psi: THREE.MathUtils.degToRad(Number(a.psi_deg ?? 0)) };
  });
  return {
    url: base, json: j, stage, performer, bonfires, floorHeight: Number(stageJ.floor_height_m ?? 0.9), fabricMeshes,
    mask, pattern, slots, btfs, panorama, sky, fire, fireSites, background, backgroundExposure: bgExp, backgroundRotate: bgRot, skyView,
    cameras, defaultCamera: String(j.default_camera ?? cameras[0].name), analytic, seeds: j.seeds ?? {}, performance, musicians,
  };
}
