// Test page only (xr-emulate.html): an emulated Meta Quest 3 from iwer, the Immersive Web
// Emulation Runtime (npm iwer, pinned), installed over the browser's navigator.xr before the
// viewer starts. window.takigiXrDevice moves the emulated head (tests/browser/test_xr.py).
//
// window.takigiXrEmulate.setEyes(views, w, h) fixes what the next session draws, for a stereo /
// mono frame-time ratio at one per-eye resolution (bench/xr_stereo.py, docs/exhibit.md):
//   views = 2: two views of w x h side by side in a 2w x h framebuffer (iwer's stereo);
//   views = 1: exactly one view of w x h in a w x h framebuffer.
// iwer alone cannot give either: at a session's first frame it sizes the canvas to the
// window's inner size (whatever was asked before), and its mono mode keeps the right view
// with a zero-width viewport (three.js still draws the scene for it). So the framebuffer size
// is put back after iwer's own sizing (the device's onBaseLayerSet, before that frame's
// projections are computed from the canvas), and with views = 1 the viewer pose lists the
// left view only: a one-view XR frame, as a mono headset gives (WebXR allows any count).
import { XRDevice, XRFrame, XRViewerPose, metaQuest3 } from 'iwer';

const device = new XRDevice(metaQuest3, { stereoEnabled: true });
device.installRuntime({ forceInstall: true });

const eyes = { views: 2, size: null as [number, number] | null };

// iwer keeps its device state under a private symbol; its onBaseLayerSet sizes the canvas
type Internal = { onBaseLayerSet: (layer: { context: WebGL2RenderingContext } | null) => void };
const sym = Object.getOwnPropertySymbols(device).find((s) => s.description === '@iwer/xr-device');
const internal = sym ? (device as unknown as Record<symbol, Internal>)[sym] : null;
if (!internal || typeof internal.onBaseLayerSet !== 'function') throw new Error('xrEmulate: iwer\'s device internals changed (no onBaseLayerSet): update viewer/src/xrEmulate.ts for this iwer version');
const ownSizing = internal.onBaseLayerSet;
internal.onBaseLayerSet = (layer) => {
  ownSizing(layer);
  if (layer && eyes.size) {
    const c = layer.context.canvas as HTMLCanvasElement;
    c.width = eyes.views * eyes.size[0];
    c.height = eyes.size[1];
  }
};

const ownPose = XRFrame.prototype.getViewerPose;
XRFrame.prototype.getViewerPose = function (this: XRFrame, space: Parameters<typeof ownPose>[0]) {
  const p = ownPose.call(this, space);
  if (!p || eyes.views !== 1 || p.views.length < 2) return p;
  return new XRViewerPose(p.transform, [p.views[0]], p.emulatedPosition);
};

const api = {
  device,
  /** The next session's views (1 or 2) and per-eye size in pixels; null size: iwer's own (the window). */
  setEyes(views: 1 | 2, w: number | null = null, h: number | null = null) {
    if (views !== 1 && views !== 2) throw new Error(`setEyes: views must be 1 or 2, not ${views}`);
    eyes.views = views;
    eyes.size = w && h ? [Math.round(w), Math.round(h)] : null;
    device.stereoEnabled = views === 2;
    return { ...eyes };
  },
  eyes: () => ({ ...eyes }),
};
(window as unknown as { takigiXrDevice: XRDevice; takigiXrEmulate: typeof api }).takigiXrDevice = device;
(window as unknown as { takigiXrEmulate: typeof api }).takigiXrEmulate = api;
