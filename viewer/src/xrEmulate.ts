// Test page only (xr-emulate.html): an emulated Meta Quest 3 from iwer, the Immersive Web
// Emulation Runtime (npm iwer, pinned), installed over the browser's navigator.xr before the
// viewer starts. window.takigiXrDevice moves the emulated head (tests/browser/test_xr.py).
import { XRDevice, metaQuest3 } from 'iwer';

const device = new XRDevice(metaQuest3, { stereoEnabled: true });
device.installRuntime({ forceInstall: true });
(window as unknown as { takigiXrDevice: XRDevice }).takigiXrDevice = device;
