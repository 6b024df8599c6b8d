// WebXR immersive-vr through three.js's WebXRManager (docs/exhibit.md, "VR"): the
// viewer's loop runs on renderer.setAnimationLoop (main.ts), so the headset's frame callback
// drives it while a session runs; reference space `local-floor` at 1:1 (a metre in the
// bundle is a metre in the room); the visitor stands (or sits) at an audience position and
// moves between them with a controller's select or the keys 1-4 / n / p.
//
// The user camera lives in a `dolly` group: three.js composes the head pose with the camera's
// parent (WebXRManager.updateCamera), so moving the dolly to a seat moves the visitor. On
// exit the desktop camera (position, orientation, projection, orbit target) is restored.
import * as THREE from 'three';
import type { App } from './app';
import { unionCamera } from './eyeUnion';
import { FramePasses, type FrameCount } from './framePasses';

/** An audience position: where the visitor's floor is (x, floor y, z) and which way is ahead. */
export interface Seat { name: string; floor: THREE.Vector3; yaw: number }

/** Audience positions of a Noh stage in the bundle's frame (docs/conventions.md: front = +Z,
 *  west = -X, main-stage centre at x = z = 0, gravel at y = 0). shomen: in front; waki-shomen:
 *  the west side (the metsuke-pillar side, before the bridge); naka-shomen: the front-west
 *  corner, across the metsuke pillar; shiro_shoin: the bundle's preset of that name, its floor
 *  1.2 m (a seated eye) below the preset's eye. Each faces the stage centre. */
export function audienceSeats(app: App): Seat[] {
  const look = (x: number, z: number) => Math.atan2(x, z);   // yaw turning -Z towards the centre from (x, z)
  const seats: Seat[] = [
    { name: 'shomen', floor: new THREE.Vector3(0, 0, 7.5), yaw: look(0, 7.5) },
    { name: 'waki_shomen', floor: new THREE.Vector3(-7.5, 0, 0.5), yaw: look(-7.5, 0.5) },
    { name: 'naka_shomen', floor: new THREE.Vector3(-6, 0, 6), yaw: look(-6, 6) },
  ];
  const ss = app.bundle.cameras.find((c) => c.name === 'shiro_shoin');
  const p = ss ? ss.position : new THREE.Vector3(0, 1.7, 13);
  seats.push({ name: 'shiro_shoin', floor: new THREE.Vector3(p.x, Math.max(p.y - 1.2, 0), p.z), yaw: look(p.x, p.z) });
  return seats;
}

/** One XR frame as drawn: three's eye cameras (projection, viewport x y w h, world position and
 *  matrix), the device's view projections, the drawing buffer's and the canvas's size, and the
 *  union camera the shared mirror was drawn from (eyeUnion.ts). */
export interface XrFrameRecord {
  presenting: boolean;
  cameras: { projection: number[]; viewport: number[]; position: number[]; matrixWorld: number[] }[];
  views: number[][];
  drawingBuffer?: number[]; canvas?: number[];
  union?: { projection: number[]; matrixWorld: number[] };
}

export class XrMode {
  readonly dolly = new THREE.Group();
  readonly seats: Seat[];
  seat = 0;
  frames = 0;
  session: XRSession | null = null;
  /** The last XR frame's cameras (three's ArrayCamera) and the device's view projections. */
  last: XrFrameRecord = { presenting: false, cameras: [], views: [] };
  private saved: { pos: THREE.Vector3; quat: THREE.Quaternion; fov: number; near: number; far: number; target: THREE.Vector3 } | null = null;
  private captureWaiters: ((url: string) => void)[] = [];
  private timing: { n: number; ms: number[]; done: (ms: number[]) => void } | null = null;
  /** Per-frame pass counts and pass times of XR frames (framePasses.ts). */
  readonly passes: FramePasses;

