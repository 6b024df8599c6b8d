// Procedural volumetric flames in the baskets (Fuller et al. 2007, with rising tongues and a
// blackbody temperature map: shaders/fire_frag.glsl), driven by the same flicker s(t) as the
// fire's light (docs/formats/lights.md); sparks (sparks.ts) and smoke (smoke.ts) above them.
import * as THREE from 'three';
import { PROGRAMS, registerChunks } from './shaders';
import fire_blackbody from './shaders/fire_blackbody.glsl?raw';
import type { Fire } from './lights';
import type { FireSite } from './bundle';

/** Display gain on the flame's physical radiance. A flame is ~1000x brighter than the
 *  firelit stage; drawn at its physical radiance every tone mapper clips it to white.
 *  0.3 keeps the orange of its outer layers (an artistic approximation, the lights keep the
 *  physical intensity). A ray through the core accumulates ~1.2 box units of emission. */
export const FLAME_GAIN = 0.3;

/** Colour temperature of the fire light, K (fire.json colour_temperature_K; the bundle's
 *  default, src/takigi/lighting/fire.py). The flame's blackbody map is relative to it. */
export const FIRE_TEMPERATURE_K = 1850;

/** Register the flame chunks that live beside fire.ts (fire_blackbody). */
export function registerFireChunks(): void {
  registerChunks();
  (THREE.ShaderChunk as unknown as Record<string, string>).fire_blackbody = fire_blackbody;
}

export class Flame {
  readonly mesh: THREE.Mesh;
  readonly material: THREE.ShaderMaterial;
  /** Mean emitted radiance of the flame (linear RGB, W m^-2 sr^-1, before the display gain). */
  readonly meanRadiance: THREE.Vector3;
  constructor(public site: FireSite, public fire: Fire, seed: number) {
    registerFireChunks();
    const r = site.diameter * 0.5 * 0.9;
    const h = fire.flameHeight;
    // Mean radiance of the flame so its brightness matches its light: L ~ I / A, A the
    // projected area of the flame (~0.55 D H for a teardrop of diameter D and height H).
    const area = 0.55 * (2 * r) * h;
    const Lmean = fire.intensity.clone().multiplyScalar(1 / area);
    this.meanRadiance = Lmean.clone();
    this.material = new THREE.ShaderMaterial({
      name: 'takigi-flame',
      uniforms: {
        uFireTime: { value: 0 }, uFireSignal: { value: 1 }, uFireSeed: { value: (seed * 7919 + site.fireIndex * 104729) >>> 0 },
        uFireRadiance: { value: Lmean }, uFireInvModel: { value: new THREE.Matrix4() }, uFirePuffHz: { value: fire.puffHz }, uFireGain: { value: FLAME_GAIN },
        uFireTempK: { value: FIRE_TEMPERATURE_K },
      },
      vertexShader: PROGRAMS.fire_vert,
      fragmentShader: PROGRAMS.fire_frag,
      transparent: true,
      depthWrite: false,
      blending: THREE.AdditiveBlending,
      side: THREE.BackSide,      // ray-march from the back faces: works with the camera inside the box too
    });
    // box [-1,1] x [0,1.6] x [-1,1] in object space, scaled to the basket
    const g = new THREE.BoxGeometry(2, 1.6, 2);
    g.translate(0, 0.8, 0);
    this.mesh = new THREE.Mesh(g, this.material);
    this.mesh.name = `flame_${site.name}`;
    this.mesh.scale.set(r, h, r);
    // the flame rises from just below the rim; flame_center_m is its centre
    const base = site.center.clone();
    base.y = Math.min(site.rimHeight - 0.05, site.center.y - 0.5 * h);
    this.mesh.position.copy(base);
    this.mesh.renderOrder = 10;
    this.mesh.frustumCulled = false;
    this.mesh.castShadow = false;
    this.mesh.updateMatrixWorld(true);
  }

  update(t: number, s: number): void {
    const u = this.material.uniforms;
    u.uFireTime.value = t;
    u.uFireSignal.value = s;
    this.mesh.updateMatrixWorld(true);
    u.uFireInvModel.value.copy(this.mesh.matrixWorld).invert();
  }
}
