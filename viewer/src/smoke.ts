// Smoke: a dim grey column above each flame, a ray-marched noise volume (shaders/smoke_frag.glsl)
// rising slowly, drawn after the flame with normal blending. Procedural and seeded: a function
// of (position, t, seed) only.
import * as THREE from 'three';
import type { Fire } from './lights';
import type { FireSite } from './bundle';
import { registerFireChunks } from './fire';
import smoke_vert from './shaders/smoke_vert.glsl?raw';
import smoke_frag from './shaders/smoke_frag.glsl?raw';

/** Height of the smoke column above the flame's mean tip, m. */
export const SMOKE_HEIGHT_M = 1.4;
/** Rise speed of the smoke's wisps, m/s (a wood fire's plume a metre above a 40 kW flame
 *  rises at ~1-2 m/s, McCaffrey 1979; drawn slower so the wisps read as smoke, not flame). */
export const SMOKE_RISE_M_S = 0.45;
/** Extinction at the column's foot, 1/m: a thin smoke (transmittance ~0.6 across the foot). */
export const SMOKE_DENSITY = 2.5;
/** Effective albedo of the smoke (a visual choice, not a measured value): soot-laden smoke
 *  is dark, and only the fire below lights it, so it greys what is behind it rather than glows. */
export const SMOKE_ALBEDO = 0.02;

export class Smoke {
  readonly mesh: THREE.Mesh;
  readonly material: THREE.ShaderMaterial;
  constructor(public site: FireSite, fire: Fire, seed: number) {
    registerFireChunks();
    const halfW = Math.max(site.diameter * 0.5, 0.25) * 1.1;
    const foot = site.center.clone();
    foot.y = Math.min(site.rimHeight - 0.05, site.center.y - 0.5 * fire.flameHeight) + 0.8 * fire.flameHeight;
    const scale = new THREE.Vector3(halfW, SMOKE_HEIGHT_M, halfW);
    // in-scattered radiance: a dark soot (SMOKE_ALBEDO) lit by the fire below, E = I / d^2 at
    // d ~ the flame height, L = albedo E / pi; the same display gain as the flame is not
    // applied (smoke is seen at the stage's radiance scale)
    const lum = 0.2126 * fire.intensity.x + 0.7152 * fire.intensity.y + 0.0722 * fire.intensity.z;
    const E = lum / Math.max(fire.flameHeight * fire.flameHeight * 4, 0.25);
    const grey = (SMOKE_ALBEDO * E) / Math.PI;
    const color = new THREE.Vector3(grey * 1.15, grey * 0.95, grey * 0.85);   // warm grey: lit by the fire
    this.material = new THREE.ShaderMaterial({
      name: 'takigi-smoke',
      uniforms: {
        uSmokeTime: { value: 0 }, uSmokeSeed: { value: (seed * 3571 + site.fireIndex * 49157 + 7) >>> 0 },
        uSmokeInvModel: { value: new THREE.Matrix4() }, uSmokeScale: { value: scale },
        uSmokeRise: { value: SMOKE_RISE_M_S }, uSmokeDensity: { value: SMOKE_DENSITY }, uSmokeColor: { value: color },
      },
      vertexShader: smoke_vert, fragmentShader: smoke_frag,
      transparent: true, depthWrite: false, blending: THREE.NormalBlending, side: THREE.BackSide,
    });
    const g = new THREE.BoxGeometry(2, 1, 2);
    g.translate(0, 0.5, 0);
    this.mesh = new THREE.Mesh(g, this.material);
    this.mesh.name = `smoke_${site.name}`;
    this.mesh.scale.copy(scale);
    this.mesh.position.copy(foot);
    this.mesh.renderOrder = 11;        // after the flame (10), before the sparks (12)
    this.mesh.frustumCulled = false;
    this.mesh.castShadow = false;
    this.mesh.updateMatrixWorld(true);
  }

  update(t: number): void {
    const u = this.material.uniforms;
    u.uSmokeTime.value = t;
    this.mesh.updateMatrixWorld(true);
    u.uSmokeInvModel.value.copy(this.mesh.matrixWorld).invert();
  }
}
