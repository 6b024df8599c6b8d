// The BTF atlas repacked for the shader (docs/viewer.md "Shader cost"): 1 + K texel fetches
// per texel instead of 3 + 2K. The float16 values are kept bit for bit (two per 32-bit word,
// unpackHalf2x16 in btf_fetch.glsl), in one RGBA32UI 2D array texture:
//   layer 0:     (rho_d.r, rho_d.g), (rho_d.b, diffuse_length), (n.x, n.y), (n.z, 0)
//   layer 1 + k: (slope_x, slope_y), (sigma_x, sigma_y), (rho_s.r, rho_s.g), (rho_s.b, psi)
// An empty slot (weight 0) is marked by sigma_x = -1 (sigma is positive in every filled slot):
// the weights themselves are never multiplied in (formats/btf.md), only "filled or not" is read.
import * as THREE from 'three';
import type { BtfAtlas } from './btfAtlas';

const HALF_MINUS_ONE = 0xbc00;
const packed = new WeakMap<BtfAtlas, THREE.DataArrayTexture>();

/** The packed texture of an atlas (built once per atlas). */
export function packedAtlas(atlas: BtfAtlas): THREE.DataArrayTexture {
  const have = packed.get(atlas);
  if (have) return have;
  const [w, h] = atlas.size;
  const K = atlas.lobes;
  const src = atlas.texture.image.data as Uint16Array;
  const n = w * h;
  const at = (layer: number, i: number, c: number) => src[(layer * n + i) * 4 + c];
  const out = new Uint32Array(n * 4 * (1 + K));
  const word = (lo: number, hi: number) => ((lo & 0xffff) | ((hi & 0xffff) << 16)) >>> 0;
  for (let i = 0; i < n; i++) {
    const o = i * 4;
    out[o] = word(at(0, i, 0), at(0, i, 1));
    out[o + 1] = word(at(0, i, 2), at(0, i, 3));
    out[o + 2] = word(at(1, i, 0), at(1, i, 1));
    out[o + 3] = word(at(1, i, 2), 0);
    for (let k = 0; k < K; k++) {
      const wbits = at(2, i, k);
      const filled = (wbits & 0x8000) === 0 && (wbits & 0x7fff) !== 0;
      const g = 3 + 2 * k, c = 4 + 2 * k, q = ((1 + k) * n + i) * 4;
      out[q] = word(at(g, i, 0), at(g, i, 1));
      out[q + 1] = word(filled ? at(g, i, 2) : HALF_MINUS_ONE, at(g, i, 3));
      out[q + 2] = word(at(c, i, 0), at(c, i, 1));
      out[q + 3] = word(at(c, i, 2), at(c, i, 3));
    }
  }
  const tex = new THREE.DataArrayTexture(out, w, h, 1 + K);
  tex.format = THREE.RGBAIntegerFormat;
  tex.type = THREE.UnsignedIntType;
  tex.internalFormat = 'RGBA32UI';
  tex.minFilter = THREE.NearestFilter;
  tex.magFilter = THREE.NearestFilter;
  tex.generateMipmaps = false;
  tex.flipY = false;
  tex.unpackAlignment = 1;
  tex.needsUpdate = true;
  packed.set(atlas, tex);
  return tex;
}
