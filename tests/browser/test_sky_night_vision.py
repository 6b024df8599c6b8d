"""The scotopic shift of night vision (issue 21 item 4; docs/viewer.md "Night vision",
viewer/src/shaders/night_vision.glsl): at night the adapted eye sees the dim parts of the
picture with its rods, so the image loses chroma and its hues move towards blue; at dusk the
eye is photopic and the picture is what it was without the shift.

One page session renders the audience seat at 19:20 (night), at 19:20 with the bonfires out
(the eye adapted to the twilight alone, L_a < 1 cd/m^2) and at 18:40 (dusk), each with the shift
on and off (`NIGHT_VISION.enabled`, reached through the costume material's uniforms). The
colour measures are CIELAB (CIE 15:2004) of the 8-bit sRGB frames, written here from the
standard formulas (not the shader's XYZ maths). With the fires lit the eye adapts to the stage
(L_a ~ 12.6 cd/m^2, nearly photopic) and only the dim parts shift, a little; without them the
whole picture is mesopic and the shift is strong."""

from __future__ import annotations

import numpy as np
import pytest

from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_READY, png_array

pytestmark = [pytest.mark.browser, pytest.mark.slow]

W, H = 160, 90
NIGHT, DUSK = 2400.0, 0.0          # sky seconds: 19:20 and 18:40 in the default series
NV = "window.takigi.app.btfMaterial.uniforms.takigiNightVision"


def srgb8_to_lab(img: np.ndarray) -> np.ndarray:
    """CIELAB (D65 white) of 8-bit sRGB pixels: IEC 61966-2-1 decoding, the Rec.709 matrix,
    CIE 15:2004's L*a*b*."""
    c = img.astype(float) / 255
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124564, 0.3575761, 0.1804375],
                  [0.2126729, 0.7151522, 0.0721750],
                  [0.0193339, 0.1191920, 0.9503041]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    d = 6 / 29
    f = np.where(xyz > d ** 3, np.cbrt(xyz), xyz / (3 * d * d) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], axis=-1)


@pytest.fixture(scope="module")
def frames(bundle_dir):
    def at(sky_time, on, fire="near_field"):
        return {"expr": f"({NV}.enabled = {str(on).lower()}, window.takigi.setOption('fireMode', '{fire}'),"
                        f" window.takigi.setOption('skyTime', {sky_time}), window.takigi.renderAt(0))"}
    state = {"expr": f"({{ value: {NV}.value.toArray(), La: window.takigi.app.adaptation.scene }})"}
    steps = [at(NIGHT, True), state, at(NIGHT, False), at(DUSK, True), state, at(DUSK, False), at(NIGHT, True),
             at(NIGHT, True, "off"), state, at(NIGHT, False, "off")]
    with ViewerServer(bundle_dir) as srv:
        out = run_job({"url": f"{srv.url}index.html?mode=render&w={W}&h={H}&static=sky&skyrate=0&camera=shiro_shoin"
                              "&motion=off&gui=0",
                       "width": W, "height": H, "wait": WAIT_READY, "steps": steps}, timeout_s=900)
    assert out.get("wait_error") is None and out["page_text"] == "", out.get("page_text")
    assert console_errors(out) == []
    r = out["results"]
    img = {k: png_array(r[i]).astype(int) for k, i in
           (("night_on", 0), ("night_off", 2), ("dusk_on", 3), ("dusk_off", 5), ("night_again", 6),
            ("dark_on", 7), ("dark_off", 9))}
    print(f"night: uniform {r[1]['value']}, L_a {r[1]['La']:.2f} cd/m^2; dusk: uniform {r[4]['value']}, "
          f"L_a {r[4]['La']:.1f} cd/m^2; fires out: L_a {r[8]['La']:.3f} cd/m^2")
    return img, r[1], r[4]


