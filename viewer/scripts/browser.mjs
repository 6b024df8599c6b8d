#!/usr/bin/env node
// Drive Debian chromium (WebGL2 through SwiftShader) with playwright-core for takigi's
// render command, browser tests and benchmark (docs/viewer.md, "Headless browser").
//
//   node viewer/scripts/browser.mjs JOB.json        (or the job as JSON on stdin: '-')
//
// JOB: {"url": "...", "width": 320, "height": 180, "timeout_ms": 120000, "launch_timeout_ms": 60000,
//       "wait": "window.takigi.ready"            (a JS expression awaited after load),
//       "steps": [{"expr": "window.takigi.renderAt(1.5)", "save_data_url": "/tmp/f.png"},
//                 {"goto": "http://...", "wait": "..."} (loads another page; result {wait_error, page_text}),
//                 {"click": "#selector"} (a real mouse click: a user gesture; result true), ...],
//       "args": ["--autoplay-policy=user-gesture-required"] (extra chromium flags)}
// Prints one JSON object: {"ok", "results": [...], "console": [{type, text}], "page_errors": [...],
//                          "error": "..." (when not ok)}.
import { chromium } from 'playwright-core';
import { mkdtempSync, readFileSync, rmSync, writeFileSync, renameSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, dirname, basename } from 'node:path';

const FLAGS = ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--headless', '--no-sandbox',
  '--disable-gpu-sandbox', '--no-first-run', '--disable-background-networking', '--disable-component-update',
  '--disable-sync', '--ignore-gpu-blocklist'];

const arg = process.argv[2] ?? '-';
const job = JSON.parse(arg === '-' ? readFileSync(0, 'utf8') : readFileSync(arg, 'utf8'));
const out = { ok: false, results: [], console: [], page_errors: [] };
const userDir = mkdtempSync(join(tmpdir(), 'takigi-chromium-'));
let context;
try {
  context = await chromium.launchPersistentContext(userDir, {
    executablePath: process.env.TAKIGI_CHROMIUM || '/usr/bin/chromium',
    headless: true, args: [...FLAGS, ...(job.args ?? [])], viewport: { width: job.width ?? 320, height: job.height ?? 180 },
    deviceScaleFactor: 1, timeout: job.launch_timeout_ms ?? 60000,
  });
  const page = context.pages()[0] ?? await context.newPage();
  page.setDefaultTimeout(job.timeout_ms ?? 120000);
  page.on('console', (m) => out.console.push({ type: m.type(), text: m.text() }));
  page.on('pageerror', (e) => out.page_errors.push(String(e?.message ?? e)));
  await page.goto(job.url, { waitUntil: 'load' });
  if (job.wait) {
    try {
      await page.evaluate(`(async () => { await (${job.wait}); return true; })()`);
    } catch (e) {
      out.wait_error = String(e?.message ?? e);
    }
  }
  for (const step of job.steps ?? []) {
    if (step.click) { await page.click(step.click); out.results.push(true); continue; }
    if (step.goto) {                       // a new page load (e.g. another bundle): {goto, wait}
      await page.goto(step.goto, { waitUntil: 'load' });
      let err = null;
      if (step.wait) {
        try { await page.evaluate(`(async () => { await (${step.wait}); return true; })()`); } catch (e) { err = String(e?.message ?? e); }
      }
      out.results.push({ wait_error: err, page_text: await page.evaluate(`document.getElementById('takigi-error')?.textContent ?? ''`) });
      continue;
    }
    let value = await page.evaluate(`(async () => (${step.expr}))()`);
    if (step.save_data_url) {
      const b64 = String(value).replace(/^data:image\/png;base64,/, '');
      const tmp = join(dirname(step.save_data_url), `.${basename(step.save_data_url)}.tmp`);
      writeFileSync(tmp, Buffer.from(b64, 'base64'));
      renameSync(tmp, step.save_data_url);     // a frame appears complete or not at all
      value = step.save_data_url;
    }
    out.results.push(value);
  }
  out.page_text = await page.evaluate(`document.getElementById('takigi-error')?.textContent ?? ''`);
  out.ok = true;
} catch (e) {
  out.error = String(e?.stack ?? e);
} finally {
  if (context) await context.close().catch(() => {});
  rmSync(userDir, { recursive: true, force: true });
}
process.stdout.write(JSON.stringify(out));
