// Shader parity page (tests/browser/test_parity.py): loads one web-export BTF through the
// viewer's own loader and atlas, renders every texel of a chosen level under given lights
// with the viewer's GLSL chunks into a float target, and returns the radiance
// L = (1/pi) sum_l E_l R(l, v) per texel for the Python reference to compare
// (docs/viewer.md, "Parity test").
import * as THREE from 'three';
import { buildAtlas, loadBtfWeb, type BtfAtlas } from './btfAtlas';
import { atlasModels, atlasUniforms, btfDefines } from './btfMaterial';
import { makeLightUniforms, MAX_STATIC } from './lights';
import { registerChunks } from './shaders';
import { showError } from './errors';

const FRAG = /* glsl */`
#include <btf_common>
#include <model_paper>
#include <model_beckmann>
#include <btf_fetch>
#include <btf_lod>
#include <btf_lights>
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
	BtfTexel tx = btfFetch( 0, int( uLevel ), uv );
	gl_FragColor = vec4( btfLevelRadiance( tx, normalize( uViewDir ), mat3( 1.0 ), vec3( 0.0 ), vec3( 1.0 ) ), 1.0 );
}`;

interface RunSpec { level: number; view: number[]; lights: { dir: number[]; E: number[]; spread?: number }[] }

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
  // the same light-uniform block as the viewer's LightRig (no fires, SH or key light set)
  const rigUniforms = makeLightUniforms();
  const mat = new THREE.ShaderMaterial({
    uniforms: {
      ...atlasUniforms(atlas), ...rigUniforms,
      uMode: { value: 0 }, uLevel: { value: 0 }, uViewDir: { value: new THREE.Vector3(0, 0, 1) }, uUvPerPixel: { value: new THREE.Vector2(1, 1) },
      uView: { value: new THREE.Vector2() },
    },
    defines: btfDefines(atlas.lobes, atlasModels(atlas)),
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
      u.uMode.value = 0;
      u.uLevel.value = spec.level;
      u.uViewDir.value.set(spec.view[0], spec.view[1], spec.view[2]);
      const [w, h] = [btf.levels[spec.level].width, btf.levels[spec.level].height];
      const px = draw(w, h);
      const rgb: number[] = new Array(w * h * 3);
      for (let i = 0; i < w * h; i++) { rgb[3 * i] = px[4 * i]; rgb[3 * i + 1] = px[4 * i + 1]; rgb[3 * i + 2] = px[4 * i + 2]; }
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
