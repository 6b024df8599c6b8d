// The costume's BTF material: a ShaderMaterial built from the named chunks (src/shaders.ts)
// that still uses three.js's lights (for shadow maps), fog, tone mapping and colour space
// (docs/viewer.md, "Shader"). Also the analytic variant for `materials.analytic` surfaces
// (the polished hinoki floor): one constant-parameter "texel" with rho_d from the glTF base
// colour texture, the same model chunks, plus the planar reflection.
import * as THREE from 'three';
import { PROGRAMS, registerChunks } from './shaders';
import { MAX_LEVELS, MAX_MATS, type BtfAtlas } from './btfAtlas';
import { packedAtlas } from './btfPack';
import { MAX_DYN, MAX_FIRES, MAX_STATIC, type LightRig } from './lights';
import { installNightVision, NIGHT_VISION } from './adaptation';

/** Width of the BTF level blend window (btf_fetch.glsl btfFilteredRadiance). */
export const LEVEL_BLEND = 0.5;

export interface SlotUniform { scale: THREE.Vector2 }

export interface ModelOptionsUsed { shadowing: boolean; fresnel: boolean }

/** Program defines. `models`: the reflectance models the program must evaluate (the
 *  atlas's; a model no material uses is compiled out); `options`: whether any material uses
 *  beckmann's shadowing / fresnel (an option none uses is compiled out: a SIMD shader pays
 *  for a branch no pixel takes). */
export function btfDefines(K: number, models: ('paper' | 'beckmann')[] = ['paper', 'beckmann'],
  options: ModelOptionsUsed = { shadowing: true, fresnel: true }): Record<string, string | number> {
  const d: Record<string, string | number> = { BTF_K: K, BTF_MAX_MATS: MAX_MATS, BTF_MAX_LEVELS: MAX_LEVELS, BTF_MAX_STATIC: MAX_STATIC, BTF_MAX_DYN: MAX_DYN, BTF_MAX_FIRES: MAX_FIRES };
  if (models.includes('paper')) d.BTF_USE_PAPER = 1;
  if (models.includes('beckmann') || !models.length) d.BTF_USE_BECKMANN = 1;
  if (options.shadowing) d.BTF_ANY_SHADOWING = 1;
  if (options.fresnel) d.BTF_ANY_FRESNEL = 1;
  return d;
}

/** The beckmann options any material of the atlas uses (atlas.models: (model, shadowing, fresnel)). */
export function atlasOptions(atlas: BtfAtlas): ModelOptionsUsed {
  const m = atlas.models.slice(0, atlas.numMaterials);
  return { shadowing: m.some((v) => v.x > 0.5 && v.y > 0.5), fresnel: m.some((v) => v.x > 0.5 && v.z > 0.5) };
}

export function atlasModels(atlas: BtfAtlas): ('paper' | 'beckmann')[] {
  const used = atlas.models.slice(0, atlas.numMaterials).map((m) => (m.x < 0.5 ? 'paper' : 'beckmann'));
  return [...new Set(used)] as ('paper' | 'beckmann')[];
}

export function atlasUniforms(atlas: BtfAtlas) {
  return {
    uBtfAtlas: { value: atlas.texture },
    uBtfPacked: { value: packedAtlas(atlas) },
    uBtfRect: { value: atlas.rects },
    uBtfNumLevels: { value: atlas.numLevels },
    uBtfModel: { value: atlas.models },
    uBtfForceLevel: { value: -1 },
    uBtfLodBias: { value: 0 },
    // the level blend window of btfFilteredRadiance (btf_fetch.glsl): 1 = trilinear over the
    // whole level interval, 0.5 = over its middle half (docs/viewer.md "Shader cost")
    uBtfLevelBlend: { value: LEVEL_BLEND },
  };
}

export interface BtfMaterialOptions {
  atlas: BtfAtlas;
  rig: LightRig;
  mask: THREE.Texture;        // slot index, r * 255
  pattern: THREE.Texture;     // sRGB pattern colour
  slotMaterial: number[];     // slot index -> atlas material index
  slotScale: THREE.Vector2[]; // slot index -> btf_uv_scale
  slotPattern: boolean[];     // slot index -> diffuse = "pattern"
}

/** Costume material (mask-selected BTF). Slots map onto atlas materials in the shader. */
export function createBtfMaterial(o: BtfMaterialOptions): THREE.ShaderMaterial {
  registerChunks();
  installNightVision();   // before any program compiles (adaptation.ts)
  const frag = PROGRAMS.btf_frag;
  const u: Record<string, THREE.IUniform> = {
    ...THREE.UniformsUtils.merge([THREE.UniformsLib.lights, THREE.UniformsLib.fog]),
    ...atlasUniforms(o.atlas),
    ...o.rig.uniforms,
    uMask: { value: o.mask },
    uPattern: { value: o.pattern },
    uSlotMaterial: { value: pad(o.slotMaterial, MAX_MATS, 0) },
    uBtfTileScale: { value: pad(o.slotScale, MAX_MATS, new THREE.Vector2(1, 1)) },
    uSlotPattern: { value: pad(o.slotPattern.map((b) => (b ? 1 : 0)), MAX_MATS, 0) },
    takigiNightVision: NIGHT_VISION,   // shared (adaptation.ts); here so the page can reach it
  };
  // rig uniforms must stay shared (same objects), UniformsUtils.merge would clone them
  Object.assign(u, o.rig.uniforms);
  const m = new THREE.ShaderMaterial({
    name: 'takigi-btf',
    uniforms: u,
    vertexShader: PROGRAMS.btf_vert,
    fragmentShader: frag,
    defines: btfDefines(o.atlas.lobes, atlasModels(o.atlas), atlasOptions(o.atlas)),
    lights: true,
    fog: true,
    side: THREE.DoubleSide,
  });
  return m;
}

function pad<T>(a: T[], n: number, fill: T): T[] {
  const out = a.slice(0, n);
  while (out.length < n) out.push(fill);
  return out;
}
