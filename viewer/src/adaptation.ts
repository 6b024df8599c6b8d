// Exposure that adapts as an eye does (docs/lighting.md "Eye adaptation"): a pure function of
// the sky state at the current sky time and the fires, no image statistics and no frame history,
// so `takigi render` repeats.
//
// 1. Adaptation luminance of the scene, L_a (cd/m^2): the log-mean of the stage's luminance (a
//    0.4-albedo surface at the performer's chest lit by the mean fire light, E = I / d^2, and by
//    half the static light) and of the sky's (the background's mean over the dome), the sky
//    weighted SKY_WEIGHT (an assumption: the audience looks at the stage).
// 2. Exposure k = LOW_KEY alpha(L_a) / Y_a: L_a maps to the key alpha, which falls for dim
//    scenes as the eye's brightness does, by Krawczyk, Myszkowski and Seidel, "Lightness
//    perception in tone reproduction for high dynamic range images", Computer Graphics Forum
//    24(3), 2005, eq. 11: alpha(L_a) = 1.03 - 2 / (2 + log10(L_a + 1)) (0.03 in the dark,
//    ~0.72 in daylight), times LOW_KEY: the project's low-key picture of a night performance
//    (a fire-lit 0.4-albedo chest near 0.1 before tone mapping, as the fixed exposure had it;
//    night renderings are shown darker than the adapted scene, cf. Thompson, Shirley and
//    Ferwerda, "A spatial post-processing algorithm for images of night scenes", JGT 2002).
//    The mapped adaptation luminance stays <= 0.73 LOW_KEY whatever the sky time: no white-out.
// 3. The sky itself is seen with a local adaptation (the eye looking up adapts mostly to it:
//    Ledda, Santos and Chalmers, "A local model of eye adaptation for high dynamic range images",
//    Afrigraph 2004): L_bg = L_a^(1 - LOCAL) L_sky^LOCAL, exposure BG_KEY alpha(L_bg) / Y_bg,
//    applied to background, stars and moon as a factor over k. The dusk sky is then brighter
//    than the stage, and the night sky, ~50x below the fire-lit stage, dark blue, not black.
// 4. Night vision: where the eye, adapted to L_a and locally to a pixel's own luminance, is in
//    the mesopic or scotopic range, the rods take over: colours fade and shift towards blue
//    (shaders/night_vision.glsl: Larson et al. 1997's scotopic luminance, Jensen et al. 2001's
//    blue shift). installNightVision() puts it in front of three.js's tone mapping in every
//    material; setNightVision(a) sets it from the adaptation in force (null: off).
import * as THREE from 'three';
import night_vision from './shaders/night_vision.glsl?raw';

export const K_M = 683;          // lm/W: Y x 683 = cd/m^2 (conventions.md)
export const SKY_WEIGHT = 0.1;
export const LOCAL = 0.75;
export const LOW_KEY = 0.2;
export const BG_KEY = 0.5;
export const STAGE_ALBEDO = 0.4;

/** Krawczyk et al. (2005) eq. 11: the key for adaptation luminance La (cd/m^2). */
export function krawczykKey(La: number): number {
  return 1.03 - 2 / (2 + Math.log10(Math.max(La, 0) + 1));
}

export interface Adaptation {
  /** luminances, cd/m^2 */
  stage: number; sky: number; scene: number; background: number;
  /** what Y_a and Y_bg map to before tone mapping (LOW_KEY / BG_KEY x Krawczyk's alpha) */
  key: number; backgroundKey: number;
  /** tone-mapping exposure (scene-linear W m^-2 sr^-1 in) and the background's factor over it */
  exposure: number; backgroundScale: number;
}

/** The adaptation for a stage irradiance E (W m^-2, luminance-weighted) and a sky whose mean
 *  dome luminance is Ysky (W m^-2 sr^-1, luminance-weighted). */
export function adapt(stageE: number, Ysky: number): Adaptation {
  const tiny = 1e-12;
  const Ystage = Math.max(STAGE_ALBEDO * stageE / Math.PI, tiny), Ys = Math.max(Ysky, tiny);
  const Ya = Math.exp((1 - SKY_WEIGHT) * Math.log(Ystage) + SKY_WEIGHT * Math.log(Ys));
  const Ybg = Math.exp((1 - LOCAL) * Math.log(Ya) + LOCAL * Math.log(Ys));
  const key = LOW_KEY * krawczykKey(K_M * Ya), bgKey = BG_KEY * krawczykKey(K_M * Ybg);
  const exposure = key / Ya, bgExposure = bgKey / Ybg;
  return { stage: K_M * Ystage, sky: K_M * Ys, scene: K_M * Ya, background: K_M * Ybg, key, backgroundKey: bgKey,
           exposure, backgroundScale: bgExposure / exposure };
}

