// Shader parity page (tests/browser/test_parity.py): loads one web-export BTF through the
// viewer's own loader and atlas, renders every texel of a chosen level under given lights
// with the viewer's GLSL chunks into a float target, and returns the radiance
// L = (1/pi) sum_l E_l R(l, v) per texel for the Python reference to compare
// (docs/viewer.md, "Parity test").
import * as THREE from 'three';
import { buildAtlas, loadBtfWeb, type BtfAtlas } from './btfAtlas';
import { atlasModels, atlasOptions, atlasUniforms, btfDefines } from './btfMaterial';
import { makeLightUniforms, MAX_FIRES, MAX_STATIC } from './lights';
import { registerChunks } from './shaders';
import { showError } from './errors';

const FRAG = /* glsl */`
#include <btf_common>
#include <model_paper>
#include <model_beckmann>
#include <btf_lights>
#include <btf_fetch>
#include <btf_lod>
uniform int uMode;          // 0: radiance of texel (x, y) of level uLevel; 1: lod of uv = fragCoord * uUvPerPixel
uniform float uLevel;
uniform vec2 uView;
uniform vec3 uViewDir;
uniform vec2 uUvPerPixel;
void main() {
	if ( uMode == 1 ) {
		vec2 uv = gl_FragCoord.xy * uUvPerPixel;
		gl_FragColor = vec4( btfLod( uv, uBtfRect[ 0 ].zw ), 0.0, 0.0, 1.0 );
		return;
	}
	vec4 r = uBtfRect[ int( uLevel ) ];
	vec2 uv = ( floor( gl_FragCoord.xy ) + 0.5 ) / r.zw;
	ivec2 p = btfTexelCoord( 0, int( uLevel ), uv );
	gl_FragColor = vec4( btfTexelRadiance( 0, p, normalize( uViewDir ), mat3( 1.0 ), vec3( 0.0 ), btfLightTotal( vec3( 0.0 ) ),
		vec3( 1.0 ), false, vec3( 0.0 ) ), 1.0 );
}`;

// A far, tilted plane of the BTF (issue 21 item 2, the filtering test): pixel -> ray from a
// camera at uCam looking at the origin, hit on the plane z = 0 (the sample frame), uv = the
// hit's xy in tiles; the level from btf_lod, the radiance from btf_fetch's btfRadiance
// (filtered, or nearest where the material defines BTF_NEAREST).
const PLANE_FRAG = /* glsl */`
#include <btf_common>
#include <model_paper>
#include <model_beckmann>
#include <btf_lights>
#include <btf_fetch>
#include <btf_lod>
uniform vec3 uCam;
uniform vec2 uSize;
uniform float uFov;
void main() {
	vec3 fw = normalize( -uCam );
	vec3 rt = normalize( cross( fw, vec3( 0.0, 0.0, 1.0 ) ) );
	vec3 up = cross( rt, fw );
	vec2 ndc = ( gl_FragCoord.xy / uSize ) * 2.0 - 1.0;
	vec3 d = normalize( fw + tan( 0.5 * uFov ) * ( ndc.x * ( uSize.x / uSize.y ) * rt + ndc.y * up ) );
	float t = -uCam.z / min( d.z, -1e-6 );
	vec3 P = uCam + t * d;
	vec2 uv = P.xy;
	vec4 r0 = uBtfRect[ 0 ];
	float nLevels = uBtfNumLevels[ 0 ];
	float lod = btfLevelOf( 0, btfLod( uv, r0.zw ), nLevels );
	vec3 v = normalize( uCam - P );
	vec3 L = btfRadiance( 0, lod, nLevels, uv, v, mat3( 1.0 ), P, vec3( 1.0 ), false, vec3( 0.0 ) );
	gl_FragColor = vec4( d.z < 0.0 ? L : vec3( 0.0 ), 1.0 );
}`;

