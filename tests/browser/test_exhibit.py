"""The N-screen exhibit in headless Chromium (docs/exhibit.md, "Tests").

A flat 3 x 2 wall (tests use 96 x 54 pixels a screen) rendered screen by screen with the
off-axis projection of each rectangle from the eye:
- the screens join without seams: across every shared edge the step between the last pixel
  column (row) of one screen and the first of the next is no larger than the steps between
  neighbouring columns (rows) inside the screens there;
- the tiles are the whole wall: a single screen spanning the wall's rectangle, rendered at the
  wall's resolution, matches the stitched tiles (an independent reference: one projection);
- a straight rod in the scene, crossing five of the six screens, stays one straight line
  across them (a line fitted to its centre in wall pixels; per-screen fits agree).
Clock: pages of two screens whose own clocks are wrong by +5 s and -3 s (as machines on a
LAN may be) agree, after syncing to the server's clock, on the time, flicker sample and pose at
one server instant, and their reports to the server carry the instant they drew. A layout
with overlapping screens is refused by the viewer too, naming the screen.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from takigi.view.browser import console_errors, run_job
from takigi.view.exhibit import exhibit_server, render_layout, screen_urls
from takigi.view.exhibit_layout import wall_layout
from takigi.view.render import viewer_query
from tests.browser.conftest import png_array
from tests.browser.fixture_bundle import build_fixture_bundle

pytestmark = pytest.mark.browser

PX = (96, 54)
ROD = ([-3.0, 2.9, 9.0], [3.0, 0.6, 9.0], 0.03)     # 4 m from the eye, across the wall's view


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    from tests.browser.test_performance import _with_performance
    from tests.browser.walk_clip import walk_clip
    return _with_performance(build_fixture_bundle(tmp_path_factory.mktemp("exhibit") / "bundle"), walk_clip())


@pytest.fixture(scope="module")
def wall(bundle, tmp_path_factory):
    """The six tiles, the whole-wall reference, both with the rod; (tiles dict, whole)."""
    lay = wall_layout(pixels=PX)
    d = tmp_path_factory.mktemp("wall")
    s0 = lay.screens[0]
    bl = lay.screen("r1c0").bottom_left
    br = lay.screen("r1c2").bottom_right
    tl = lay.screen("r0c0").top_left
    whole = {"bottom_left": bl.tolist(), "bottom_right": br.tolist(), "top_left": tl.tolist(),
             "pixels": [3 * PX[0], 2 * PX[1]]}
    srv, _, _ = exhibit_server(bundle, lay, t0=2.0, speed=0.0)
    q = viewer_query(PX[0], 2 * PX[1], extra={"layout": "exhibit/layout.json"})
    steps = [{"expr": f"window.takigi.exhibit.addRod({ROD[0]}, {ROD[1]}, {ROD[2]})"}]
    steps += [{"expr": f"window.takigi.renderScreenAt({s.name!r}, 2.0)", "save_data_url": str(d / f"{s.name}.png")}
              for s in lay.screens]
    steps += [{"expr": f"window.takigi.renderScreenAt({json.dumps(whole)}, 2.0)", "save_data_url": str(d / "whole.png")}]
    with srv:
        out = run_job({"url": f"{srv.url}index.html?{q}", "width": PX[0], "height": 2 * PX[1],
                       "wait": "window.takigi.ready", "steps": steps}, timeout_s=900)
    assert not out.get("wait_error") and not out.get("page_text") and not console_errors(out), out
    tiles = {s.name: png_array(d / f"{s.name}.png").astype(np.float64) for s in lay.screens}
    assert all(t.shape == (PX[1], PX[0], 3) for t in tiles.values()) and s0.name == "r0c0"
    return tiles, png_array(d / "whole.png").astype(np.float64)


def stitched(tiles) -> np.ndarray:
    return np.concatenate([np.concatenate([tiles[f"r{r}c{c}"] for c in range(3)], axis=1) for r in range(2)], axis=0)


def _steps(img: np.ndarray, axis: int) -> np.ndarray:
    """Mean absolute step between neighbouring columns (axis=1) or rows (axis=0): one value per pair."""
    return np.abs(np.diff(img, axis=axis)).mean(axis=(1 - axis, 2))


def test_screens_join_without_seams(wall):
    tiles, _ = wall
    img = stitched(tiles)
    H, W = PX[1], PX[0]
    for axis, edges in ((1, [W, 2 * W]), (0, [H])):
        steps = _steps(img, axis)
        for e in edges:
            seam = steps[e - 1]                              # last column of one screen -> first of the next
            inside = np.concatenate([steps[e - 7:e - 2], steps[e:e + 5]])   # neighbours inside both screens
            print(f"axis {axis} edge {e}: seam step {seam:.2f}, inside median {np.median(inside):.2f} max {inside.max():.2f}")
            assert seam <= max(1.5 * np.median(inside), inside.max()) + 0.5


def test_tiles_are_the_whole_wall(wall):
    tiles, whole = wall
    diff = np.abs(stitched(tiles) - whole)
    print(f"tiles vs whole wall: mean {diff.mean():.3f}, 99th pct {np.percentile(diff, 99):.1f}, max {diff.max():.0f} levels")
    assert diff.mean() < 1.5 and np.percentile(diff, 99) < 24


def _rod_centres(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    red = (img[..., 0] > 200) & (img[..., 1] < 40) & (img[..., 2] < 40)
    xs, ys = [], []
    for x in range(img.shape[1]):
        rows = np.nonzero(red[:, x])[0]
        if 1 <= len(rows) <= 6 and rows.max() - rows.min() == len(rows) - 1:    # one contiguous run
            xs.append(x + 0.5)
            ys.append(rows.mean() + 0.5)
    return np.array(xs), np.array(ys)


def test_a_straight_line_stays_straight_across_screens(wall):
    tiles, _ = wall
    x, y = _rod_centres(stitched(tiles))
    assert len(x) > 200                                      # the rod crosses most of the 288 columns
    a, b = np.polyfit(x, y, 1)
    resid = y - (a * x + b)
    print(f"rod: {len(x)} columns, slope {a:.4f}, max residual {np.abs(resid).max():.2f} px")
    assert np.abs(resid).max() < 0.75
    # fitted separately on the left and the right column of screens, the lines agree where they meet
    W = PX[0]
    fits = [np.polyfit(x[m], y[m], 1) for m in (x < W, x > 2 * W)]
    assert abs(np.polyval(fits[0], 1.5 * W) - np.polyval(fits[1], 1.5 * W)) < 0.75
    assert abs(fits[0][0] - fits[1][0]) < 0.01


def test_screens_share_one_clock(bundle):
    lay = wall_layout(pixels=(64, 36))
    duration = json.loads((bundle / "bundle.json").read_text())["performance"]["duration_s"]
    srv, clock, reports = exhibit_server(bundle, lay, t0=1.0, speed=1.0)
    at = clock.epoch_ms + 4321.0                             # one server instant, 4.321 s into the clock
    urls = screen_urls(srv.url, lay)
    pages = [("r0c2", 5000), ("r1c1", -3000)]               # (screen, its own clock's error in ms)
    wait = ("window.takigi.ready.then(() => new Promise(res => { const f = () => "
            "(window.takigi.exhibit.state().t > 0 ? res() : setTimeout(f, 20)); f(); }))")
    probe = (f"(async () => {{ const e = window.takigi.exhibit; const t = e.timeAt({at!r}); await e.report(); "
             f"const s = e.state(); const hips = window.takigi.jointWorldPositions(['Hips'], t).Hips; "
             f"return JSON.stringify({{t, hips, flicker: s.flicker, offset: s.offsetMs, rtt: s.rttMs, "
             f"flickerAt: (() => {{ const f = window.takigi.app.bundle.fire.fires[0].signal; "
             f"const tm = ((t % f.loopS) + f.loopS) % f.loopS; return Math.floor(tm * f.sampleRateHz) % f.samples.length; }})() }}); }})()")
    first = f"{urls[pages[0][0]]}&clock_skew_ms={pages[0][1]}"
    steps = [{"expr": probe}]
    for name, skew in pages[1:]:
        steps += [{"goto": f"{urls[name]}&clock_skew_ms={skew}", "wait": wait}, {"expr": probe}]
    # the viewer refuses a bad layout too (exhibit.ts checkLayout), naming the screen
    bad = lay.to_json()
    for k in ("bottom_left", "bottom_right", "top_left"):
        bad["screens"][1][k][0] -= 0.3                        # r0c1 slides over r0c0
    srv.httpd.routes["/exhibit/bad.json"] = lambda q: (200, "application/json", json.dumps(bad).encode())
    steps.append({"goto": urls["r0c0"].replace("exhibit%2Flayout.json", "exhibit%2Fbad.json"), "wait": "window.takigi.ready"})
    with srv:
        out = run_job({"url": first, "width": 64, "height": 36, "wait": wait, "steps": steps}, timeout_s=900)
    refused = out["results"][-1]
    assert 'screen "r0c0": overlaps screen "r0c1"' in refused["page_text"], refused
    out["console"] = [m for m in out["console"] if "overlaps" not in m.get("text", "")]
    assert not out.get("wait_error"), out
    assert not [e for e in console_errors(out) if "overlaps" not in e], out
    got = [json.loads(r) for r in out["results"] if isinstance(r, str)]
    assert len(got) == len(pages)
    expect_t = clock.time_at(at)
    for (name, skew), g in zip(pages, got):
        print(f"{name} skew {skew:+d} ms: offset {g['offset']:.1f} ms (rtt {g['rtt']:.1f}), t({at - clock.epoch_ms:.0f} ms) = {g['t']:.4f}")
        assert abs(g["offset"] - skew * -1) < g["rtt"] / 2 + 5   # Cristian: |error| <= rtt / 2 (+ clock reads)
        assert abs(g["t"] - expect_t) < 0.02                     # the same instant on every screen
    assert len({g["flickerAt"] for g in got}) == 1                # one flicker sample ...
    hips = np.array([g["hips"] for g in got])
    assert np.abs(hips - hips[0]).max() < 0.01                    # ... and one pose (< 1 cm apart)
    # the pages reported the server instant they drew and their time then: t = t0 + (S - epoch)
    last = reports.last()
    assert {n for n, _ in pages} <= set(last)
    for name, _ in pages:
        rep = last[name]
        assert abs(rep["t"] - clock.time_at(rep["server_ms"]) % duration) < 1e-6
        assert rep["server_ms"] <= rep["received_ms"] + rep["rtt_ms"] / 2 + 5
        assert rep["received_ms"] - rep["server_ms"] < 120_000     # the frame it reports was recent
