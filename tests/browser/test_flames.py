"""Flames up close (issue 21, item 6): tongues, flicker-coupled brightness, sparks and smoke,
deterministic in t. One page (tests/browser/flames_job.py): the camera 1.3 m in front of the
fire nearest the default camera, the other fires hidden, 160 x 160.

- Tongues: the flame's silhouette (the ID pass, the flame alone) is not convex: its solidity
  (area / convex-hull area) is below MAX_SOLIDITY, which the old teardrop flame exceeded
  (measured with the viewer before this change, docs/viewer.md "Flames"), and it changes
  between t and t + 0.1 s.
- Sparks: showing the sparks adds small bright isolated dots above the flame's top, and
  they are elsewhere 0.1 s later.
- Smoke: showing the smoke changes the region above the flame and greys it (lowers its
  chroma), without brightening it.
- The same t gives the same bytes (the fire rendered again after another time: no frame history).
- Brightness follows s(t): the flame alone over black at the low, middle and high quantiles of
  its s(t) has ordered total luminance.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import ConvexHull

from takigi.view.browser import gl_warnings
from tests.browser.conftest import luminance, png_array, srgb_to_linear
from tests.browser.flames_job import flame_job, frame_step

pytestmark = [pytest.mark.browser]

W = H = 160
DIST_M = 1.3
T0 = 2.0
# Tongues are measured on the upper half of the silhouette (the fuel bed below is a solid
# block in either flame), as the mean solidity over TONGUE_TIMES. The old teardrop measured
# 0.847 (0.735-0.923), the tongued flame 0.736 (0.646-0.824) in this view (docs/viewer.md,
# "Flames": bench/results/flames.txt); the bound sits between them.
TONGUE_TIMES = (1.0, 2.0, 3.0, 4.0, 5.0)
MAX_UPPER_SOLIDITY = 0.80
ALL = ("scene", "flame", "sparks", "smoke")


def flame_steps(t0: float = T0) -> list[dict]:
    t1 = round(t0 + 0.1, 3)
    fx = ("flame", "sparks", "smoke")
    return [
        frame_step(t0, parts=("flame",), ids=True),                 # 0: silhouette at t0
        frame_step(t1, parts=("flame",), ids=True),                 # 1: silhouette at t0 + 0.1
        frame_step(t0, parts=ALL),                                  # 2: everything at t0
        frame_step(t1, parts=ALL),                                  # 3: everything at t0 + 0.1
        frame_step(t0, parts=fx),                                   # 4: the fire alone at t0
        frame_step(t0, parts=("scene", "flame", "smoke")),          # 5: no sparks at t0
        frame_step(t1, parts=("scene", "flame", "smoke")),          # 6: no sparks at t0 + 0.1
        frame_step(t0, parts=("scene", "flame", "sparks")),         # 7: no smoke at t0
        frame_step(t1, parts=fx),                                   # 8: the fire alone at t0 + 0.1
        frame_step(t0, parts=fx),                                   # 9: ... and at t0 again
        *[frame_step(t, parts=("flame",), ids=True) for t in TONGUE_TIMES if t != t0],   # 10-13
        *[frame_step(f"window.takigiPick({q})", parts=("flame",), black=True) for q in (0.05, 0.5, 0.95)],  # 14-16
    ]


def flame_mask(ids: np.ndarray) -> np.ndarray:
    """Pixels the ID pass marks as flame (pure blue)."""
    g = ids.astype(int)
    return (g[..., 2] > 200) & (g[..., 0] < 40) & (g[..., 1] < 40)


def solidity(mask: np.ndarray) -> float:
    """Area of the mask over the area of the convex hull of its pixels' corners."""
    yy, xx = np.nonzero(mask)
    corners = np.concatenate([np.stack([xx + dx, yy + dy], 1) for dx in (0, 1) for dy in (0, 1)])
    return float(mask.sum() / ConvexHull(corners).volume)


@pytest.fixture(scope="module")
def flames(bundle_dir):
    r = flame_job(bundle_dir, flame_steps(), W, H, dist=DIST_M)
    r["img"] = [png_array(f) for f in r["frames"]]
    return r


