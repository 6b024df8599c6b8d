// The BTF atlas: every level of every material of the costume in one RGBA16F 2D array
// texture (docs/viewer.md, "BTF atlas"), so the shader needs one sampler whatever the mask
// selects. Layers: 0 diffuse, 1 normal, 2 weights, 3 + 2k lobe<k>_geom, 4 + 2k lobe<k>_color
// (docs/formats/btf.md section 2). Each material's levels are packed as a classic mip
// atlas (level 0 at the left, coarser levels stacked in a column to its right); materials
// are stacked vertically.
import * as THREE from 'three';
import { BundleError } from './errors';
import { fetchBytes, fetchJson, req } from './fetching';

export const MAX_LEVELS = 16;
export const MAX_MATS = 8;

export interface BtfLevelData { width: number; height: number; textures: Record<string, Uint16Array> }
export interface BtfWeb {
  name: string;
  model: 'paper' | 'beckmann';
  modelOptions: Record<string, unknown>;
  lobes: number;
  levels: BtfLevelData[];
}

const MODEL_OPTIONS: Record<string, string[]> = { paper: [], beckmann: ['shadowing', 'fresnel'] };

/** Read a web-export BTF (btf.json + float16 RGBA .bin files) from `url` (the btf.json). */
export async function loadBtfWeb(url: string, part: string, name: string): Promise<BtfWeb> {
  const desc = await fetchJson(url, part);
  if (desc.format !== 'takigi-btf-web') throw new BundleError(part, `format is ${JSON.stringify(desc.format)}, expected "takigi-btf-web"; export it with \`takigi btf export-web\``);
  if (typeof desc.version !== 'number' || desc.version > 1) throw new BundleError(part, `version ${desc.version} is newer than this viewer reads (1); update takigi`);
  const model = req<string>(desc, 'model', part, 'string');
  if (!(model in MODEL_OPTIONS)) throw new BundleError(part, `model ${JSON.stringify(model)} is unknown; must be "paper" or "beckmann"`);
  const options = desc.model_options ?? {};
  for (const k of Object.keys(options))
    if (!MODEL_OPTIONS[model].includes(k)) throw new BundleError(part, `model_options.${k} is not an option of model "${model}" (options: ${MODEL_OPTIONS[model].join(', ') || 'none'})`);
  const lobes = req<number>(desc, 'lobes', part, 'number');
  if (!Number.isInteger(lobes) || lobes < 1 || lobes > 4) throw new BundleError(part, `lobes must be an integer 1..4, got ${lobes}`);
  if (desc.dtype !== undefined && desc.dtype !== 'float16') throw new BundleError(part, `dtype ${desc.dtype} is not supported; the viewer reads float16`);
  const levelsJ = req<any[]>(desc, 'levels', part, 'array');
  if (levelsJ.length === 0) throw new BundleError(part, 'has no levels');
  if (levelsJ.length > MAX_LEVELS) throw new BundleError(part, `has ${levelsJ.length} levels; the viewer reads at most ${MAX_LEVELS}`);
  const names = ['diffuse', 'normal', 'weights'];
  for (let k = 0; k < lobes; k++) names.push(`lobe${k}_geom`, `lobe${k}_color`);
  const base = new URL('.', new URL(url, location.href)).href;
  const levels = await Promise.all(levelsJ.map(async (lv, i) => {
    const lp = `${part}: levels[${i}]`;
    const width = req<number>(lv, 'width', lp, 'number');
    const height = req<number>(lv, 'height', lp, 'number');
    const tj = req<Record<string, any>>(lv, 'textures', lp, 'object');
    const textures: Record<string, Uint16Array> = {};
    await Promise.all(names.map(async (n) => {
      const t = tj[n];
      if (!t || typeof t.file !== 'string') throw new BundleError(lp, `texture "${n}" is missing; re-export the BTF`);
      const expect = width * height * 8;
      const bytes = t.bytes ?? expect;
      if (bytes !== expect) throw new BundleError(`${lp}: ${n}`, `says ${bytes} bytes, a ${width}x${height} float16 RGBA texture has ${expect}`);
      const buf = await fetchBytes(new URL(t.file, base).href, `${part.replace(/btf\.json$/, '')}${t.file}`, { bytes: expect, crc32: t.crc32 });
      textures[n] = new Uint16Array(buf);
    }));
    return { width, height, textures };
  }));
  return { name, model: model as BtfWeb['model'], modelOptions: options, lobes, levels };
}

