// The exhibit modes wired into the page (main.ts calls setupModes once the App exists):
//   ?layout=URL [&screen=NAME] [&clock=URL]   an N-screen page (exhibit.ts, docs/exhibit.md)
//   WebXR (xr.ts): an "Enter VR" button where the browser offers immersive-vr (?xr=0: none),
//                  ?seat=NAME the first audience position
//   ?quality=high|medium|low|minimal, ?budget_ms=MS   quality tiers (quality.ts)
import * as THREE from 'three';
import type { App } from './app';
import { applyScreen, loadLayout, reportUrl, SharedClock, type Layout, type ScreenRect } from './exhibit';
import { QualityGovernor, TIERS, applyTier, simulateGovernor, tierByName } from './quality';
import { XrMode, addVrButton } from './xr';

export interface ExhibitState {
  layout: Layout; screen: ScreenRect | null; clock: SharedClock | null;
  /** The last frame's time, the server instant it was drawn for, and its flicker sample index. */
  last: { t: number; serverMs: number; flicker: number; hips: number[] };
  reports: number;
}

export interface Modes {
  exhibit: ExhibitState | null;
  xr: XrMode | null;
  governor: QualityGovernor | null;
  /** This frame's clock time from the shared clock, or null (the desktop clock applies). */
  clockTime(): number | null;
  /** After the frame's render: XR records, exhibit reports, the governor's frame time. */
  afterRender(frame: XRFrame | undefined, dtMs: number, frameStart: number): void;
  /** Re-apply the screen's projection after a resize (setSize resets the camera's matrix). */
  resized(): void;
}

/** Index of the flicker sample fire 0 is at (formats/lights.md section 3): two screens showing
 *  the same index show the same flicker frame. */
export function flickerIndex(app: App, t: number): number {
  const f = app.bundle.fire.fires[0];
  if (!f) return -1;
  const sig = f.signal, tm = ((t % sig.loopS) + sig.loopS) % sig.loopS;
  return Math.floor(tm * sig.sampleRateHz) % sig.samples.length;
}