def upper_solidity(mask: np.ndarray) -> float:
    """Solidity of the upper half (rows) of the mask's bounding box."""
    rows = np.nonzero(mask.any(axis=1))[0]
    u = mask.copy()
    u[(rows.min() + rows.max()) // 2:] = False
    return solidity(u)


def test_flame_has_tongues(flames):
    img = flames["img"]
    m0, m1 = flame_mask(img[0]), flame_mask(img[1])
    masks = [m0] + [flame_mask(x) for x in img[10:14]]             # TONGUE_TIMES (T0 is frame 0)
    assert all(m.sum() > 200 for m in masks + [m1]), [int(m.sum()) for m in masks]   # the flame fills part of the frame
    sol = [upper_solidity(m) for m in masks]
    change = float((m0 ^ m1).sum() / (m0 | m1).sum())
    print(f"upper-half solidity at t = {TONGUE_TIMES}: {np.round(sol, 3).tolist()}, mean {np.mean(sol):.3f}; "
          f"whole silhouette {np.round([solidity(m) for m in masks], 3).tolist()}; "
          f"silhouette change t -> t + 0.1 s: {change:.3f} of the union")
    assert np.mean(sol) < MAX_UPPER_SOLIDITY
    assert change > 0.1                      # the tongues move


def _flame_top(flames) -> int:
    """The highest row of the flame in either silhouette."""
    rows = np.nonzero((flame_mask(flames["img"][0]) | flame_mask(flames["img"][1])).any(axis=1))[0]
    return int(rows.min())


def test_sparks_above_the_flame_and_moving(flames):
    img, top = flames["img"], _flame_top(flames)
    masks = []
    for full, nosp in ((img[2], img[5]), (img[3], img[6])):
        d = (full.astype(int) - nosp.astype(int)).max(axis=2)
        m = d > 12                                           # added light
        m[top - 2:] = False                                  # above the flame's top only
        masks.append(m)
    lab = [ndimage.label(m) for m in masks]
    sizes = [np.bincount(lb.ravel())[1:] for lb, _ in lab]
    print(f"spark pixels above the flame top (row {top}): {[int(m.sum()) for m in masks]}, "
          f"dots {[n for _, n in lab]}, largest dot {[int(s.max()) if len(s) else 0 for s in sizes]} px")
    assert max(n for _, n in lab) >= 2                       # embers above the flame at some t
    assert all(len(s) == 0 or s.max() <= 30 for s in sizes)  # isolated dots, not a glow
    both = masks[0] & masks[1]
    assert both.sum() < 0.5 * min(m.sum() for m in masks if m.sum()) + 1e-9 or min(m.sum() for m in masks) == 0
    assert not np.array_equal(masks[0], masks[1])            # they move


def test_smoke_greys_the_region_above(flames):
    img, top = flames["img"], _flame_top(flames)
    with_smoke, without = img[2].astype(int), img[7].astype(int)
    above = np.zeros((H, W), bool)
    above[:max(top - 2, 0)] = True
    changed = (np.abs(with_smoke - without).max(axis=2) >= 2) & above
    lin_w, lin_o = srgb_to_linear(img[2]), srgb_to_linear(img[7])
    chroma = lambda x: x.max(axis=-1) - x.min(axis=-1)      # noqa: E731
    cw, co = chroma(lin_w)[changed].mean(), chroma(lin_o)[changed].mean()
    lw, lo = luminance(lin_w)[changed].mean(), luminance(lin_o)[changed].mean()
    frac = float(changed.sum() / above.sum())
    print(f"smoke: {frac:.3f} of the pixels above the flame change; there chroma {co:.4f} -> {cw:.4f}, "
          f"luminance {lo:.4f} -> {lw:.4f} (linear)")
    assert frac > 0.03
    assert cw < co                                           # greyer
    assert lw < lo * 1.05                                    # not a glow


def test_same_time_same_bytes(flames):
    f = flames["frames"]
    # the fire alone (flame, sparks, smoke: the live cloth of the scene steps with drawn frames)
    # at t0, t0 + 0.1 and t0 again: identical PNGs
    assert f[4] == f[9]
    assert f[4] != f[8]


def test_brightness_follows_the_flicker(flames):
    sig = sorted(flames["placed"]["signal"], key=lambda x: x[1])
    pick = lambda q: sig[min(len(sig) - 1, round(q * (len(sig) - 1)))]   # noqa: E731 (takigiPick's twin)
    lows = [pick(q) for q in (0.05, 0.5, 0.95)]
    tot = [float(luminance(srgb_to_linear(x)).sum()) for x in flames["img"][14:17]]
    print("s(t) at the 5/50/95 % quantiles: " + ", ".join(f"t = {t:.2f} s: s = {s:.3f}" for t, s in lows)
          + "; total flame luminance " + ", ".join(f"{x:.1f}" for x in tot))
    assert lows[0][1] < lows[1][1] < lows[2][1]
    assert tot[0] < tot[1] < tot[2]


def test_no_console_errors_or_gl_warnings(flames):
    out = flames["out"]
    assert gl_warnings(out) == []
    assert not out.get("page_errors"), out.get("page_errors")
