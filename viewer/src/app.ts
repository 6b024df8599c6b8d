// The firelit stage: assembles the bundle's parts, the BTF costume, lights, flames, PCSS
// shadows, floor reflection, tone mapping, cameras and the panel (docs/viewer.md).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import type { Bundle, CameraPreset } from './bundle';
import { buildAtlas, type BtfAtlas } from './btfAtlas';
import { createBtfMaterial } from './btfMaterial';
import { LightRig, type FireMode, type LightSetData, type StaticMode } from './lights';
import { Flame } from './fire';
import { Sparks } from './sparks';
import { Smoke } from './smoke';
import { AnalyticSurface } from './floor';
import { unionCamera } from './eyeUnion';
import { registerChunks } from './shaders';
import { FollowCamera, Performance, findClip } from './performance';
import { SkyBackdrop } from './sky';
import { adapt, setNightVision, stageIrradiance, type Adaptation } from './adaptation';
import { attachLiveCloth, type ClothData, type LiveCloth } from './cloth/live';
import { Musicians } from './musicians';

export const TONE_MAPPINGS: Record<string, THREE.ToneMapping> = {
  agx: THREE.AgXToneMapping, neutral: THREE.NeutralToneMapping, aces: THREE.ACESFilmicToneMapping, none: THREE.NoToneMapping,
};

/** Exposure for a night scene from the bundle's own lights: a 0.4-albedo surface at the
 *  performer's chest, lit by the mean bonfire light (E = I / d^2, s = 1) plus half of the
 *  static lights, maps to 0.08 before tone mapping (a low key: Takigi Noh is seen at night;
 *  mid-grey 0.18 would make the dusk look like day). Deterministic: no image statistics. */
export function autoExposure(b: Bundle, set: LightSetData | null): number {
  const lum = (v: THREE.Vector3) => 0.2126 * v.x + 0.7152 * v.y + 0.0722 * v.z;
  const p = new THREE.Vector3(...(b.json.performer?.position_m ?? [0, b.floorHeight, 0])).add(new THREE.Vector3(0, 1.0, 0));
  let E = 0;
  for (const f of b.fire.fires) E += lum(f.intensity) / Math.max(f.position.distanceToSquared(p), 0.25);
  if (set) for (const l of set.lights) E += 0.5 * lum(l.E);
  return E > 0 ? (0.08 * Math.PI) / (0.4 * E) : 1;
}

export interface ViewerOptions {
  width?: number; height?: number; pixelRatio?: number; preserveDrawingBuffer?: boolean;
  toneMapping?: string; exposure?: number; camera?: string; shadows?: boolean; reflection?: boolean;
  fireMode?: FireMode; staticMode?: StaticMode; seed?: number; skyTime?: number; skyRate?: number;
  /** false: the performer stays in its bind pose (kamae) whatever t (?motion=off). */
  motion?: boolean;
  /** The live garment (bundle.json cloth, cloth/live.ts; null: the skinned robe) and the most
   *  cloth steps a frame may take (undefined: every step to t, as render mode needs). */
  cloth?: ClothData | null; clothMaxSteps?: number;
}

