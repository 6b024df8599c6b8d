// What one frame renders, and what each pass costs (docs/exhibit.md, "Frame budget"): a probe
// armed for the next n frames (XR or desktop) that
//   - counts, per frame, the render-target binds and draw calls into each kind of target:
//     the shadow maps (each light's shadow.map), the floor's mirror target, the sky's cube, the
//     eyes' framebuffer (the XR layer, or the canvas on the desktop);
//   - with `timing`, also times the per-frame passes, each ended by a 1-pixel readPixels from a
//     private 1 x 1 framebuffer (a synchronous round trip that waits for all GL work queued
//     before it; Chromium's gl.finish() was seen to return before SwiftShader's draws were done:
//     passes summing to 80 ms in frames of 3.6 s), so its GPU work falls inside its interval: setTime's parts (light sets and flicker, sky, pose,
//     the rest: flames, sparks, smoke), the cloth steps, the mirror render, the shadow maps,
//     and the eyes' draw (App.render minus cloth, mirror and shadow maps). The readbacks
//     serialise the pipeline, so a profiled frame is slower than a plain one: the table gives
//     shares and the per-eye / per-frame split; the ratio comes from plain frames.
// It wraps methods of the live objects (renderer, context, app) while armed and puts them back.
import * as THREE from 'three';
import type { App } from './app';

export type Target = 'shadow' | 'mirror' | 'sky' | 'eyes' | 'other';

export interface FrameCount {
  /** setRenderTarget calls per kind of target (a shadow map's bind is one light's map render). */
  binds: Record<Target, number>;
  /** Draw calls per kind of target. */
  draws: Record<Target, number>;
  /** Distinct shadow maps rendered this frame, and how many lights cast shadows. */
  shadowMaps: number; shadowLights: number;
  /** ms per pass (only with timing). */
  ms?: Record<string, number>;
}

const zero = (): Record<Target, number> => ({ shadow: 0, mirror: 0, sky: 0, eyes: 0, other: 0 });

export class FramePasses {
  private restore: (() => void)[] = [];
  private frame: FrameCount | null = null;
  private seenMaps = new Set<unknown>();
  private frames: FrameCount[] = [];
  private want = 0;
  private done: ((f: FrameCount[]) => void) | null = null;
  private timing = false;
  private sync: (() => void) | null = null;

  constructor(readonly app: App) {}

  get armed(): boolean { return this.done !== null; }

  /** Count (and with timing, time) the next n frames; resolves with one record per frame. */
  run(n: number, timing = false): Promise<FrameCount[]> {
    if (this.done) return Promise.reject(new Error('a frame probe is already running'));
    this.want = n; this.frames = []; this.timing = timing;
    return new Promise((res) => { this.done = res; this.install(); this.begin(); });
  }

  /** Call after each frame's render (modes.afterRender, via XrMode or the desktop loop). */
  frameDone(): void {
    if (!this.done || !this.frame) return;
    this.frames.push(this.frame);
    if (this.frames.length >= this.want) {
      const d = this.done; this.done = null;
      this.uninstall();
      d(this.frames);
    } else this.begin();
  }

  private begin(): void {
    const a = this.app;
    let lights = 0;
    a.scene.traverse((o) => { const l = o as THREE.Light; if (l.isLight && l.castShadow && l.visible) lights++; });
    this.frame = { binds: zero(), draws: zero(), shadowMaps: 0, shadowLights: a.renderer.shadowMap.enabled ? lights : 0, ...(this.timing ? { ms: {} } : {}) };
    this.seenMaps.clear();
  }

  private classify(t: THREE.RenderTarget | null): Target {
    const a = this.app;
    if (t === null || (t as { isXRRenderTarget?: boolean }).isXRRenderTarget) return 'eyes';
    if (a.floor?.reflector && t === a.floor.reflector.getRenderTarget()) return 'mirror';
    if (a.skyBackdrop?.cube && t === (a.skyBackdrop.cube as unknown as THREE.RenderTarget)) return 'sky';
    let shadow = false;
    a.scene.traverse((o) => { const l = o as THREE.Light & { shadow?: THREE.LightShadow }; if (l.isLight && l.shadow?.map === t) shadow = true; });
    return shadow ? 'shadow' : 'other';
  }

  private wrap<T extends object, K extends keyof T>(obj: T, key: K, make: (orig: T[K]) => T[K]): void {
    const had = Object.prototype.hasOwnProperty.call(obj, key), own = obj[key];
    obj[key] = make(own);
    this.restore.push(() => { if (had) obj[key] = own; else delete obj[key]; });
  }

