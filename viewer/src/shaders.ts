// The viewer's GLSL chunks, registered in THREE.ShaderChunk under their file names so
// materials `#include <btf_common>` etc. like three.js's own chunks (docs/viewer.md, "Shader").
import * as THREE from 'three';
import btf_common from './shaders/btf_common.glsl?raw';
import btf_fetch from './shaders/btf_fetch.glsl?raw';
import btf_lod from './shaders/btf_lod.glsl?raw';
import btf_lights from './shaders/btf_lights.glsl?raw';
import btf_vert from './shaders/btf_vert.glsl?raw';
import btf_frag from './shaders/btf_frag.glsl?raw';
import model_paper from './shaders/model_paper.glsl?raw';
import model_beckmann from './shaders/model_beckmann.glsl?raw';
import pcss from './shaders/pcss.glsl?raw';
import fire_noise from './shaders/fire_noise.glsl?raw';
import fire_vert from './shaders/fire_vert.glsl?raw';
import fire_frag from './shaders/fire_frag.glsl?raw';
import reflect_frag from './shaders/reflect_frag.glsl?raw';

export const CHUNKS: Record<string, string> = {
  btf_common, btf_fetch, btf_lod, btf_lights, model_paper, model_beckmann, pcss, fire_noise,
  reflect_frag,
};
export const PROGRAMS = { btf_vert, btf_frag, fire_vert, fire_frag };

let registered = false;

/** Register the chunks and patch three.js's shadow chunk with PCSS (once). */
export function registerChunks(): void {
  if (registered) return;
  const chunks = THREE.ShaderChunk as unknown as Record<string, string>;
  for (const [name, src] of Object.entries(CHUNKS)) chunks[name] = src;
  // PCSS replaces the BasicShadowMap getShadow (Fernando 2005): rename three's function
  // and put ours in its place. three.js is pinned; fail loudly if the chunk ever changes.
  // The BasicShadowMap getShadow is the sampler2D one after the VSM branch.
  const marker = '#elif defined( SHADOWMAP_TYPE_VSM )';
  const sig = 'float getShadow( sampler2D shadowMap, vec2 shadowMapSize, float shadowIntensity, float shadowBias, float shadowRadius, vec4 shadowCoord ) {';
  const src = chunks.shadowmap_pars_fragment;
  const at = src.indexOf(marker);
  const vsm = at < 0 ? -1 : src.indexOf(sig, at);
  const fn = vsm < 0 ? -1 : src.indexOf(sig, vsm + sig.length);
  if (fn < 0) throw new Error('three.js shadowmap_pars_fragment changed: the PCSS patch (src/shaders.ts) needs updating');
  chunks.shadowmap_pars_fragment = src.slice(0, fn) + '\n#include <pcss>\n' +
    sig.replace('getShadow(', 'getShadowBasicThree(') + src.slice(fn + sig.length);
  registered = true;
}