interface PlaneSpec { width: number; height: number; cam: number[]; fov_deg: number; nearest: boolean; level?: number;
  lights: { dir: number[]; E: number[] }[] }

/** One parity render: lights (direction towards the light, irradiance, spread), optional
 *  near-field fires (position relative to the shaded point at the origin, radiant intensity,
 *  sphere radius), the static SH correction (9 RGB rows, three.js order) and the specular cull
 *  fraction (default 0: every lobe shaded). */
interface RunSpec { level: number; view: number[]; lights: { dir: number[]; E: number[]; spread?: number }[];
  fires?: { pos: number[]; I: number[]; radius: number }[]; sh?: number[][]; cull?: number }

async function main() {
  registerChunks();
  const q = new URLSearchParams(location.search);
  const btfUrl = q.get('btf') ?? 'bundle/btf.json';
  const btf = await loadBtfWeb(btfUrl, btfUrl, 'parity');
  const atlas: BtfAtlas = buildAtlas([btf]);
  const renderer = new THREE.WebGLRenderer({ antialias: false });
  renderer.setPixelRatio(1);
  const gl = renderer.getContext() as WebGL2RenderingContext;
  const hasFloat = !!gl.getExtension('EXT_color_buffer_float');
  // the same light-uniform block as the viewer's LightRig (no fires, SH or key light set;
  // the specular cull off unless a spec sets it)
  const rigUniforms = makeLightUniforms();
  rigUniforms.uBtfCull.value = 0;
  const mat = new THREE.ShaderMaterial({
    uniforms: {
      ...atlasUniforms(atlas), ...rigUniforms,
      uMode: { value: 0 }, uLevel: { value: 0 }, uViewDir: { value: new THREE.Vector3(0, 0, 1) }, uUvPerPixel: { value: new THREE.Vector2(1, 1) },
      uView: { value: new THREE.Vector2() },
    },
    defines: btfDefines(atlas.lobes, atlasModels(atlas), atlasOptions(atlas)),
    vertexShader: 'void main() { gl_Position = vec4( position.xy, 0.0, 1.0 ); }',
    fragmentShader: FRAG,
    toneMapped: false,
  });
  const quad = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), mat);
  quad.frustumCulled = false;
  const scene = new THREE.Scene();
  scene.add(quad);
  const cam = new THREE.OrthographicCamera();

  function draw(w: number, h: number): Float32Array {
    const rt = new THREE.WebGLRenderTarget(w, h, { type: THREE.FloatType, format: THREE.RGBAFormat, minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter, depthBuffer: false });
    renderer.setRenderTarget(rt);
    renderer.render(scene, cam);
    const out = new Float32Array(w * h * 4);
    renderer.readRenderTargetPixels(rt, 0, 0, w, h, out);
    renderer.setRenderTarget(null);
    rt.dispose();
    return out;
  }

  const planeMats = [false, true].map((nearest) => {
    const defines: Record<string, string | number> = btfDefines(atlas.lobes, atlasModels(atlas), atlasOptions(atlas));
    if (nearest) defines.BTF_NEAREST = 1;
    return new THREE.ShaderMaterial({
      uniforms: {
        ...atlasUniforms(atlas), ...makeLightUniforms(), uBtfCull: { value: 0 },
        uCam: { value: new THREE.Vector3() }, uSize: { value: new THREE.Vector2() }, uFov: { value: 0.5 },
      },
      defines, vertexShader: 'void main() { gl_Position = vec4( position.xy, 0.0, 1.0 ); }',
      fragmentShader: PLANE_FRAG, toneMapped: false,
    });
  });

  (window as any).takigiParity = {
    info: { model: btf.model, lobes: btf.lobes, levels: btf.levels.map((l) => [l.width, l.height]), float_target: hasFloat, atlas: atlas.size },
    /** Radiance per texel of `level`: [H][W][3] flattened row-major (row 0 = v = 0). */
    run(spec: RunSpec): number[] {
      if (spec.lights.length > MAX_STATIC) throw new Error(`at most ${MAX_STATIC} lights`);
      const u = mat.uniforms;
      spec.lights.forEach((l, i) => {
        u.uStaticDir.value[i].set(l.dir[0], l.dir[1], l.dir[2]).normalize();
        u.uStaticE.value[i].set(l.E[0], l.E[1], l.E[2]);
        u.uStaticSpread.value[i] = l.spread ?? 0;
      });
      u.uNumStatic.value = spec.lights.length;
      u.uLumStaticDyn.value = spec.lights.reduce((a, l) => a + 0.2126 * l.E[0] + 0.7152 * l.E[1] + 0.0722 * l.E[2], 0);
      const fires = spec.fires ?? [];
      if (fires.length > MAX_FIRES) throw new Error(`at most ${MAX_FIRES} fires`);
      fires.forEach((f, i) => {
        u.uFirePos.value[i].set(f.pos[0], f.pos[1], f.pos[2]);
        u.uFireI.value[i].set(f.I[0], f.I[1], f.I[2]);
        u.uFireRadius.value[i] = f.radius;
      });
      u.uNumFires.value = fires.length;
      for (let k = 0; k < 9; k++) u.uStaticSH.value[k].set(...((spec.sh?.[k] ?? [0, 0, 0]) as [number, number, number]));
      u.uBtfCull.value = spec.cull ?? 0;
      u.uMode.value = 0;
      u.uLevel.value = spec.level;
      u.uViewDir.value.set(spec.view[0], spec.view[1], spec.view[2]);
      const [w, h] = [btf.levels[spec.level].width, btf.levels[spec.level].height];
      const px = draw(w, h);
      const rgb: number[] = new Array(w * h * 3);
      for (let i = 0; i < w * h; i++) { rgb[3 * i] = px[4 * i]; rgb[3 * i + 1] = px[4 * i + 1]; rgb[3 * i + 2] = px[4 * i + 2]; }
      return rgb;
    },
    /** A far tilted plane rendered `width` x `height` (RGB, row 0 = bottom), nearest or filtered fetches. */
    plane(spec: PlaneSpec): number[] {
      const pm = planeMats[spec.nearest ? 1 : 0];
      const u = pm.uniforms;
      spec.lights.forEach((l, i) => {
        u.uStaticDir.value[i].set(l.dir[0], l.dir[1], l.dir[2]).normalize();
        u.uStaticE.value[i].set(l.E[0], l.E[1], l.E[2]);
        u.uStaticSpread.value[i] = 0;
      });
      u.uNumStatic.value = spec.lights.length;
      u.uCam.value.set(spec.cam[0], spec.cam[1], spec.cam[2]);
      u.uSize.value.set(spec.width, spec.height);
      u.uFov.value = spec.fov_deg * Math.PI / 180;
      u.uBtfForceLevel.value = spec.level ?? -1;
      quad.material = pm;
      const px = draw(spec.width, spec.height);
      quad.material = mat;
      const n = spec.width * spec.height;
      const rgb: number[] = new Array(n * 3);
      for (let i = 0; i < n; i++) { rgb[3 * i] = px[4 * i]; rgb[3 * i + 1] = px[4 * i + 1]; rgb[3 * i + 2] = px[4 * i + 2]; }
      return rgb;
    },
    /** The shader's level lambda where the BTF uv advances `uvPerPixel` per pixel (a 4x4 target). */
    lod(uvPerPixel: number[]): number {
      const u = mat.uniforms;
      u.uMode.value = 1;
      u.uUvPerPixel.value.set(uvPerPixel[0], uvPerPixel[1]);
      const px = draw(4, 4);
      return px[4 * 5];
    },
  };
  (window as any).takigiParityReady = true;
}

main().catch((e) => { showError(e); (window as any).takigiParityError = String(e?.message ?? e); });