export class App {
  readonly renderer: THREE.WebGLRenderer;
  readonly scene = new THREE.Scene();
  readonly camera: THREE.PerspectiveCamera;
  readonly controls: OrbitControls;
  readonly rig: LightRig;
  readonly atlas: BtfAtlas;
  readonly flames: Flame[] = [];
  /** Embers and smoke over each flame (sparks.ts, smoke.ts), in the order of `flames`. */
  readonly sparks: Sparks[] = [];
  readonly smoke: Smoke[] = [];
  readonly fabric: THREE.Mesh[] = [];
  readonly btfMaterial: THREE.ShaderMaterial;
  physicalMaterial: THREE.MeshPhysicalMaterial | null = null;
  costumeMode: 'btf' | 'physical' = 'btf';
  floor: AnalyticSurface | null = null;
  floorMesh: THREE.Mesh | null = null;
  /** Every mesh drawn with the reflecting floor material (main stage, atoza, jiutai-za, bridge):
   *  all hidden while the mirror image is rendered, so none samples the target it is drawn into. */
  readonly reflectiveMeshes: THREE.Mesh[] = [];
  /** The performer's animation on the viewer clock (null: the bundle has none). */
  performance: Performance | null = null;
  /** The hayashi, chorus and koken on their clip (musicians.ts; null: the bundle has none). */
  musicians: Musicians | null = null;
  /** The maiginu as live cloth (null: the skinned robe). */
  cloth: LiveCloth | null = null;
  /** Set while a camera preset of kind "follow" is in force. */
  follow: FollowCamera | null = null;
  private followJoint: FollowCamera | null = null;
  time = 0;
  /** The exposure that `exposure = 1` means (autoExposure; under the continuous sky the eye's
   *  adaptation at the current sky time, adaptation.ts); the panel and ?exposure= scale it. */
  baseExposure = 1;
  /** The panel's / ?exposure='s factor over baseExposure. */
  exposureScale = 1;
  /** The continuous sky's background, stars and moon (null: no sky series with panoramas). */
  readonly skyBackdrop: SkyBackdrop | null = null;
  /** The adaptation in force (null: not under the continuous sky). */
  adaptation: Adaptation | null = null;
  private readonly staticBackground: THREE.Texture | THREE.Color | null;
  seed: number;
  reflectionOn: boolean;
  /** Near-field fires that light the costume and floor, strongest first (quality tiers, quality.ts). */
  maxFires = Infinity;
  /** The quality tier in force (quality.ts; 'high' unless a budget or ?quality= chose another). */
  tier = 'high';
  /** The camera the shared per-frame passes (the mirror) use in a WebXR session (eyeUnion.ts). */
  readonly eyesUnion = new THREE.PerspectiveCamera();
  /** Compile/link logs of programs that failed (renderer.debug.onShaderError). */
  readonly shaderErrors: string[] = [];

