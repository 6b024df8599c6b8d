"""The shader's cost levers keep the picture (docs/viewer.md "Shader cost"): on the close-up
of the default bundle at night, the per-pixel specular cull, the fold of the sky's weak
lights into the SH and the level blend over the middle half of each level interval change
the costume's linear radiance by < 1 % on average, and they do act (the image is not
identical). The levers that are exact (one light pass, the tap loop that ends, options
compiled out) are held by the parity tests instead."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]


def lever_difference(bundle, w: int = 96, h: int = 54) -> tuple[float, int, int]:
    """(mean |on - off| / mean over costume pixels in linear sRGB, largest 8-bit difference,
    costume pixel count) between the levers on (default) and off."""
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_viewer import JS_CLOSEUP

    from takigi.view.browser import console_errors, run_job
    from takigi.view.render import viewer_query
    from takigi.view.server import ViewerServer
    from tests.browser.conftest import png_array
    q = viewer_query(w, h, mode="render", still=True, extra={"shadows": 0, "reflection": 0})
    off = ("(window.takigi.app.rig.uniforms.uBtfCull.value = 0, window.takigi.app.rig.uniforms.uBtfStaticFold.value = 0,"
           " window.takigi.app.btfMaterial.uniforms.uBtfLevelBlend.value = 1, 1)")
    steps = [{"expr": f"{JS_CLOSEUP}('Spine2', 0.6, 40)"}, {"expr": "window.takigi.renderAt(0)"},
             {"expr": "window.takigi.renderIdsAt(0)"}, {"expr": off}, {"expr": "window.takigi.renderAt(0)"}]
    with ViewerServer(bundle) as srv:
        out = run_job({"url": f"{srv.url}index.html?{q}", "width": w, "height": h, "wait": "window.takigi.ready",
                       "steps": steps}, timeout_s=900)
    assert not console_errors(out), console_errors(out)
    r = out["results"]
    on, ids, no = png_array(r[1]).astype(float), png_array(r[2]), png_array(r[4]).astype(float)
    mask = (ids[..., 0] > 250) & (ids[..., 2] < 5)

    def lin(x):
        x = x / 255
        return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    a, b = lin(no)[mask], lin(on)[mask]
    return float(np.abs(a - b).mean() / a.mean()), int(np.abs(on - no)[mask].max()), int(mask.sum())


def test_cost_levers_keep_the_close_up(bundle_dir):
    rel, worst, n = lever_difference(bundle_dir)
    print(f"levers on vs off: mean {rel:.4f} of the costume's radiance, worst {worst}/255 over {n} px")
    assert n > 0.6 * 96 * 54
    assert 0 < rel < 0.01
    assert worst <= 24
