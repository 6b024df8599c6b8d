// The polished stage floor (METHOD.md section 7; bundle.md materials.analytic): the hinoki
// boards drawn with the analytic anisotropic model (same GLSL chunks as the costume) plus a
// planar reflection of performer and stage from three.js's Reflector, blurred by roughness.
import * as THREE from 'three';
import { Reflector } from 'three/addons/objects/Reflector.js';
import { PROGRAMS, registerChunks } from './shaders';
import { btfDefines } from './btfMaterial';
import type { LightRig } from './lights';
import type { AnalyticMaterial } from './bundle';

export class AnalyticSurface {
  readonly material: THREE.ShaderMaterial;
  reflector: Reflector | null = null;
  private reflMatrix = new THREE.Matrix4();
  private texMatrix: THREE.Matrix4 | null = null;

  constructor(src: THREE.MeshStandardMaterial, a: AnalyticMaterial, rig: LightRig, reflect: { y: number; size: number; resolution: number } | null) {
    registerChunks();
    const base = src.map ?? null;
    const defines: Record<string, string | number> = { ...btfDefines(1), BTF_ANALYTIC: 1 };
    const uniforms: Record<string, THREE.IUniform> = {
      ...THREE.UniformsUtils.merge([THREE.UniformsLib.lights, THREE.UniformsLib.fog]),
      uBaseMap: { value: base ?? whiteTexture() },
      uBaseFactor: { value: new THREE.Vector3(src.color.r, src.color.g, src.color.b) },
      uAnalyticRhoS: { value: a.rhoS.clone() },
      uAnalyticLobe: { value: new THREE.Vector3(a.sigma.x, a.sigma.y, a.psi) },
      uAnalyticModel: { value: new THREE.Vector3(a.model === 'paper' ? 0 : 1, a.options.shadowing === false ? 0 : 1, a.options.fresnel ? 1 : 0) },
      uBtfForceLevel: { value: -1 }, uBtfLodBias: { value: 0 },
      tReflection: { value: null }, uReflRoughness: { value: Math.sqrt(a.sigma.x * a.sigma.y) }, uReflStrength: { value: 1 },
      uReflMatrix: { value: this.reflMatrix },
    };
    Object.assign(uniforms, rig.uniforms);
    if (reflect) {
      defines.TAKIGI_REFLECTION = 1;
      const r = new Reflector(new THREE.PlaneGeometry(reflect.size, reflect.size), {
        textureWidth: reflect.resolution, textureHeight: reflect.resolution, clipBias: 0.003, multisample: 0 });
      r.rotation.x = -Math.PI / 2;
      r.position.y = reflect.y;
      r.updateMatrixWorld(true);
      const rm = r.material as THREE.ShaderMaterial;
      uniforms.tReflection.value = r.getRenderTarget().texture;
      this.texMatrix = rm.uniforms.textureMatrix.value as THREE.Matrix4;
      this.reflector = r;
    }
    this.material = new THREE.ShaderMaterial({
      name: 'takigi-analytic', uniforms, defines, vertexShader: PROGRAMS.btf_vert, fragmentShader: PROGRAMS.btf_frag,
      lights: true, fog: true,
    });
  }

  /** Render the mirror image (call once per frame before the main render). `hide`: every mesh
   *  drawn with this material; a mesh that samples tReflection while being drawn into it forms a
   *  WebGL feedback loop (undefined; Chromium drops the draw with GL_INVALID_OPERATION). They lie
   *  in or below the mirror plane, which the Reflector's oblique near plane clips anyway.
   *  Returns true when it rendered this frame's shadow maps (see below): the caller's main
   *  render then need not render them again. */
  updateReflection(renderer: THREE.WebGLRenderer, scene: THREE.Scene, camera: THREE.Camera, hide: THREE.Object3D[]): boolean {
    const r = this.reflector;
    if (!r || !this.texMatrix) return false;
    const vis = hide.map((o) => o.visible);
    // three.js's Reflector renders the mirror with shadowMap.autoUpdate off: it would reuse the
    // maps of the last render, those of the previously drawn instant, so the mirror's shadows
    // (and the frame) depended on what was drawn before. needsUpdate makes its render draw this
    // frame's maps, with the hidden meshes back in place for that pass (the floor casts shadows).
    const sm = renderer.shadowMap, smRender = sm.render, needs = sm.needsUpdate;
    const maps = sm.enabled && (sm.autoUpdate || sm.needsUpdate);
    if (maps) {
      sm.needsUpdate = true;
      sm.render = (...x: Parameters<typeof smRender>) => {
        hide.forEach((o, i) => (o.visible = vis[i]));
        try { smRender.apply(sm, x); } finally { hide.forEach((o) => (o.visible = false)); }
      };
    }
    hide.forEach((o) => (o.visible = false));
    try {
      (r.onBeforeRender as any).call(r, renderer, scene, camera);
    } finally {
      sm.render = smRender;
      hide.forEach((o, i) => (o.visible = vis[i]));
    }
    const fresh = maps && !sm.needsUpdate;      // WebGLShadowMap.render clears needsUpdate once it has drawn the maps
    if (!fresh) sm.needsUpdate = needs;         // not drawn (the camera below the mirror, no shadow lights)
    // the Reflector's textureMatrix maps its local positions; the floor shader passes world ones
    this.reflMatrix.copy(this.texMatrix).multiply(new THREE.Matrix4().copy(r.matrixWorld).invert());
    return fresh;
  }
}

let white: THREE.DataTexture | null = null;
function whiteTexture(): THREE.DataTexture {
  if (!white) { white = new THREE.DataTexture(new Uint8Array([255, 255, 255, 255]), 1, 1); white.needsUpdate = true; }
  return white;
}