  constructor(readonly app: App, seatName?: string) {
    this.dolly.name = 'takigi-xr-dolly';
    app.scene.add(this.dolly);
    this.dolly.add(app.camera);
    this.passes = new FramePasses(app);
    this.seats = audienceSeats(app);
    if (seatName) {
      const i = this.seats.findIndex((s) => s.name === seatName);
      if (i < 0) throw new Error(`URL parameter seat=${seatName}: no such audience position; positions: ${this.seats.map((s) => s.name).join(', ')}`);
      this.seat = i;
    }
    const xr = app.renderer.xr;
    xr.enabled = true;
    xr.setReferenceSpaceType('local-floor');
    xr.addEventListener('sessionend', () => this.restore());
    for (let i = 0; i < 2; i++) xr.getController(i).addEventListener('select', () => this.setSeat(this.seat + 1));
    window.addEventListener('keydown', (e) => {
      if (!this.session) return;
      if (e.key >= '1' && e.key <= String(this.seats.length)) this.setSeat(Number(e.key) - 1);
      else if (e.key === 'n') this.setSeat(this.seat + 1);
      else if (e.key === 'p') this.setSeat(this.seat - 1);
    });
  }

  async supported(): Promise<boolean> {
    return !!navigator.xr && (await navigator.xr.isSessionSupported('immersive-vr').catch(() => false));
  }

  /** Start an immersive-vr session (from a user gesture in a real browser: the button). */
  async enter(): Promise<void> {
    if (this.session) return;
    if (!navigator.xr) throw new Error('this browser has no WebXR (navigator.xr)');
    const session = await navigator.xr.requestSession('immersive-vr', { requiredFeatures: ['local-floor'] });
    const a = this.app;
    this.saved = { pos: a.camera.position.clone(), quat: a.camera.quaternion.clone(), fov: a.camera.fov, near: a.camera.near, far: a.camera.far, target: a.controls.target.clone() };
    a.controls.enabled = false;
    this.setSeat(this.seat);
    this.frames = 0;
    await a.renderer.xr.setSession(session);
    this.session = session;
  }

  async exit(): Promise<void> {
    const s = this.session;
    if (!s) return;
    await new Promise<void>((res) => { this.app.renderer.xr.addEventListener('sessionend', () => res()); s.end(); });
  }

  setSeat(i: number): void {
    const n = this.seats.length;
    this.seat = ((i % n) + n) % n;
    const s = this.seats[this.seat];
    this.dolly.position.copy(s.floor);
    this.dolly.rotation.set(0, s.yaw, 0);
    this.dolly.updateMatrixWorld(true);
  }

  private restore(): void {
    this.session = null;
    this.dolly.position.set(0, 0, 0);
    this.dolly.rotation.set(0, 0, 0);
    this.dolly.updateMatrixWorld(true);
    const a = this.app, s = this.saved;
    if (s) {
      a.camera.position.copy(s.pos); a.camera.quaternion.copy(s.quat);
      a.camera.fov = s.fov; a.camera.near = s.near; a.camera.far = s.far;
      a.controls.target.copy(s.target);
      a.camera.aspect = a.renderer.domElement.width / a.renderer.domElement.height;
      a.camera.updateProjectionMatrix();
      a.camera.updateMatrixWorld(true);
    }
    a.controls.enabled = true;
    this.last = { presenting: false, cameras: [], views: [] };
  }

