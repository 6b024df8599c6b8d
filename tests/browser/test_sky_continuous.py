"""The continuous sky in the viewer (issue 21 item 4, "What it must show"; docs/lighting.md "A
continuous sky" and "Eye adaptation"): one page session moves the sky time from dusk to night
and back, reading the scene-linear sky state (the mixed background's mean, the blended light
set) and the rendered frames."""

from __future__ import annotations

import json

import numpy as np
import pytest

from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_READY, luminance, png_array, srgb_to_linear

pytestmark = [pytest.mark.browser, pytest.mark.slow]

W, H = 160, 90
# dusk -> night -> dusk -> night, with sky times between frames (630 s: halfway from 600 to 660)
SWEEP = [0.0, 630.0, 1200.0, 1830.0, 2400.0, 1200.0, 0.0, 2400.0]
STATE = """(() => { const a = window.takigi.app, r = a.rig, b = r.skyBlendNow();
  const tot = (s) => s.lights.reduce((x, l) => x + 0.2126 * l.E.x + 0.7152 * l.E.y + 0.0722 * l.E.z, 0);
  const sh0 = (s) => s.sh ? s.sh.flatMap((c) => [c.x, c.y, c.z]) : [];
  return { skyTime: r.state.skyTime, blend: b, meanUp: a.skyBackdrop.meanUp, adaptation: a.adaptation,
           exposure: a.renderer.toneMappingExposure, bgIntensity: a.scene.backgroundIntensity,
           total: tot(r.staticSet()), sh0: sh0(r.staticSet()),
           frameTotals: [tot(r.sky[b.i0].set), tot(r.sky[b.i1].set)], frameSh0: [sh0(r.sky[b.i0].set), sh0(r.sky[b.i1].set)],
           frameMeanUp: [a.skyBackdrop.view.panoramas.meanUp[b.i0], a.skyBackdrop.view.panoramas.meanUp[b.i1]],
           starsVisible: a.skyBackdrop.stars.visible }; })()"""
MEANS = "window.takigi.app.skyBackdrop.view.panoramas.meanUp"


@pytest.fixture(scope="module")
def sweep(bundle_dir, tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("skysweep")
    steps = [{"expr": MEANS}, {"expr": f"(window.takigi.setOption('skyTime', {SWEEP[-1]}), window.takigi.renderIdsAt(0))",
                               "save_data_url": str(out_dir / "ids.png")}]
    for k, s in enumerate(SWEEP):
        steps += [{"expr": f"(window.takigi.setOption('skyTime', {s}), window.takigi.renderAt(0))",
                   "save_data_url": str(out_dir / f"sky_{k}.png")}, {"expr": STATE}]
    with ViewerServer(bundle_dir) as srv:
        out = run_job({"url": f"{srv.url}index.html?mode=render&w={W}&h={H}&static=sky&skyrate=0&camera=shiro_shoin",
                       "width": W, "height": H, "wait": WAIT_READY, "steps": steps}, timeout_s=600)
    assert out.get("wait_error") is None and out["page_text"] == "", out.get("page_text")
    assert console_errors(out) == []
    r = out["results"]
    states = [r[3 + 2 * k] for k in range(len(SWEEP))]
    images = [png_array(out_dir / f"sky_{k}.png") for k in range(len(SWEEP))]
    ids = png_array(out_dir / "ids.png")
    print(json.dumps([{k: s[k] for k in ("skyTime", "meanUp", "exposure", "bgIntensity")} | {"La": s["adaptation"]["scene"]}
                      for s in states], indent=None))
    return {"means": r[0], "states": states, "images": images, "background": np.all(ids == 0, axis=-1)}


def test_the_background_darkens_monotonically_over_sky_time(sweep, bundle_dir):
    means = np.asarray(sweep["means"])           # scene-linear, before adaptation: one per frame
    doc = json.loads((bundle_dir / "lights/static.json").read_text())
    assert len(means) == len(doc["frames"]) >= 41  # a frame a minute over 18:40-19:20
    assert np.all(np.diff(means) < 0), means
    assert means[0] / means[-1] > 100              # dusk to nautical twilight: two decades and more
    s = {st["skyTime"]: st for st in sweep["states"]}
    ordered = [s[t]["meanUp"] for t in sorted(s)]
    assert all(b < a for a, b in zip(ordered, ordered[1:]))


def test_the_light_between_frames_lies_between_its_neighbours(sweep):
    st = next(x for x in sweep["states"] if x["skyTime"] == 630.0)
    assert st["blend"]["i1"] == st["blend"]["i0"] + 1 and st["blend"]["f"] == pytest.approx(0.5)
    f = st["blend"]["f"]
    for now, (a, b) in ((st["total"], st["frameTotals"]), (st["meanUp"], st["frameMeanUp"])):
        assert min(a, b) < now < max(a, b)
        assert now == pytest.approx((1 - f) * a + f * b, rel=1e-6)
    now, a, b = (np.asarray(x) for x in (st["sh0"], *st["frameSh0"]))
    assert now.shape == (27,)
    np.testing.assert_allclose(now, (1 - f) * a + f * b, rtol=1e-6, atol=1e-12)
    assert np.all(now >= np.minimum(a, b) - 1e-12) and np.all(now <= np.maximum(a, b) + 1e-12)


def test_nothing_is_black_at_night(sweep):
    bg = sweep["background"]
    assert bg.mean() > 0.05                         # the seat sees sky above the roof
    for st, img in zip(sweep["states"], sweep["images"]):
        if st["skyTime"] != 2400.0:
            continue
        lum = luminance(srgb_to_linear(img))[bg]
        print(f"night background: mean sRGB {img[bg].mean():.1f}, 5th percentile luminance {np.percentile(lum, 5):.4f}")
        assert np.percentile(img[bg].max(axis=-1), 5) >= 6      # 95 % of the sky above 6/255
        assert img[bg].mean() >= 12


def test_no_white_out_from_dusk_to_night_and_back(sweep):
    sat = [float(np.mean(img.max(axis=-1) >= 250)) for img in sweep["images"]]
    print("saturated fractions:", [round(x, 4) for x in sat])
    assert max(sat) < 0.02
    keys = [st["adaptation"]["key"] for st in sweep["states"]]
    assert max(keys) < 0.2                          # the adaptation luminance maps far below white
    # the same sky time gives the same state, whatever came before (no frame history)
    first, again = sweep["states"][0], sweep["states"][6]
    assert again["exposure"] == first["exposure"] and again["meanUp"] == first["meanUp"]
    diff = np.abs(sweep["images"][0].astype(int) - sweep["images"][6].astype(int))
    assert diff.max() == 0, (int(diff.max()), int((diff > 0).sum()))   # bit-identical, the floor mirror on