  private install(): void {
    const a = this.app, r = a.renderer, gl = r.getContext() as WebGL2RenderingContext;
    let cur: Target = 'eyes', inShadow = 0;
    // a shadow pass ends by binding back the target it was called in (the mirror's, floor.ts):
    // that puts a pass back, it does not start one, so it is not counted as a bind
    this.wrap(r.shadowMap, 'render', (orig) => ((...x: unknown[]) => {
      inShadow++;
      try { return (orig as (...y: unknown[]) => unknown).apply(r.shadowMap, x); } finally { inShadow--; }
    }) as never);
    this.wrap(r, 'setRenderTarget', (orig) => ((t: THREE.RenderTarget | null, ...rest: unknown[]) => {
      cur = this.classify(t);
      const f = this.frame;
      if (f && !(inShadow > 0 && cur !== 'shadow')) {
        f.binds[cur]++;
        if (cur === 'shadow' && !this.seenMaps.has(t)) { this.seenMaps.add(t); f.shadowMaps++; }
      }
      return (orig as (...x: unknown[]) => void).call(r, t, ...rest);
    }) as never);
    for (const k of ['drawArrays', 'drawElements', 'drawArraysInstanced', 'drawElementsInstanced', 'drawRangeElements'] as const) {
      this.wrap(gl, k, (orig) => ((...x: unknown[]) => { if (this.frame) this.frame.draws[cur]++; return (orig as (...y: unknown[]) => void).apply(gl, x); }) as never);
    }
    if (!this.timing) return;
    // exclusive times: a pass nested in another is subtracted from its parent; inside the cloth
    // steps (which pose the figure at their own times) nothing is split off, inside the mirror
    // render only the shadow maps (floor.ts renders this frame's maps there, before the mirror)
    const stack: { name: string; child: number }[] = [];
    const sync = (this.sync ??= syncer(gl));
    const timed = <T extends object, K extends keyof T>(obj: T | null | undefined, key: K, name: string) => {
      if (!obj || typeof obj[key] !== 'function') return;
      this.wrap(obj, key, (orig) => ((...x: unknown[]) => {
        const ms = this.frame?.ms, top = stack[stack.length - 1];
        if (!ms || (top && (top.name === 'cloth' || (top.name === 'mirror' && name !== 'shadow maps')))) return (orig as (...y: unknown[]) => unknown).apply(obj, x);
        sync();
        const t0 = performance.now();
        stack.push({ name, child: 0 });
        let out: unknown;
        try { out = (orig as (...y: unknown[]) => unknown).apply(obj, x); sync(); } finally {
          const me = stack.pop()!, dt = performance.now() - t0;
          ms[name] = (ms[name] ?? 0) + dt - me.child;
          if (stack.length) stack[stack.length - 1].child += dt;
        }
        return out;
      }) as never);
    };
    timed(a, 'setTime', 'flames, sparks, smoke, matrices');
    timed(a.rig, 'update', 'light sets + flicker');
    timed(a, 'applySky', 'sky');
    timed(a.performance, 'pose', 'pose');
    timed(a, 'syncCloth', 'cloth');
    timed(a.floor, 'updateReflection', 'mirror');
    timed(r.shadowMap, 'render', 'shadow maps');
    timed(a, 'render', 'eyes');
  }

  private uninstall(): void {
    this.restore.splice(0).reverse().forEach((f) => f());
    this.frame = null;
  }
}


/** Wait for every GL command queued so far: a 1-pixel readPixels from a private 1 x 1 RGBA8
 *  framebuffer, the draw and read bindings put back as they were (three.js's state cache
 *  stays right). */
export function syncer(gl: WebGL2RenderingContext): () => void {
  const fb = gl.createFramebuffer(), rb = gl.createRenderbuffer(), px = new Uint8Array(4);
  const draw0 = gl.getParameter(gl.DRAW_FRAMEBUFFER_BINDING), read0 = gl.getParameter(gl.READ_FRAMEBUFFER_BINDING);
  const rb0 = gl.getParameter(gl.RENDERBUFFER_BINDING);
  gl.bindRenderbuffer(gl.RENDERBUFFER, rb);
  gl.renderbufferStorage(gl.RENDERBUFFER, gl.RGBA8, 1, 1);
  gl.bindFramebuffer(gl.READ_FRAMEBUFFER, fb);
  gl.framebufferRenderbuffer(gl.READ_FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.RENDERBUFFER, rb);
  gl.bindRenderbuffer(gl.RENDERBUFFER, rb0);
  gl.bindFramebuffer(gl.DRAW_FRAMEBUFFER, draw0); gl.bindFramebuffer(gl.READ_FRAMEBUFFER, read0);
  return () => {
    const r0 = gl.getParameter(gl.READ_FRAMEBUFFER_BINDING);
    const pack = gl.getParameter(gl.PIXEL_PACK_BUFFER_BINDING);
    if (pack) gl.bindBuffer(gl.PIXEL_PACK_BUFFER, null);
    gl.bindFramebuffer(gl.READ_FRAMEBUFFER, fb);
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    gl.bindFramebuffer(gl.READ_FRAMEBUFFER, r0);
    if (pack) gl.bindBuffer(gl.PIXEL_PACK_BUFFER, pack);
  };
}
