// Per-draw light folding for the BTF shader (docs/viewer.md "Shader cost"): a static light
// whose luminance irradiance is below `fraction` of everything lighting the stage centre
// (static + dynamic lights + the fires' I s(t) / d^2 there) leaves the per-pixel light
// lists and joins the SH correction as the radiance SH of a directional light, c_lm = E Y_lm(l)
// (Ramamoorthi & Hanrahan 2001: its irradiance is the order-2 approximation of E max(0, n.l)).
// Its specular is dropped (the per-pixel cull of btf_lights.glsl would drop it anyway below
// its own fraction). At night the sky's 20 lights carry ~4 % of the fires' irradiance at the
// performer and all fold; at dusk they carry the scene and none does.
import * as THREE from 'three';
import type { makeLightUniforms } from './lights';

type LightUniforms = ReturnType<typeof makeLightUniforms>;

const lum = (v: THREE.Vector3) => 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;

// real SH basis, three.js order (docs/formats/lights.md sh9_diffuse_correction)
function shBasis(d: THREE.Vector3): number[] {
  return [0.282095, 0.488603 * d.y, 0.488603 * d.z, 0.488603 * d.x, 1.092548 * d.x * d.y, 1.092548 * d.y * d.z,
    0.315392 * (3 * d.z * d.z - 1), 1.092548 * d.x * d.z, 0.546274 * (d.x * d.x - d.y * d.y)];
}

/** Fold the weak static lights of the BTF uniforms (already set for this frame, fires
 *  included) into uStaticSH, compacting the static arrays in place. A folded key light (the
 *  shadowed one) sets uBtfKeyLight to -1, and the shader skips its shadow-map lookup: at night
 *  the key sky light is < 1 % of the light and its PCSS (32 taps) would be wasted. Returns
 *  the number folded. fraction <= 0: nothing is folded. */
export function foldWeakStatic(u: LightUniforms, ref: THREE.Vector3, fraction: number): number {
  const n = u.uNumStatic.value;
  if (fraction <= 0 || n === 0) return 0;
  let total = u.uLumStaticDyn.value;
  const d = new THREE.Vector3();
  for (let i = 0; i < u.uNumFires.value; i++) total += lum(u.uFireI.value[i]) / Math.max(d.subVectors(u.uFirePos.value[i], ref).lengthSq(), 1e-4);
  const thr = fraction * total;
  const key = u.uBtfKeyLight.value;
  let k = 0, newKey = -1;
  for (let i = 0; i < n; i++) {
    const E = u.uStaticE.value[i];
    if (lum(E) < thr) {
      const y = shBasis(u.uStaticDir.value[i]);
      for (let c = 0; c < 9; c++) u.uStaticSH.value[c].addScaledVector(E, y[c]);
      continue;
    }
    if (k !== i) {
      u.uStaticDir.value[k].copy(u.uStaticDir.value[i]);
      u.uStaticE.value[k].copy(E);
      u.uStaticSpread.value[k] = u.uStaticSpread.value[i];
    }
    if (i === key) newKey = k;
    k++;
  }
  u.uNumStatic.value = k;
  u.uBtfKeyLight.value = newKey;
  return n - k;
}
