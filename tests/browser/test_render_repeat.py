"""One instant renders to the same pixels whatever was rendered before, with the floor mirror on
(issue 21; docs/viewer.md "Floor reflection"): in one page renderAt(t1), renderAt(t2),
renderAt(t1) give two bit-identical t1 images, and `takigi render` (render_frames: a new
browser, the same query) gives those pixels too.

What it guards: three.js's Reflector draws the mirror with shadowMap.autoUpdate off, so the
mirror once showed the shadows of the previously drawn instant (one level on ~0.1 % of the
floor's pixels). The test checks that its view can show that: t1 and t2 differ (another pose,
other shadows in between) and the mirror changes the picture (reflection on vs off)."""

from __future__ import annotations

import numpy as np
import pytest

from takigi.view.browser import run_job
from takigi.view.render import render_frames, viewer_query
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_READY, png_array

pytestmark = [pytest.mark.browser]   # one page of five frames and one of one, 160 x 90

W, H = 160, 90
T1, T2 = 3.0, 9.0                    # the performer at two places of the default performance
CAMERA = "orbit"                     # looking down on the performer and its mirror image


@pytest.fixture(scope="module")
def frames(bundle_dir, tmp_path_factory):
    q = viewer_query(W, H, camera=CAMERA)
    steps = [{"expr": f"window.takigi.renderAt({T1})"}, {"expr": f"window.takigi.renderAt({T2})"},
             {"expr": f"window.takigi.renderAt({T1})"},
             {"expr": f"(window.takigi.setOption('reflection', false), window.takigi.renderAt({T1}))"},
             {"expr": "window.takigi.app.reflectionOn"}]
    with ViewerServer(bundle_dir) as srv:
        out = run_job({"url": f"{srv.url}index.html?{q}", "width": W, "height": H, "wait": WAIT_READY,
                       "steps": steps}, timeout_s=600)
    r = out["results"]
    assert r[4] is False                                    # the option did switch the mirror off
    png = tmp_path_factory.mktemp("repeat") / "t1.png"
    render_frames(bundle_dir, [T1], [png], width=W, height=H, camera=CAMERA, quiet=True)
    return {"t1": png_array(r[0]), "t2": png_array(r[1]), "t1_again": png_array(r[2]),
            "t1_off": png_array(r[3]), "cli": png_array(png.read_bytes())}


def _changed(a, b) -> np.ndarray:
    return np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > 0


def test_the_view_shows_the_mirror_and_a_different_instant(frames):
    """The check below could fail: the frame between differs, and the mirror is in the picture."""
    between = _changed(frames["t1"], frames["t2"]).mean()
    mirror = _changed(frames["t1"], frames["t1_off"]).sum()
    print(f"t1 vs t2: {between:.3f} of the pixels differ; reflection on vs off: {mirror} pixels")
    assert between > 0.01
    assert mirror > 50


def test_same_instant_after_another_is_bit_identical_with_the_mirror_on(frames):
    d = _changed(frames["t1"], frames["t1_again"])
    assert d.sum() == 0, f"{d.sum()} pixels differ between renderAt({T1}) before and after renderAt({T2})"


def test_takigi_render_gives_the_pages_pixels(frames):
    d = _changed(frames["cli"], frames["t1"])
    assert d.sum() == 0, f"{d.sum()} pixels differ between `takigi render` at t = {T1} and the page's renderAt"