export interface BtfAtlas {
  texture: THREE.DataArrayTexture;
  rects: THREE.Vector4[];      // MAX_MATS * MAX_LEVELS
  numLevels: number[];         // MAX_MATS
  models: THREE.Vector3[];     // (model id, shadowing, fresnel)
  lobes: number;               // K of the atlas (max over materials)
  numMaterials: number;
  size: [number, number];
}

/** Pack materials (index = slot material order) into one atlas. */
export function buildAtlas(mats: BtfWeb[]): BtfAtlas {
  if (mats.length > MAX_MATS) throw new BundleError('materials', `${mats.length} materials; the viewer holds at most ${MAX_MATS}`);
  const K = Math.max(...mats.map((m) => m.lobes));
  const layers = 3 + 2 * K;
  const rects: THREE.Vector4[] = Array.from({ length: MAX_MATS * MAX_LEVELS }, () => new THREE.Vector4(0, 0, 1, 1));
  let width = 1, y = 0;
  const places: { m: number; l: number; x: number; y: number }[] = [];
  mats.forEach((m, mi) => {
    const w0 = m.levels[0].width, h0 = m.levels[0].height;
    let cx = w0, cy = y, colW = 0;
    m.levels.forEach((lv, li) => {
      let x = 0, yy = y;
      if (li > 0) { x = cx; yy = cy; cy += lv.height; colW = Math.max(colW, lv.width); }
      places.push({ m: mi, l: li, x, y: yy });
      rects[mi * MAX_LEVELS + li].set(x, yy, lv.width, lv.height);
    });
    width = Math.max(width, w0 + colW);
    y += Math.max(h0, cy - y);
  });
  const height = Math.max(y, 1);
  const data = new Uint16Array(width * height * 4 * layers);
  const layerNames = ['diffuse', 'normal', 'weights'];
  for (let k = 0; k < K; k++) layerNames.push(`lobe${k}_geom`, `lobe${k}_color`);
  for (const p of places) {
    const lv = mats[p.m].levels[p.l];
    layerNames.forEach((n, layer) => {
      const src = lv.textures[n];
      if (!src) return;                      // fewer lobes than K: the slot stays empty (weight 0)
      for (let r = 0; r < lv.height; r++) {
        const dst = ((layer * height + p.y + r) * width + p.x) * 4;
        data.set(src.subarray(r * lv.width * 4, (r + 1) * lv.width * 4), dst);
      }
    });
  }
  const tex = new THREE.DataArrayTexture(data, width, height, layers);
  tex.format = THREE.RGBAFormat;
  tex.type = THREE.HalfFloatType;
  tex.minFilter = THREE.NearestFilter;
  tex.magFilter = THREE.NearestFilter;
  tex.generateMipmaps = false;
  tex.flipY = false;
  tex.unpackAlignment = 1;
  tex.needsUpdate = true;
  const numLevels = Array.from({ length: MAX_MATS }, (_, i) => (mats[i] ? mats[i].levels.length : 1));
  const models = Array.from({ length: MAX_MATS }, (_, i) => {
    const m = mats[i];
    if (!m) return new THREE.Vector3(0, 0, 0);
    const o = m.modelOptions as Record<string, boolean>;
    return m.model === 'paper' ? new THREE.Vector3(0, 0, 0)
      : new THREE.Vector3(1, o.shadowing === false ? 0 : 1, o.fresnel === true ? 1 : 0);
  });
  return { texture: tex, rects, numLevels, models, lobes: K, numMaterials: mats.length, size: [width, height] };
}