const lumV = (v: THREE.Vector3) => 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;

/** The stage irradiance autoExposure (app.ts) uses: the fires at their mean (s = 1) at the
 *  performer's chest plus half the static lights. */
export function stageIrradiance(chest: THREE.Vector3, fires: { position: THREE.Vector3; intensity: THREE.Vector3 }[], fireScale: number,
                                staticLights: { E: THREE.Vector3 }[], staticScale: number): number {
  let E = 0;
  for (const f of fires) E += fireScale * lumV(f.intensity) / Math.max(f.position.distanceToSquared(chest), 0.25);
  for (const l of staticLights) E += 0.5 * staticScale * lumV(l.E);
  return E;
}

/** The one uniform every material's tone mapping reads (night_vision.glsl): (log10 L_a, on,
 *  LOCAL, K_M). `enabled` = false turns the shift off (a comparison, a test). */
export const NIGHT_VISION: { value: THREE.Vector4; enabled: boolean } = { value: new THREE.Vector4(0, 0, LOCAL, K_M), enabled: true };
/** The same for three.js's background (the sky panorama), drawn at its own exposure
 *  (backgroundScale x the scene's): its x is lowered so that the local adaptation sees the
 *  sky's true luminance, not the brightened one (night_vision.glsl, step 1). */
export const NIGHT_VISION_BACKGROUND = { value: new THREE.Vector4(0, 0, LOCAL, K_M) };
const BACKGROUND_MATERIALS = new Set(['BackgroundCubeMaterial', 'BackgroundMaterial']);   // three.js WebGLBackground

let nightVisionInstalled = false;

/** Put the scotopic shift in front of three.js's tone mapping operator in every material
 *  (once, before the first program is compiled): the chunk is appended to
 *  tonemapping_pars_fragment, the operator's input goes through takigiNightShift, and every
 *  material's uniforms get NIGHT_VISION (shared, not copied) as it compiles. three.js is
 *  pinned; a changed chunk fails loudly. */
export function installNightVision(): void {
  if (nightVisionInstalled) return;
  const chunks = THREE.ShaderChunk as unknown as Record<string, string>;
  const call = 'gl_FragColor.rgb = toneMapping( gl_FragColor.rgb );';
  if (!chunks.tonemapping_fragment.includes(call)) {
    throw new Error('three.js tonemapping_fragment changed: the night-vision patch (viewer/src/adaptation.ts) needs updating');
  }
  chunks.tonemapping_fragment = chunks.tonemapping_fragment.replace(call, 'gl_FragColor.rgb = toneMapping( takigiNightShift( gl_FragColor.rgb ) );');
  chunks.tonemapping_pars_fragment += '\n' + night_vision;
  // A material whose own onBeforeCompile replaces this one reads the uniform as 0: no shift.
  THREE.Material.prototype.onBeforeCompile = function (this: THREE.Material, shader: THREE.WebGLProgramParametersWithUniforms) {
    shader.uniforms.takigiNightVision = BACKGROUND_MATERIALS.has(this.name) ? NIGHT_VISION_BACKGROUND : NIGHT_VISION;
  };
  nightVisionInstalled = true;
}

/** The night-vision uniform for the adaptation in force (null: none, e.g. a panorama light
 *  set with its fixed exposure: no shift). */
export function setNightVision(a: Adaptation | null): void {
  const on = a !== null && NIGHT_VISION.enabled;
  const x = on ? Math.log10(Math.max(a!.scene, 1e-12)) : 0;
  NIGHT_VISION.value.set(x, on ? 1 : 0, LOCAL, K_M);
  // (1 - LOCAL) x' + LOCAL log10(K_M Y scale) = (1 - LOCAL) x + LOCAL log10(K_M Y)
  const xb = on ? x - (LOCAL / (1 - LOCAL)) * Math.log10(Math.max(a!.backgroundScale, 1e-12)) : 0;
  NIGHT_VISION_BACKGROUND.value.set(xb, on ? 1 : 0, LOCAL, K_M);
}