  constructor(public bundle: Bundle, container: HTMLElement, public opts: ViewerOptions = {}) {
    registerChunks();
    const w = opts.width ?? container.clientWidth ?? 1280, h = opts.height ?? container.clientHeight ?? 720;
    this.renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: opts.preserveDrawingBuffer ?? false, powerPreference: 'high-performance' });
    this.renderer.setPixelRatio(opts.pixelRatio ?? Math.min(window.devicePixelRatio, 2));
    this.renderer.setSize(w, h);
    this.renderer.outputColorSpace = THREE.SRGBColorSpace;
    this.renderer.toneMapping = TONE_MAPPINGS[opts.toneMapping ?? 'agx'] ?? THREE.AgXToneMapping;
    this.renderer.toneMappingExposure = opts.exposure ?? 1;   // times autoExposure(), set below
    this.renderer.shadowMap.enabled = opts.shadows ?? true;
    this.renderer.shadowMap.type = THREE.BasicShadowMap;   // its getShadow is replaced by PCSS (pcss.glsl)
    // A shader that fails to compile must become the page's error, not a black costume.
    this.renderer.debug.onShaderError = (gl, program, vs, fs) => {
      const log = [gl.getProgramInfoLog(program), gl.getShaderInfoLog(vs), gl.getShaderInfoLog(fs)].filter(Boolean).join('\n');
      this.shaderErrors.push(log.slice(0, 2000));
    };
    container.appendChild(this.renderer.domElement);
    this.seed = opts.seed ?? Number(bundle.seeds.fire ?? 0);
    this.reflectionOn = opts.reflection ?? true;

    const b = bundle;
    // background: the panorama (bundle environment.background)
    if (b.background) {
      this.scene.background = b.background;
      this.scene.backgroundIntensity = b.backgroundExposure;
      this.scene.backgroundRotation.set(0, THREE.MathUtils.degToRad(b.backgroundRotate), 0);
    } else this.scene.background = new THREE.Color(0x05060a);

    this.scene.add(b.stage.scene, b.performer.scene, b.bonfires.scene);
    if (b.musicians) { this.musicians = new Musicians(b.musicians); this.scene.add(this.musicians.root); }
    const stageCenter = new THREE.Vector3(0, b.floorHeight + 1.0, 0);
    this.rig = new LightRig(b.panorama, b.sky, b.fire, stageCenter);
    if (opts.fireMode) this.rig.state.fireMode = opts.fireMode;
    if (opts.staticMode && (opts.staticMode === 'panorama' ? b.panorama : b.sky)) this.rig.state.staticMode = opts.staticMode;
    if (opts.skyTime !== undefined) this.rig.state.skyStart = opts.skyTime;
    if (opts.skyRate !== undefined) this.rig.state.skyRate = opts.skyRate;
    this.rig.state.skyTime = this.rig.skyTimeAt(0);
    this.scene.add(this.rig.group);
    this.baseExposure = autoExposure(b, this.rig.staticSet());
    this.exposureScale = opts.exposure ?? 1;
    this.renderer.toneMappingExposure = this.baseExposure * this.exposureScale;
    this.staticBackground = this.scene.background as THREE.Texture | THREE.Color | null;
    if (b.skyView?.panoramas && b.sky) {
      this.skyBackdrop = new SkyBackdrop(b.skyView, b.sky);
      this.scene.add(this.skyBackdrop.group);
    }

    // costume: BTF atlas + material on the fabric meshes
    this.atlas = buildAtlas(b.btfs);
    const matIndex = new Map(b.btfs.map((m, i) => [m.name, i]));
    const slotMaterial = new Array(8).fill(0), slotScale = Array.from({ length: 8 }, () => new THREE.Vector2(1, 1)), slotPattern = new Array(8).fill(false);
    for (const s of b.slots) { slotMaterial[s.index] = matIndex.get(s.material)!; slotScale[s.index] = s.scale; slotPattern[s.index] = s.diffuse === 'pattern'; }
    this.btfMaterial = createBtfMaterial({ atlas: this.atlas, rig: this.rig, mask: b.mask, pattern: b.pattern, slotMaterial, slotScale, slotPattern });
    for (const name of b.fabricMeshes) {
      b.performer.scene.getObjectByName(name)!.traverse((o) => {
        if ((o as THREE.Mesh).isMesh) { const m = o as THREE.Mesh; m.material = this.btfMaterial; this.fabric.push(m); }
      });
    }
    b.performer.scene.traverse((o) => { if ((o as THREE.Mesh).isMesh) { o.castShadow = true; o.receiveShadow = true; o.frustumCulled = false; } });
    b.stage.scene.traverse((o) => { if ((o as THREE.Mesh).isMesh) { o.castShadow = true; o.receiveShadow = true; } });
    b.bonfires.scene.traverse((o) => { if ((o as THREE.Mesh).isMesh) { o.castShadow = false; o.receiveShadow = true; } });

    // analytic stage materials (the hinoki floor), with the planar reflection on butai_floor
    const floorNode = b.stage.scene.getObjectByName('butai_floor')!;
    for (const a of b.analytic) {
      let surface: AnalyticSurface | null = null;
      b.stage.scene.traverse((o) => {
        const m = o as THREE.Mesh;
        if (!m.isMesh) return;
        const mats = Array.isArray(m.material) ? m.material : [m.material];
        if (!mats.some((x) => x.name === a.gltfMaterial)) return;
        let underFloor = false;
        for (let p: THREE.Object3D | null = m; p; p = p.parent) if (p === floorNode) underFloor = true;
        if (!surface) {
          const box = new THREE.Box3().setFromObject(floorNode);
          const size = Math.max(box.max.x - box.min.x, box.max.z - box.min.z) * 1.05;
          const res = Math.min(1024, Math.max(256, Math.round((opts.height ?? h) * 0.75)));
          surface = new AnalyticSurface(mats[0] as THREE.MeshStandardMaterial, a, this.rig, underFloor ? { y: box.max.y, size, resolution: res } : null);
          if (surface.reflector) { this.floor = surface; this.floorMesh = m; }
        }
        m.material = surface.material;
        if (surface.reflector) this.reflectiveMeshes.push(m);
      });
    }

    // flames
    for (const site of b.fireSites) {
      const f = new Flame(site, b.fire.fires[site.fireIndex], this.seed);
      this.flames.push(f);
      this.scene.add(f.mesh);
      const sp = new Sparks(site, f.fire, this.seed, f.meanRadiance), sm = new Smoke(site, f.fire, this.seed);
      this.sparks.push(sp); this.smoke.push(sm);
      this.scene.add(sm.mesh, sp.points);
    }

    // animation: the performer's glTF animation (bundle.json performance, else the file's
    // first) on the viewer clock; the follow camera's joint is read in the bind pose first
    const followName = b.cameras.find((c) => c.kind === 'follow')?.followJoint ?? 'Hips';
    const fj = b.performer.scene.getObjectByName(followName);
    if (fj) this.followJoint = new FollowCamera(fj);
    const clip = findClip(b.performer.animations, b.performance?.animation ?? null);
    if (clip && opts.motion !== false) this.performance = new Performance(b.performer.scene, clip, b.performance);
    if (opts.cloth && this.performance) this.cloth = attachLiveCloth(opts.cloth, b.performer.scene, this.performance, this.btfMaterial, this.fabric, opts.clothMaxSteps);

    // camera
    this.camera = new THREE.PerspectiveCamera(45, w / h, 0.05, 200);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = false;
    this.setCamera(opts.camera ?? b.defaultCamera);
    this.scene.fog = null;
  }

  cameraPresets(): CameraPreset[] { return this.bundle.cameras; }

  /** The background panorama is one image (bundle.json environment.background, with its
   *  time_local); under a sky series it is scaled by the total irradiance of the sky frame in
   *  force over that of the background's own frame, so the backdrop darkens into the night
   *  with the lights (an approximation: its colour does not change). */
  backgroundScale(): number {
    const sky = this.bundle.sky;
    const cur = this.rig.state.staticMode === 'sky' ? this.rig.skyFrame() : null;
    if (!sky || !cur) return 1;
    const tl = String(this.bundle.json.environment?.background?.time_local ?? '');
    const ref = sky.find((f) => f.timeLocal === tl) ?? sky[0];
    const tot = (f: { set: LightSetData }) => f.set.lights.reduce((a, l) => a + 0.2126 * l.E.x + 0.7152 * l.E.y + 0.0722 * l.E.z, 0);
    const r = tot(ref);
    return r > 0 ? tot(cur) / r : 1;
  }

  /** The panel's exposure factor (x the adaptive or automatic base exposure). */
  setExposureScale(v: number): void {
    this.exposureScale = v;
    this.renderer.toneMappingExposure = this.baseExposure * v;
  }

  /** The sky state at the current sky time: under the continuous sky, the background mixed from
   *  the two frames around it (the light sets' weights), stars and moon, and the exposure of an
   *  adapted eye (adaptation.ts); otherwise the one background scaled by backgroundScale(). */
  applySky(): void {
    const sb = this.skyBackdrop, st = this.rig.state;
    const on = !!sb && st.staticMode === 'sky';
    if (sb) sb.group.visible = on;
    if (!sb || !on) {
      this.adaptation = null;
      if (sb) this.scene.background = this.staticBackground;
      this.scene.backgroundIntensity = this.bundle.backgroundExposure * this.backgroundScale();
      return;
    }
    sb.update(this.renderer, st.skyTime, this.rig.skyBlendNow()!);
    this.scene.background = sb.cube!.texture;
    const chest = new THREE.Vector3(...(this.bundle.json.performer?.position_m ?? [0, this.bundle.floorHeight, 0])).add(new THREE.Vector3(0, 1.0, 0));
    const E = stageIrradiance(chest, this.bundle.fire.fires, st.fireMode === 'off' ? 0 : st.fireScale, this.rig.staticSet().lights, st.staticScale);
    const a = adapt(E, sb.meanUp * this.bundle.backgroundExposure);
    this.adaptation = a;
    this.baseExposure = a.exposure;
    this.renderer.toneMappingExposure = a.exposure * this.exposureScale;
    this.scene.backgroundIntensity = this.bundle.backgroundExposure * a.backgroundScale;
    sb.setScale(a.backgroundScale);
  }

  setCamera(name: string): void {
    const c = this.bundle.cameras.find((x) => x.name === name) ?? this.bundle.cameras[0];
    this.camera.fov = c.fov; this.camera.near = c.near; this.camera.far = c.far;
    this.camera.position.copy(c.position);
    this.controls.target.copy(c.target);
    this.camera.lookAt(c.target);
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.follow = c.kind === 'follow' && this.followJoint ? this.followJoint : null;
    if (this.follow) { this.follow.reset(); this.follow.update(this.camera, this.controls.target); this.controls.update(); }
  }

  /** World positions of named nodes (joints) at time t, for tests (window.takigi.jointWorldPositions). */
  jointWorldPositions(names: string[], t: number): Record<string, number[]> {
    this.setTime(t);
    const out: Record<string, number[]> = {};
    const v = new THREE.Vector3();
    for (const n of names) {
      const o = this.bundle.performer.scene.getObjectByName(n);
      if (!o) throw new Error(`the performer has no node "${n}"`);
      o.getWorldPosition(v);
      out[n] = [v.x, v.y, v.z];
    }
    return out;
  }

  /** World positions of skinned vertices (primitive `prim` of mesh node `node`) at time t, as
   *  three.js skins them (SkinnedMesh.getVertexPosition: the same bone matrices as the GPU). */
  skinnedVertices(node: string, prim: number, indices: number[], t: number): number[][] {
    this.setTime(t);
    const n = this.bundle.performer.scene.getObjectByName(node);
    if (!n) throw new Error(`the performer has no node "${node}"`);
    const meshes: THREE.SkinnedMesh[] = [];
    n.traverse((o) => { if ((o as THREE.SkinnedMesh).isSkinnedMesh) meshes.push(o as THREE.SkinnedMesh); });
    const m = meshes[prim];
    if (!m) throw new Error(`node "${node}" has no skinned primitive ${prim}`);
    m.skeleton.update();
    const v = new THREE.Vector3();
    return indices.map((i) => { m.getVertexPosition(i, v); m.localToWorld(v); return [v.x, v.y, v.z]; });
  }

  setSize(w: number, h: number): void {
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  /** The costume drawn with three.js's MeshPhysicalMaterial (anisotropy): the benchmark baseline. */
  setCostumeMode(mode: 'btf' | 'physical'): void {
    if (mode === 'physical' && !this.physicalMaterial) {
      this.physicalMaterial = new THREE.MeshPhysicalMaterial({
        name: 'baseline-physical', map: this.bundle.pattern, roughness: 0.35, metalness: 0.7,
        anisotropy: 0.8, anisotropyRotation: 0, side: THREE.DoubleSide });
    }
    this.costumeMode = mode;
    for (const m of this.fabric) m.material = mode === 'btf' ? this.btfMaterial : this.physicalMaterial!;
  }

  /** Advance everything to viewer time t (seconds): lights, flicker, flames, animation. */
  setTime(t: number): void {
    this.time = t;
    this.rig.update(t);
    if (this.maxFires < this.rig.fireLights.length) {   // a lower quality tier: only the strongest fires light
      this.rig.uniforms.uNumFires.value = Math.min(this.rig.uniforms.uNumFires.value, this.maxFires);
      this.rig.fireLights.forEach((l, rank) => { if (rank >= this.maxFires) l.intensity = 0; });
    }
    this.applySky(); setNightVision(this.adaptation);   // the scotopic shift of this adaptation (adaptation.ts)
    for (const f of this.flames) f.update(t, this.rig.state.fireMode === 'off' ? 0 : this.rig.signal(f.site.fireIndex, t) * this.rig.state.fireScale);
    const bufH = this.renderer.getDrawingBufferSize(new THREE.Vector2()).y;
    this.flames.forEach((f, i) => { this.sparks[i].update(t, f.material.uniforms.uFireSignal.value, bufH); this.smoke[i].update(t); });
    if (this.performance) this.performance.pose(t);
    if (this.musicians) this.musicians.pose(t);
    this.scene.updateMatrixWorld(true);
    if (this.follow) { this.follow.update(this.camera, this.controls.target); this.camera.updateMatrixWorld(true); }
  }

  /** The live cloth to the clock before a frame is drawn (only drawn frames step it: the test
   *  hooks that pose the figure at many times do not); the figure is then posed at the drawn
   *  step's time where the step runs in the worker (LiveCloth.poseTime), or at t again if the
   *  cloth posed it at its steps' times (tracks from the skeleton). */
  syncCloth(): void {
    if (!this.cloth) return;
    this.cloth.advanceTo(this.time);
    // the figure wears the drawn cloth: posed at the drawn step's time (the worker's step is a
    // frame or so behind the clock), and the follow camera follows the figure as drawn
    const tp = this.cloth.poseTime(this.time);
    if ((this.cloth.takePosed() || tp !== this.time) && this.performance) {
      this.performance.pose(tp);
      this.bundle.performer.scene.updateMatrixWorld(true);
      if (this.follow) { this.follow.update(this.camera, this.controls.target); this.camera.updateMatrixWorld(true); }
    }
  }

  render(): void {
    this.syncCloth();
    // In a WebXR session one mirror image serves both eyes: it is rendered from the union camera
    // of the eyes (eyeUnion.ts: behind their centre, its frustum holding both), docs/exhibit.md "Frame budget".
    const xr = this.renderer.xr;
    let view: THREE.Camera = this.camera;
    if (xr.enabled && xr.isPresenting) { xr.updateCamera(this.camera); view = unionCamera(xr.getCamera(), this.eyesUnion); }
    const sm = this.renderer.shadowMap, auto = sm.autoUpdate;
    // the mirror pass renders this frame's shadow maps first (floor.ts); the main render reuses them
    if (this.floor && this.reflectionOn && this.floor.updateReflection(this.renderer, this.scene, view, this.reflectiveMeshes)) sm.autoUpdate = false;
    if (this.floor) this.floor.material.uniforms.uReflStrength.value = this.reflectionOn ? 1 : 0;
    try { this.renderer.render(this.scene, this.camera); } finally { sm.autoUpdate = auto; }
  }

  /** ID pass for tests: costume = (1, slot * 32 / 255, 0), other performer parts = white,
   *  stage = green, bonfire baskets = (0, 0.5, 0.5), musicians = (0.5, 0, 0.5), visible flame = blue, background black. */
  renderIds(): void {
    this.syncCloth();
    const saved = new Map<THREE.Object3D, THREE.Material | THREE.Material[]>();
    const flat = (c: number[]) => new THREE.MeshBasicMaterial({ color: new THREE.Color().setRGB(c[0], c[1], c[2], THREE.SRGBColorSpace), side: THREE.DoubleSide });
    const stageM = flat([0, 1, 0]), baskets = flat([0, 0.5, 0.5]), body = flat([1, 1, 1]);
    const costume = new THREE.ShaderMaterial({
      uniforms: { uMask: { value: this.bundle.mask } }, side: THREE.DoubleSide, toneMapped: false,
      vertexShader: `#include <common>\n#include <skinning_pars_vertex>\nvarying vec2 vUv;\nvoid main(){ vUv = uv;\n#include <skinbase_vertex>\n#include <begin_vertex>\n#include <skinning_vertex>\n#include <project_vertex>\n}`,
      fragmentShader: `uniform sampler2D uMask; varying vec2 vUv; void main(){ float s = floor(texture2D(uMask, vUv).r * 255.0 + 0.5); gl_FragColor = vec4(1.0, s * 32.0 / 255.0, 0.0, 1.0); }`,
    });
    const swap = (root: THREE.Object3D, m: THREE.Material) => root.traverse((o) => { const x = o as THREE.Mesh; if (x.isMesh) { saved.set(x, x.material); x.material = m; } });
    swap(this.bundle.stage.scene, stageM);
    swap(this.bundle.bonfires.scene, baskets);
    swap(this.bundle.performer.scene, body);
    const musiciansM = flat([0.5, 0, 0.5]), unswapMusicians = this.musicians?.swapMaterial(musiciansM);   // musicians = (0.5, 0, 0.5)
    for (const m of this.fabric) m.material = costume;
    const fireMats = this.flames.map((f) => {
      const m = f.material.clone(); m.defines = { ...m.defines, TAKIGI_ID: 1 }; m.blending = THREE.NormalBlending; m.transparent = false; m.depthWrite = true;
      m.uniforms = f.material.uniforms; m.toneMapped = false; saved.set(f.mesh, f.material); f.mesh.material = m; return m;
    });
    const fx = [...this.sparks.map((x) => x.points), ...this.smoke.map((x) => x.mesh)], fxVisible = fx.map((o) => o.visible);
    fx.forEach((o) => { o.visible = false; });         // sparks and smoke are not part of the ID pass
    const bg = this.scene.background, tm = this.renderer.toneMapping, sh = this.renderer.shadowMap.enabled;
    const skyVisible = this.skyBackdrop?.group.visible ?? false;
    if (this.skyBackdrop) this.skyBackdrop.group.visible = false;     // stars and moon are background
    this.scene.background = new THREE.Color(0, 0, 0);
    this.renderer.toneMapping = THREE.NoToneMapping;
    this.renderer.render(this.scene, this.camera);
    this.scene.background = bg; this.renderer.toneMapping = tm; this.renderer.shadowMap.enabled = sh;
    if (this.skyBackdrop) this.skyBackdrop.group.visible = skyVisible;
    for (const [o, m] of saved) (o as THREE.Mesh).material = m;
    unswapMusicians?.(); musiciansM.dispose();
    fx.forEach((o, i) => { o.visible = fxVisible[i]; });
    [stageM, baskets, body, costume, ...fireMats].forEach((m) => m.dispose());
  }
}
