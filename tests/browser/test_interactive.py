"""The interactive viewer (what `takigi view` serves): the loop runs, the panel and the
frame-time display are there, switching tone mapping / light modes / costume keeps it
error-free; `takigi view` serves on 127.0.0.1 and prints the URL."""

from __future__ import annotations

import subprocess
import sys
import time
import urllib.request

import json

import numpy as np
import pytest

from takigi.lighting.fire import signal_at

from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_READY

pytestmark = [pytest.mark.browser, pytest.mark.slow]   # ~30 s under SwiftShader

TIMES = [0.0, 0.013, 1.5, 7.77, 9.999, 10.0, 23.456]
FRAMES = "new Promise(r => { let n = 0; const f = () => (++n > 3 ? r() : requestAnimationFrame(f)); requestAnimationFrame(f); })"


def test_interactive_page_runs_with_panel(bundle_dir):
    doc = json.loads((bundle_dir / "lights/fire.json").read_text())
    fires = list(range(len(doc["fires"])))
    with ViewerServer(bundle_dir) as srv:
        out = run_job({"url": f"{srv.url}?w=240&h=135", "width": 240, "height": 135, "wait": WAIT_READY, "steps": [
            {"expr": FRAMES},
            {"expr": "document.querySelector('.lil-gui') !== null"},
            {"expr": "document.getElementById('frametime').textContent"},
            {"expr": "window.takigi.frameMs() > 0"},
            {"expr": "(window.takigi.setOption('toneMapping', 'neutral'), window.takigi.setOption('fireMode', 'paper_frames'), 0)"},
            {"expr": FRAMES},
            {"expr": "window.takigi.app.rig.uniforms.uNumDyn.value"},
            {"expr": "(window.takigi.setOption('fireMode', 'near_field'), window.takigi.setOption('camera', 'orbit'), 0)"},
            {"expr": FRAMES},
            {"expr": "window.takigi.app.rig.uniforms.uNumFires.value"},
            {"expr": f"{fires}.map(i => {TIMES}.map(t => window.takigi.app.rig.signal(i, t)))"},
        ]}, timeout_s=300)
    assert out.get("wait_error") is None and out["page_text"] == ""
    assert console_errors(out) == []
    r = out["results"]
    assert r[1] is True and "ms" in r[2] and "fps" in r[2] and r[3] is True
    assert r[6] == 20            # the paper's 20 bonfire-panorama lights are summed
    assert r[9] == len(fires) == 6   # near-field: every bonfire of the default staging
    # the viewer's flicker s(t) is the Python side's (lights.md binding interpolation)
    assert len(r[10]) == len(fires)
    for i, f in enumerate(doc["fires"]):
        ref = signal_at(np.asarray(f["signal"]), doc["sample_rate_hz"], np.asarray(TIMES))
        np.testing.assert_allclose(r[10][i], ref, rtol=1e-12)


def test_takigi_view_serves_on_localhost(bundle_dir):
    proc = subprocess.Popen([sys.executable, "-m", "takigi", "view", str(bundle_dir), "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "http://127.0.0.1:" in line, line + proc.stderr.read()
        url = line.split(" at ", 1)[1].split()[0]
        for _ in range(50):
            try:
                html = urllib.request.urlopen(url, timeout=120).read().decode()   # a hang guard only
                break
            except OSError:
                time.sleep(0.1)
        assert "takigi" in html
        assert b'"takigi-bundle"' in urllib.request.urlopen(url + "bundle/bundle.json", timeout=120).read()
    finally:
        proc.terminate()
        proc.wait(timeout=120)
