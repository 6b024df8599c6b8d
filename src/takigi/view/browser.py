"""Run a job in headless Debian chromium through viewer/scripts/browser.mjs (playwright-core).

WebGL2 comes from SwiftShader (`--use-angle=swiftshader --enable-unsafe-swiftshader`), so
this works on machines without a GPU (docs/viewer.md, "Headless browser"). A job is a dict
(see the script's header): a URL, a viewport, an expression to await, and steps to evaluate.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

from takigi.errors import InputError, TakigiError

VIEWER_DIR = Path(__file__).resolve().parents[3] / "viewer"
SCRIPT = VIEWER_DIR / "scripts" / "browser.mjs"

# Markers of a console message that comes from the GL stack: Chromium's WebGL layer ("WebGL:
# INVALID_OPERATION ...", "[.WebGL-0x..] GL_INVALID_OPERATION: ... Feedback loop formed ...")
# and three.js's renderer ("THREE.WebGLRenderer: ...", "THREE.WebGLProgram: ...").
GL_MARKERS = ("WebGL", "GL_", "Feedback loop")

# Called as hook(job, result) with every result `run_job` parsed (the browser tests' conftest
# records GL warnings through this, for every test that drives the browser).
JOB_OBSERVERS: list = []


def chromium_path() -> str:
    exe = os.environ.get("TAKIGI_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(exe).exists():
        raise InputError("Debian chromium is not installed; `apt-get install -y chromium` "
                         "(`make test` does it) or set TAKIGI_CHROMIUM", path=exe)
    return exe


def node_path() -> str:
    node = shutil.which("node")
    if node is None:
        raise InputError("node (Node 20) is not on PATH; install it to drive the headless browser", path="node")
    if not (VIEWER_DIR / "node_modules" / "playwright-core").is_dir():
        raise InputError("playwright-core is not installed; run `npm ci` in viewer/ (`make test` does it)",
                         path=VIEWER_DIR / "node_modules")
    return node


def run_job(job: dict, timeout_s: float = 600.0) -> dict:
    """Run `job` in a fresh headless chromium; return the script's JSON result.

    Raises TakigiError if the browser could not be driven (not for page errors: those are
    in the result's `console`, `page_errors`, `page_text` and `wait_error`).
    TAKIGI_BROWSER_TIMEOUT_FLOOR_S (seconds), where set, is a floor under every timeout of
    the job (this call's, the page's, chromium's launch): the test suite sets it above its
    whole time budget, so that on a loaded machine a slow job waits and only a hang fails."""
    env = dict(os.environ, TAKIGI_CHROMIUM=chromium_path())
    sent = job
    floor = float(os.environ.get("TAKIGI_BROWSER_TIMEOUT_FLOOR_S") or 0)
    if floor > 0:
        timeout_s = max(timeout_s, floor)
        sent = {**job, "timeout_ms": max(job.get("timeout_ms", 120000), floor * 1000),
                "launch_timeout_ms": max(job.get("launch_timeout_ms", 60000), floor * 1000)}
    try:
        proc = subprocess.run([node_path(), str(SCRIPT), "-"], input=json.dumps(sent), capture_output=True,
                              text=True, timeout=timeout_s, cwd=VIEWER_DIR, env=env)
    except subprocess.TimeoutExpired:
        raise TakigiError(f"the headless browser did not finish within {timeout_s:.0f} s ({job.get('url')})") from None
    try:
        out = json.loads(proc.stdout)
    except json.JSONDecodeError:
        raise TakigiError(f"the browser driver failed (exit {proc.returncode}): {proc.stderr.strip()[-2000:]}") from None
    for hook in list(JOB_OBSERVERS):
        hook(job, out)
    if not out.get("ok"):
        errs = "; ".join(console_errors(out))[:2000]
        raise TakigiError(f"the headless browser failed: {out.get('error', '?')[:2000]}"
                          + (f"; page errors: {errs}" if errs else ""))
    return out


def console_errors(out: dict) -> list[str]:
    """Console errors and uncaught page errors of a job result."""
    return [m["text"] for m in out.get("console", []) if m.get("type") == "error"] + list(out.get("page_errors", []))


def gl_warnings(out: dict) -> list[str]:
    """Console warnings and errors of a job result that come from the GL stack (GL_MARKERS):
    a WebGL error, a feedback loop, a three.js renderer or program warning."""
    return [m["text"] for m in out.get("console", [])
            if m.get("type") in ("warning", "error") and any(k in m.get("text", "") for k in GL_MARKERS)]
