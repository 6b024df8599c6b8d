// The hayashi, the chorus and the koken (bundle.json `musicians`, docs/music.md "The musicians
// on stage"): their glTF added to the scene, lit and shadowed like the stage, and posed at the
// viewer's one clock by its animation `musicians` (a pure function of t, as the performer:
// performance.ts Performance.pose), so render mode, scrubbing and `takigi render` agree.
import * as THREE from 'three';
import { GLTFLoader, type GLTF } from 'three/addons/loaders/GLTFLoader.js';
import { BundleError } from './errors';
import { fetchBytes, type FileCheck } from './fetching';
import { Performance } from './performance';

export interface MusicianFigure { name: string; role: string; instrument: string | null; node: string }
export interface MusiciansData { gltf: GLTF; rel: string; animation: string; duration: number; figures: MusicianFigure[] }

/** Load bundle.json `musicians` (null when the bundle has none: built with --no-musicians, or older). */
export async function loadMusicians(j: any, base: string, files: Record<string, FileCheck>): Promise<MusiciansData | null> {
  const m = j.musicians;
  if (!m) return null;
  const P = 'bundle.json: musicians';
  const rel = m.gltf;
  if (typeof rel !== 'string' || !rel || rel.startsWith('/') || /^[a-z]+:/i.test(rel) || rel.split('/').includes('..'))
    throw new BundleError(P, `gltf ${JSON.stringify(rel)} must be a relative path inside the bundle`);
  const url = new URL(rel, base).href;
  const buf = await fetchBytes(url, rel, files[rel]);
  let gltf: GLTF;
  try {
    gltf = await new GLTFLoader().parseAsync(buf, new URL('.', url).href);
  } catch (e) {
    throw new BundleError(rel, `is not a valid glTF 2.0 file (${(e as Error).message}); rebuild the bundle`);
  }
  const animation = String(m.animation ?? 'musicians');
  const clip = gltf.animations.find((a) => a.name === animation);
  if (!clip) throw new BundleError(rel, `has no animation named "${animation}" (bundle.json musicians.animation); rebuild the bundle`);
  const figures: MusicianFigure[] = (Array.isArray(m.figures) ? m.figures : []).map((f: any) => ({
    name: String(f.name), role: String(f.role), instrument: f.instrument ?? null, node: String(f.node ?? f.name) }));
  for (const f of figures)
    if (!gltf.scene.getObjectByName(f.node)) throw new BundleError(rel, `has no node named "${f.node}" (bundle.json musicians.figures); rebuild the bundle`);
  return { gltf, rel, animation, duration: Number(m.duration_s ?? clip.duration), figures };
}

/** The figures in the scene: shadows cast and received, their clip on the clock. */
export class Musicians {
  readonly root: THREE.Object3D;
  readonly motion: Performance;

  constructor(readonly data: MusiciansData) {
    this.root = data.gltf.scene;
    this.root.name = 'musicians_scene';
    this.root.traverse((o) => { if ((o as THREE.Mesh).isMesh) { o.castShadow = true; o.receiveShadow = true; } });
    const clip = data.gltf.animations.find((a) => a.name === data.animation)!;
    this.motion = new Performance(this.root, clip, null);
  }

  get visible(): boolean { return this.root.visible; }
  set visible(v: boolean) { this.root.visible = v; }

  /** Pose every figure at performance time t (seconds; the last pose holds past the end). */
  pose(t: number): void { if (this.root.visible) this.motion.pose(t); }

  /** World position of a named node (a joint) at the pose last set, for tests. */
  nodeWorld(name: string): number[] {
    const o = this.root.getObjectByName(name);
    if (!o) throw new Error(`the musicians have no node "${name}"`);
    const v = new THREE.Vector3();
    o.getWorldPosition(v);
    return [v.x, v.y, v.z];
  }

  /** For the ID pass (App.renderIds): every figure drawn with `m`; returns the restore. */
  swapMaterial(m: THREE.Material): () => void {
    const saved = new Map<THREE.Mesh, THREE.Material | THREE.Material[]>();
    this.root.traverse((o) => { const x = o as THREE.Mesh; if (x.isMesh) { saved.set(x, x.material); x.material = m; } });
    return () => { for (const [x, mat] of saved) x.material = mat; };
  }
}