export async function setupModes(app: App, q: URLSearchParams, render: boolean, api: Record<string, unknown>): Promise<Modes> {
  const basePR = app.renderer.getPixelRatio();
  let governor: QualityGovernor | null = null;
  const quality = q.get('quality');
  if (quality !== null) applyTier(app, tierByName(quality), basePR);
  if (q.has('budget_ms') && !render) {
    const b = Number(q.get('budget_ms'));
    if (!(Number.isFinite(b) && b > 0)) throw new Error(`URL parameter budget_ms=${q.get('budget_ms')}: must be a positive number of milliseconds`);
    governor = new QualityGovernor(app, b, basePR, quality ? TIERS.findIndex((t) => t.name === quality) : 0);
  }
  api.quality = { tiers: TIERS, get tier() { return app.tier; }, set: (name: string) => applyTier(app, tierByName(name), basePR), governor: () => governor,
    simulate: (budgetMs: number, frameMs: number[], start = 0) => simulateGovernor(budgetMs, frameMs, start) };

  let exhibit: ExhibitState | null = null;
  const layoutUrl = q.get('layout');
  if (layoutUrl !== null) {
    const layout = await loadLayout(layoutUrl);
    const name = q.get('screen');
    const screen = name === null ? null : layout.screens.find((s) => s.name === name) ?? null;
    if (name !== null && !screen) throw new Error(`URL parameter screen=${name}: no such screen in the layout; screens: ${layout.screens.map((s) => s.name).join(', ')}`);
    if (!render && !screen) throw new Error(`URL parameter screen is missing: name one of the layout's screens (${layout.screens.map((s) => s.name).join(', ')}); \`takigi exhibit\` prints each page's URL`);
    const clockUrl = q.get('clock');
    const clock = clockUrl !== null ? new SharedClock(clockUrl, Number(q.get('clock_skew_ms') ?? 0)) : null;
    if (clock) await clock.sync();
    app.follow = null;
    app.controls.enabled = false;
    exhibit = { layout, screen, clock, last: { t: 0, serverMs: 0, flicker: -1, hips: [] }, reports: 0 };
    if (screen) applyScreen(app.camera, layout, screen);
    if (!render && q.get('stats') !== '1') {      // a screen of the wall shows the scene only
      const ft = document.getElementById('frametime');
      if (ft) ft.style.display = 'none';
      document.body.style.cursor = 'none';
    }
    const ex = exhibit;
    // renderScreenAt(name | {bottom_left, bottom_right, top_left, pixels}, t): a rectangle
    // outside the layout is a test hook (the seam test's whole-wall reference)
    api.renderScreenAt = (which: string | Record<string, number[]>, t: number) => {
      const s = typeof which === 'string' ? layout.screens.find((x) => x.name === which)
        : { name: 'rect', bl: new THREE.Vector3(...which.bottom_left), br: new THREE.Vector3(...which.bottom_right), tl: new THREE.Vector3(...which.top_left), pixels: which.pixels as [number, number] };
      if (!s) throw new Error(`no screen ${which} in the layout`);
      app.setSize(s.pixels[0], s.pixels[1]);
      applyScreen(app.camera, layout, s);
      app.setTime(t); app.render();
      return app.renderer.domElement.toDataURL('image/png');
    };
    api.exhibit = {
      layout, screen: screen?.name ?? null,
      state: () => ({ ...ex.last, offsetMs: clock?.offsetMs ?? 0, rttMs: clock?.rttMs ?? 0, reports: ex.reports }),
      report: () => report(),
      /** Test hook: an unlit red rod (radius r, metres) from a to b, a straight line in the scene. */
      addRod: (a: number[], b: number[], r: number) => {
        const A = new THREE.Vector3(...a), B = new THREE.Vector3(...b);
        const m = new THREE.Mesh(new THREE.CylinderGeometry(r, r, A.distanceTo(B), 12),
          new THREE.MeshBasicMaterial({ color: 0xff0000, toneMapped: false }));
        m.position.copy(A).add(B).multiplyScalar(0.5);
        m.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), B.clone().sub(A).normalize());
        m.castShadow = false; m.receiveShadow = false;
        app.scene.add(m); app.scene.updateMatrixWorld(true);
        return 1;
      },
      /** The time this page's clock gives for server instant `serverMs` (tests). */
      timeAt: (serverMs: number) => (clock ? clock.timeAt(serverMs, app.performance?.duration ?? 0) : app.time),
    };
    if (clock) { setInterval(() => { clock.sync(3).catch(() => undefined); }, 10000); setInterval(() => { report().catch(() => undefined); }, 1000); }
  }
  const report = async () => {
    if (!exhibit?.clock || !exhibit.screen) return null;
    const l = exhibit.last, c = exhibit.clock;
    const r = await fetch(reportUrl(new URL('exhibit/report', location.href).toString(), exhibit.screen.name,
      { t: l.t, server_ms: l.serverMs, flicker: l.flicker, hips: l.hips.join(','), rtt_ms: c.rttMs, offset_ms: c.offsetMs }), { cache: 'no-store' });
    exhibit.reports++;
    return r.json();
  };

  let xr: XrMode | null = null;
  if (!render && !exhibit && q.get('xr') !== '0') {
    xr = new XrMode(app, q.get('seat') ?? undefined);
    api.xr = {
      supported: () => xr!.supported(), enter: () => xr!.enter(), exit: () => xr!.exit(),
      capture: () => xr!.capture(), timeFrames: (n: number) => xr!.timeFrames(n), ...xr.testApi(),
      setSeat: (name: string) => xr!.setSeat(xr!.seats.findIndex((s) => s.name === name)),
      state: () => ({ ...xr!.last, frames: xr!.frames, seat: xr!.seats[xr!.seat].name, seats: xr!.seats.map((s) => s.name),
        camera: { matrixWorld: Array.from(app.camera.matrixWorld.elements), projection: Array.from(app.camera.projectionMatrix.elements) } }),
    };
    addVrButton(xr).catch(() => undefined);
  }

  const hips = app.bundle.performer.scene.getObjectByName('Hips');
  const v = new THREE.Vector3();
  return {
    exhibit, xr, governor,
    clockTime() {
      if (!exhibit?.clock) return null;
      const serverMs = exhibit.clock.serverMs();
      const t = exhibit.clock.timeAt(serverMs, app.performance?.duration ?? 0);
      exhibit.last.serverMs = serverMs; exhibit.last.t = t;
      return t;
    },
    afterRender(frame, dtMs, frameStart) {
      if (exhibit) {
        exhibit.last.flicker = flickerIndex(app, app.time);
        if (hips) { hips.getWorldPosition(v); exhibit.last.hips = [v.x, v.y, v.z]; }
      }
      xr?.afterRender(frame, frameStart);
      if (governor && dtMs > 0) governor.frameDone(dtMs);
    },
    resized() { if (exhibit?.screen) applyScreen(app.camera, exhibit.layout, exhibit.screen); },
  };
}