  /** After the frame's render (main.ts loop; frameStart: the loop callback's start, before the
   *  clock step): record the XR cameras, answer capture, timing and pass-probe requests. */
  afterRender(frame: XRFrame | undefined, frameStart: number): void {
    const xr = this.app.renderer.xr;
    if (!frame || !xr.isPresenting) return;
    this.frames++;
    const cam = xr.getCamera();
    const ref = xr.getReferenceSpace();
    const pose = ref ? frame.getViewerPose(ref) : null;
    const gl = this.app.renderer.getContext(), cv = this.app.renderer.domElement, u = this.app.eyesUnion;
    this.last = {
      presenting: true,
      cameras: cam.cameras.map((c) => ({ projection: Array.from(c.projectionMatrix.elements), viewport: c.viewport ? [c.viewport.x, c.viewport.y, c.viewport.z, c.viewport.w] : [],
        position: new THREE.Vector3().setFromMatrixPosition(c.matrixWorld).toArray(), matrixWorld: Array.from(c.matrixWorld.elements) })),
      views: pose ? pose.views.map((v) => Array.from(v.projectionMatrix)) : [],
      drawingBuffer: [gl.drawingBufferWidth, gl.drawingBufferHeight], canvas: [cv.width, cv.height],
      union: { projection: Array.from(u.projectionMatrix.elements), matrixWorld: Array.from(u.matrixWorld.elements) },
    };
    this.recorded = this.last;
    if (this.captureWaiters.length) {
      const url = readCanvas(this.app.renderer);
      this.captureWaiters.splice(0).forEach((f) => f(url));
    }
    if (this.timing) {              // the whole frame's work: gl.finish() and a 1-pixel readback, as window.takigi.timeFrames
      const px = new Uint8Array(4);
      gl.finish();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      this.timing.ms.push(performance.now() - frameStart);
      if (this.timing.ms.length >= this.timing.n) { const t = this.timing; this.timing = null; t.done(t.ms); }
    }
    this.passes.frameDone();
  }

  /** The canvas as drawn in the next XR frame (both eyes), a PNG data URL (tests). */
  capture(): Promise<string> { return new Promise((res) => this.captureWaiters.push(res)); }

  /** ms of each of the next n XR frames: the loop's clock step (setTime: lights, flicker, sky,
   *  flames, pose), cloth, mirror, shadow maps and the eyes' draws, up to gl.finish() and a
   *  1-pixel readback (bench/xr_stereo.py: the two sides of the stereo / mono ratio). */
  timeFrames(n: number): Promise<number[]> { return new Promise((done) => { this.timing = { n, ms: [], done }; }); }

  /** Pass counts (and with timing, pass times) of the next n XR frames (framePasses.ts). */
  countPasses(n: number, timing = false): Promise<FrameCount[]> { return this.passes.run(n, timing); }

  /** The visual cost of one mirror image for both eyes (docs/exhibit.md, "Frame budget"), on
   *  the desktop path after a session: each eye of the last recorded XR frame drawn at its own
   *  viewport size three ways, at the current time: A, its own mirror image (a mirror per eye);
   *  B, the shared one, rendered from the union camera of both eyes (what an XR frame draws);
   *  C, without the reflection. Returns, per eye, in 8-bit levels of the output image: the mean
   *  and 99th percentile of |A - B| over the pixels the reflection changes (|A - C| > 2 levels),
   *  their count, and the mean |A - C| there (the reflection's own contribution). */
  reflectionDifference(): { eye: number; pixels: number; meanAB: number; p99AB: number; maxAB: number; meanAC: number }[] {
    const a = this.app, r = a.renderer, rec = this.lastXr;
    if (r.xr.isPresenting) throw new Error('reflectionDifference runs after the session (the desktop path)');
    if (!rec || rec.cameras.length < 2) throw new Error('reflectionDifference needs a recorded stereo XR frame');
    if (!a.floor?.reflector) throw new Error('the bundle has no reflecting floor');
    const eyes = rec.cameras.map((c) => {
      const cam = new THREE.PerspectiveCamera();
      cam.matrixAutoUpdate = false;
      cam.matrix.fromArray(c.matrixWorld); cam.matrixWorld.copy(cam.matrix); cam.matrixWorldInverse.copy(cam.matrix).invert();
      cam.projectionMatrix.fromArray(c.projection); cam.projectionMatrixInverse.copy(cam.projectionMatrix).invert();
      cam.far = a.camera.far; cam.near = a.camera.near;
      return cam;
    });
    const union = unionCamera(new THREE.ArrayCamera(eyes), new THREE.PerspectiveCamera());
    const size = r.getSize(new THREE.Vector2()), pr = r.getPixelRatio(), on = a.reflectionOn;
    const gl = r.getContext();
    const draw = (cam: THREE.PerspectiveCamera, mirror: THREE.Camera | null, w: number, h: number) => {
      if (mirror) a.floor!.updateReflection(r, a.scene, mirror, a.reflectiveMeshes);
      a.floor!.material.uniforms.uReflStrength.value = mirror ? 1 : 0;
      r.setRenderTarget(null);
      r.render(a.scene, cam);
      const px = new Uint8Array(w * h * 4);
      gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
      return px;
    };
    const out = [];
    try {
      r.setPixelRatio(1);
      for (let i = 0; i < eyes.length; i++) {
        const [, , w, h] = rec.cameras[i].viewport;
        r.setSize(w, h, false);
        const A = draw(eyes[i], eyes[i], w, h), B = draw(eyes[i], union, w, h), C = draw(eyes[i], null, w, h);
        const ab: number[] = [];
        let ac = 0;
        for (let p = 0; p < w * h; p++) {
          let dAC = 0, dAB = 0;
          for (let k = 0; k < 3; k++) { dAC = Math.max(dAC, Math.abs(A[4 * p + k] - C[4 * p + k])); dAB = Math.max(dAB, Math.abs(A[4 * p + k] - B[4 * p + k])); }
          if (dAC > 2) { ab.push(dAB); ac += dAC; }
        }
        ab.sort((x, y) => x - y);
        const n = ab.length;
        out.push({ eye: i, pixels: n, meanAB: n ? ab.reduce((x, y) => x + y, 0) / n : 0, p99AB: n ? ab[Math.min(n - 1, Math.floor(0.99 * n))] : 0,
          maxAB: n ? ab[n - 1] : 0, meanAC: n ? ac / n : 0 });
      }
    } finally {
      r.setPixelRatio(pr); r.setSize(size.x, size.y, false);
      a.reflectionOn = on;
      a.floor.material.uniforms.uReflStrength.value = on ? 1 : 0;
    }
    return out;
  }

