// The cloth's clock, shared by the main thread (cloth/live.ts) and the step's worker
// (cloth/worker.ts): which step a time shows and which checkpoint a step starts from
// (docs/cloth.md, "Live cloth in the viewer"; Python: takigi.cloth.session.Run.advance_to).

/** The clock of a bundle's garment: step k is at tStart + k dt; times clamp to [0, tEnd]. */
export interface ClothClock { tStart: number; dt: number; tEnd: number }

export function timeOf(c: ClothClock, k: number): number { return c.tStart + k * c.dt; }

/** The first step at or after time t (Python's Run.advance_to), t clamped to [0, tEnd]. */
export function stepOf(c: ClothClock, t: number): number {
  const tc = Math.min(Math.max(t, 0), c.tEnd);
  let k = Math.max(0, Math.ceil((tc - c.tStart) / c.dt) - 1);
  while (timeOf(c, k) < tc - 1e-9) k++;
  while (k > 0 && timeOf(c, k - 1) >= tc - 1e-9) k--;
  return k;
}

/** The last of the first `limit` checkpoints (their steps, ascending) at or before step k; 0 if none. */
export function checkpointFor(steps: ArrayLike<number>, k: number, limit = Infinity): number {
  let c = -1;
  const n = Math.min(steps.length, limit);
  for (let i = 0; i < n; i++) if (steps[i] <= k) c = i;
  return Math.max(c, 0);
}
