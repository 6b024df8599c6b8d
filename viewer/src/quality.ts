// Quality tiers held to a frame budget (docs/exhibit.md, "Frame budget"): a headset needs
// 72-90 Hz in stereo. Each tier sets the four costs that scale with it: PCSS taps (shadow
// samples; 0 turns the shadow maps off), the reflection target's resolution, how many
// near-field bonfires light the costume and floor, and the render scale. `?budget_ms=` sets
// the budget; `?quality=` fixes a tier instead.
//
// The governor: an exponential moving average of the frame time (alpha 0.05, ~20 frames);
// above the budget for 30 frames in a row -> one tier down; below 0.6 x the budget for 240
// frames -> one tier up. The asymmetry (down fast, up slowly) and the 0.6 margin keep it from
// oscillating between two tiers whose costs straddle the budget.
import * as THREE from 'three';
import type { App } from './app';

export interface Tier { name: string; shadowSamples: number; reflectionRes: number; fires: number; renderScale: number }

export const TIERS: Tier[] = [
  { name: 'high', shadowSamples: 16, reflectionRes: 1024, fires: 8, renderScale: 1 },
  { name: 'medium', shadowSamples: 8, reflectionRes: 512, fires: 4, renderScale: 1 },
  { name: 'low', shadowSamples: 4, reflectionRes: 256, fires: 2, renderScale: 0.8 },
  { name: 'minimal', shadowSamples: 0, reflectionRes: 0, fires: 2, renderScale: 0.6 },
];

export function tierByName(name: string): Tier {
  const t = TIERS.find((x) => x.name === name);
  if (!t) throw new Error(`URL parameter quality=${name}: use one of ${TIERS.map((x) => x.name).join(', ')}`);
  return t;
}

/** Apply tier `t` to the app. Shadow taps recompile the programs (a one-time hitch); the rest
 *  are uniforms / target sizes. The render scale multiplies the page's pixel ratio on the
 *  desktop and the XR framebuffer scale of the next session (WebXR fixes it per session). */
export function applyTier(app: App, t: Tier, basePixelRatio: number): void {
  const r = app.renderer;
  const wantShadows = t.shadowSamples > 0 && app.opts.shadows !== false;
  let recompile = r.shadowMap.enabled !== wantShadows;
  r.shadowMap.enabled = wantShadows;
  app.scene.traverse((o) => {
    const m = (o as THREE.Mesh).material as THREE.Material | undefined;
    if (!m || Array.isArray(m)) return;
    const d = (m as THREE.ShaderMaterial).defines ?? ((m as THREE.ShaderMaterial).defines = {});
    if (d.TAKIGI_PCSS_SAMPLES !== Math.max(t.shadowSamples, 1)) { d.TAKIGI_PCSS_SAMPLES = Math.max(t.shadowSamples, 1); m.needsUpdate = true; }
    if (recompile) m.needsUpdate = true;
  });
  recompile = false;
  app.reflectionOn = t.reflectionRes > 0 && app.opts.reflection !== false;
  const target = app.floor?.reflector?.getRenderTarget();
  if (target && t.reflectionRes > 0 && target.width !== t.reflectionRes) target.setSize(t.reflectionRes, t.reflectionRes);
  app.maxFires = t.fires;
  if (!r.xr.isPresenting) {
    r.setPixelRatio(basePixelRatio * t.renderScale);
    r.xr.setFramebufferScaleFactor(t.renderScale);
  }
  app.tier = t.name;
}

export class QualityGovernor {
  tier: number;
  ema = 0;
  private over = 0;
  private under = 0;
  changes: { frame: number; tier: string; emaMs: number }[] = [];
  private frame = 0;

  /** `apply` puts a tier in force (default: applyTier on the app; simulateGovernor passes none). */
  constructor(readonly app: App | null, readonly budgetMs: number, readonly basePixelRatio: number, start = 0,
              private readonly apply: (t: Tier) => void = (t) => applyTier(app!, t, basePixelRatio)) {
    this.tier = start;
    this.apply(TIERS[start]);
  }

  /** Feed one frame's time (ms); may change the tier. */
  frameDone(ms: number): void {
    this.frame++;
    this.ema = this.ema ? 0.95 * this.ema + 0.05 * ms : ms;
    if (this.ema > this.budgetMs) { this.over++; this.under = 0; } else if (this.ema < 0.6 * this.budgetMs) { this.under++; this.over = 0; } else { this.over = 0; this.under = 0; }
    let next = this.tier;
    if (this.over >= 30 && this.tier < TIERS.length - 1) next = this.tier + 1;
    else if (this.under >= 240 && this.tier > 0) next = this.tier - 1;
    if (next !== this.tier) {
      this.tier = next; this.over = 0; this.under = 0;
      this.apply(TIERS[next]);
      this.changes.push({ frame: this.frame, tier: TIERS[next].name, emaMs: this.ema });
      this.ema = 0;   // measure the new tier afresh
    }
  }
}

/** The governor's decisions for a sequence of frame times (ms), nothing applied: its tier
 *  changes as {frame, tier, emaMs} (window.takigi.quality.simulate; tests). */
export function simulateGovernor(budgetMs: number, frameMs: number[], start = 0): { frame: number; tier: string; emaMs: number }[] {
  const g = new QualityGovernor(null, budgetMs, 1, start, () => undefined);
  for (const ms of frameMs) g.frameDone(ms);
  return g.changes;
}