def chroma_change(img, on_key, off_key, what):
    """Lab of the two frames, their chroma, and which pixels changed (printed)."""
    on, off = srgb8_to_lab(img[on_key]), srgb8_to_lab(img[off_key])
    c_on, c_off = np.hypot(on[..., 1], on[..., 2]), np.hypot(off[..., 1], off[..., 2])
    changed = np.any(img[on_key] != img[off_key], axis=-1)
    db = on[..., 2] - off[..., 2]
    print(f"{what}: mean chroma C*ab {c_off.mean():.2f} -> {c_on.mean():.2f}; mean b* {off[..., 2].mean():.2f} -> "
          f"{on[..., 2].mean():.2f}; {changed.mean():.1%} of the pixels changed, b* fell in "
          f"{np.mean(db[changed] < 0):.1%} of them, chroma in {np.mean(c_on[changed] < c_off[changed]):.1%}; "
          f"changed pixels: chroma {c_off[changed].mean():.2f} -> {c_on[changed].mean():.2f}, "
          f"b* {off[..., 2][changed].mean():.2f} -> {on[..., 2][changed].mean():.2f}, "
          f"L* {off[..., 0][changed].mean():.1f} -> {on[..., 0][changed].mean():.1f}")
    return on, off, c_on, c_off, changed, db


def test_night_loses_chroma_and_shifts_blue(frames):
    img, night, _ = frames
    assert night["value"][1] == 1                      # the shift is on at night
    on, off, c_on, c_off, changed, db = chroma_change(img, "night_on", "night_off", "night")
    assert changed.mean() > 0.3                        # the dim stage, the hall and the sky
    assert c_on.mean() < c_off.mean() and c_on[changed].mean() < 0.99 * c_off[changed].mean()   # colours fade
    assert on[..., 2].mean() < off[..., 2].mean()      # and move towards blue (b* falls)
    assert np.mean(db[changed] < 0) > 0.75 and np.mean(c_on[changed] < c_off[changed]) > 0.7
    # the fire-lit flames stay photopic: the brightest 1 % of the pixels keep their colour
    lum = off[..., 0]
    top = lum >= np.percentile(lum, 99)
    assert np.abs(c_on[top] - c_off[top]).mean() < 0.05 * c_off[top].mean()


def test_a_night_without_fires_is_mesopic(frames):
    """Without the fires the eye adapts to the twilight (L_a < 1 cd/m^2): nearly every pixel
    shifts, and more than with the fires lit. The twilit picture is already blue, and the rods'
    percept (chromaticity 0.25, 0.25) is bluish too, so its hue moves further to blue while its
    chroma need not fall (the warm, fire-lit night above is where chroma falls)."""
    img = frames[0]
    on, off, _, _, changed, db = chroma_change(img, "dark_on", "dark_off", "night, fires out")
    lit_on, lit_off = srgb8_to_lab(img["night_on"]), srgb8_to_lab(img["night_off"])
    assert changed.mean() > 0.8
    assert on[..., 2].mean() < off[..., 2].mean() - 1 and np.mean(db[changed] < 0) > 0.85
    assert np.abs(db).mean() > 2 * np.abs(lit_on[..., 2] - lit_off[..., 2]).mean()


def test_dusk_is_unchanged(frames):
    img, _, dusk = frames
    d = np.abs(img["dusk_on"] - img["dusk_off"])
    print(f"dusk: L_a {dusk['La']:.0f} cd/m^2; {np.mean(d.max(axis=-1) > 0):.2%} of the pixels differ, at most {d.max()}/255")
    # only the deepest shadows are mesopic at dusk: a few pixels, near black
    assert np.mean(d.max(axis=-1) > 0) < 0.005
    assert np.abs(img["dusk_on"].mean() - img["dusk_off"].mean()) < 0.05


def test_the_shift_follows_the_sky_time_not_the_history(frames):
    img, _, _ = frames
    assert np.array_equal(img["night_on"], img["night_again"])   # night after dusk: the same frame
