// Errors the user can fix, shown in the page (never a blank canvas) and recorded for the
// CLI / tests on window.takigi.error (docs/viewer.md, "Errors").

/** A bad or missing bundle part: `part` names the file or bundle.json entry. */
export class BundleError extends Error {
  constructor(public part: string, public reason: string) {
    super(`${part}: ${reason}`);
    this.name = 'BundleError';
  }
}

export function showError(err: unknown): string {
  const msg = err instanceof BundleError
    ? `The scene bundle could not be loaded.\n\n${err.part}:\n  ${err.reason}`
    : `The viewer failed: ${err instanceof Error ? err.message : String(err)}`;
  const el = document.getElementById('takigi-error');
  if (el) {
    el.textContent = msg;
    el.style.display = 'block';
  }
  const w = window as unknown as { takigi?: Record<string, unknown> };
  w.takigi = w.takigi || {};
  w.takigi.error = msg;
  return msg;
}
