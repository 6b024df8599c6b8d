// Vite build of the takigi viewer: two pages (the viewer, and the shader parity page used
// by the browser tests), relative asset paths so `takigi view` can serve dist/ at any root.
import { defineConfig } from 'vite';
import { fileURLToPath } from 'node:url';

const here = (p: string) => fileURLToPath(new URL(p, import.meta.url));

export default defineConfig({
  base: './',
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    target: 'es2022',
    chunkSizeWarningLimit: 2000,
    rollupOptions: {
      input: { index: here('./index.html'), parity: here('./parity.html'), 'xr-emulate': here('./xr-emulate.html'),
        audio: here('./audio.html') },
    },
  },
});