  /** The last XR frame recorded while presenting (kept after the session ends). */
  get lastXr(): XrFrameRecord | null { return this.recorded; }
  private recorded: XrFrameRecord | null = null;

  /** The test and bench hooks (window.takigi.xr): pass counts, the mirror's per-eye difference. */
  testApi(): Record<string, unknown> {
    return {
      countPasses: (n: number, timing = false) => this.countPasses(n, timing),
      reflectionDifference: () => this.reflectionDifference(),
      lastXr: () => this.recorded,
    };
  }
}

/** The current drawing buffer as a PNG data URL, read with readPixels (the XR layer draws into
 *  the canvas's default framebuffer under the emulator, and preserveDrawingBuffer is off). */
function readCanvas(r: THREE.WebGLRenderer): string {
  const gl = r.getContext();
  const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
  const px = new Uint8Array(w * h * 4);
  gl.bindFramebuffer(gl.FRAMEBUFFER, null);
  gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
  const c = document.createElement('canvas');
  c.width = w; c.height = h;
  const ctx = c.getContext('2d')!;
  const img = ctx.createImageData(w, h);
  for (let y = 0; y < h; y++) img.data.set(px.subarray((h - 1 - y) * w * 4, (h - y) * w * 4), y * w * 4);
  ctx.putImageData(img, 0, 0);
  return c.toDataURL('image/png');
}

/** The "Enter VR" button (only where the browser offers immersive-vr). */
export async function addVrButton(xr: XrMode): Promise<HTMLButtonElement | null> {
  if (!(await xr.supported())) return null;
  const b = document.createElement('button');
  b.id = 'takigi-enter-vr';
  b.textContent = 'Enter VR';
  b.style.cssText = 'position:fixed;right:12px;bottom:12px;padding:10px 16px;font:14px system-ui;z-index:6;background:#222;color:#fff;border:1px solid #888;border-radius:4px;cursor:pointer';
  b.onclick = () => { (xr.session ? xr.exit() : xr.enter()).catch((e) => { b.textContent = `VR failed: ${String(e?.message ?? e)}`; }); };
  xr.app.renderer.xr.addEventListener('sessionstart', () => (b.textContent = 'Exit VR'));
  xr.app.renderer.xr.addEventListener('sessionend', () => (b.textContent = 'Enter VR'));
  document.body.appendChild(b);
  return b;
}
