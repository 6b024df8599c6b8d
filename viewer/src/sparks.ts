// Sparks: a few embers per bonfire, GPU points whose every property is a hash of (index,
// cycle, seed) evaluated at t in shaders/sparks_vert.glsl: no CPU state that depends on the
// frame history, so `takigi render --time T` draws the same embers every time.
import * as THREE from 'three';
import type { Fire } from './lights';
import type { FireSite } from './bundle';
import { FLAME_GAIN, FIRE_TEMPERATURE_K, registerFireChunks } from './fire';
import sparks_vert from './shaders/sparks_vert.glsl?raw';
import sparks_frag from './shaders/sparks_frag.glsl?raw';

/** Embers per fire (at any time about 60 % of them are alive). */
export const SPARKS_PER_FIRE = 40;
/** Drawn ember diameter, m (a real ember is ~1-3 mm; its glow and motion blur read larger). */
export const SPARK_SIZE_M = 0.012;

export class Sparks {
  readonly points: THREE.Points;
  readonly material: THREE.ShaderMaterial;
  constructor(public site: FireSite, fire: Fire, seed: number, flameMean: THREE.Vector3) {
    registerFireChunks();
    const idx = new Float32Array(SPARKS_PER_FIRE).map((_, i) => i);
    const g = new THREE.BufferGeometry();
    g.setAttribute('aSparkIndex', new THREE.BufferAttribute(idx, 1));
    g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(SPARKS_PER_FIRE * 3), 3));  // unused: the shader places them
    const base = site.center.clone();
    base.y = Math.min(site.rimHeight - 0.05, site.center.y - 0.5 * fire.flameHeight);
    this.material = new THREE.ShaderMaterial({
      name: 'takigi-sparks',
      uniforms: {
        uSparkTime: { value: 0 }, uSparkSeed: { value: (seed * 6151 + site.fireIndex * 92821 + 13) >>> 0 },
        uSparkBase: { value: base }, uSparkRadius: { value: site.diameter * 0.5 }, uSparkHeight: { value: fire.flameHeight },
        uSparkSize: { value: SPARK_SIZE_M }, uSparkPixels: { value: 360 }, uSparkSignal: { value: 1 },
        uSparkTempK: { value: FIRE_TEMPERATURE_K },
        // an ember at 1850 K glows like the flame's core (its mean radiance x 2: the core of a
        // flame is brighter than its mean), x the display gain of the flame
        uSparkGain: { value: flameMean.clone().multiplyScalar(2 * FLAME_GAIN) },
      },
      vertexShader: sparks_vert, fragmentShader: sparks_frag,
      transparent: true, depthWrite: false, blending: THREE.AdditiveBlending,
    });
    this.points = new THREE.Points(g, this.material);
    this.points.name = `sparks_${site.name}`;
    this.points.frustumCulled = false;
    this.points.renderOrder = 12;
  }

  update(t: number, s: number, bufferHeight: number): void {
    const u = this.material.uniforms;
    u.uSparkTime.value = t;
    u.uSparkSignal.value = s;
    u.uSparkPixels.value = 0.5 * bufferHeight;
  }
}
