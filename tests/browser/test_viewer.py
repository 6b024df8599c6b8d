"""The viewer on the default bundle in headless chromium (issue 7, "must show"):
- the bundle loads with no console errors and the frame shows costume, stage and fires,
  checked from the image (an ID pass says where each is; the beauty frame is checked there);
- the gold (kinran) brightness follows the bonfire flicker between two times;
- frames are deterministic for a time (same session and a separate `takigi render` run);
- a missing or malformed bundle part gives a clear message in the page and in the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from takigi.cli import main
from takigi.view.browser import console_errors, run_job
from takigi.view.render import render_frame, viewer_query
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_READY, luminance, png_array, srgb_to_linear

pytestmark = [pytest.mark.browser, pytest.mark.slow]   # ~70 s: SwiftShader compiles and draws whole frames


def _ids(img):
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return {
        "costume": (r > 200) & (b < 40) & (g < 140),
        "kinran": (r > 200) & (g < 16) & (b < 40),
        "stage": (r < 40) & (g > 200) & (b < 40),
        "fire": (r < 40) & (g < 40) & (b > 200),
        "background": (r < 10) & (g < 10) & (b < 10),
    }


def _flicker_times(bundle_dir, performer=(0.0, 1.9, 0.0)):
    """Two times at which the total bonfire irradiance at the performer is lowest / highest."""
    doc = json.loads((bundle_dir / "lights/fire.json").read_text())
    ts = np.arange(0.0, doc["loop_s"], 0.05)
    tot = np.zeros_like(ts)
    for f in doc["fires"]:
        sig = np.asarray(f["signal"])
        x = ts * doc["sample_rate_hz"]
        i = np.floor(x).astype(int) % len(sig)
        fr = x - np.floor(x)
        s = (1 - fr) * sig[i] + fr * sig[(i + 1) % len(sig)]     # lights.md "signal(t)"
        d2 = np.sum((np.asarray(f["position_m"]) - performer) ** 2)
        tot += np.dot(f["intensity_w_sr"], [0.2126, 0.7152, 0.0722]) * s / d2
    lo, hi = int(np.argmin(tot)), int(np.argmax(tot))
    return float(ts[lo]), float(ts[hi]), float(tot[hi] / tot[lo])


@pytest.fixture(scope="module")
def frames(bundle_dir):
    t_lo, t_hi, ratio = _flicker_times(bundle_dir)
    q_wide = viewer_query(480, 270, camera="shiro_shoin")
    q_close = viewer_query(400, 225, camera="orbit", still=True)   # a still figure under the flicker
    with ViewerServer(bundle_dir) as srv:
        out = run_job({"url": f"{srv.url}index.html?{q_wide}", "width": 480, "height": 270, "wait": WAIT_READY,
                       "steps": [{"expr": "window.takigi.renderAt(2.0)"}, {"expr": "window.takigi.renderIdsAt(2.0)"},
                                 {"goto": f"{srv.url}index.html?{q_close}", "wait": WAIT_READY},
                                 {"expr": f"window.takigi.renderAt({t_lo})"}, {"expr": f"window.takigi.renderAt({t_hi})"},
                                 {"expr": f"window.takigi.renderAt({t_lo})"}, {"expr": f"window.takigi.renderIdsAt({t_lo})"}]},
                      timeout_s=300)
    r = out["results"]
    return {"out": out, "wide": png_array(r[0]), "wide_ids": png_array(r[1]), "nav": r[2],
            "lo": png_array(r[3]), "hi": png_array(r[4]), "lo_again": r[5], "lo_first": r[3],
            "close_ids": png_array(r[6]), "t_lo": t_lo, "t_hi": t_hi, "ratio": ratio}


def test_loads_without_console_errors(frames):
    out = frames["out"]
    assert out.get("wait_error") is None and out["page_text"] == "" and not frames["nav"]["wait_error"]
    assert console_errors(out) == []


def test_frame_shows_costume_stage_and_fires(frames):
    img, ids = frames["wide"], _ids(frames["wide_ids"])
    n = img.shape[0] * img.shape[1]
    counts = {k: int(v.sum()) for k, v in ids.items()}
    assert counts["costume"] >= 40, counts
    assert counts["fire"] >= 40, counts
    assert counts["stage"] >= 0.15 * n, counts
    lum = luminance(srgb_to_linear(img))
    lin = srgb_to_linear(img)
    fire, stage, costume = (ids[k] for k in ("fire", "stage", "costume"))
    # fires: the brightest thing in the frame, flame-coloured (red > green > blue)
    assert lum[fire].mean() > 4 * lum[stage].mean()
    rgb = lin[fire].mean(axis=0)
    assert rgb[0] > rgb[1] > rgb[2]
    # stage and costume: lit (not black) and the costume textured (the BTF, not a flat colour)
    assert np.median(img[stage].max(axis=1)) > 8
    assert np.median(img[costume].max(axis=1)) > 8
    assert img[costume].astype(float).std(axis=0).max() > 4


def test_gold_brightness_follows_the_flicker(frames):
    assert frames["ratio"] > 1.2          # the two times differ enough in firelight to see
    kin = _ids(frames["close_ids"])["kinran"]
    assert kin.sum() >= 100
    lo = luminance(srgb_to_linear(frames["lo"]))[kin].mean()
    hi = luminance(srgb_to_linear(frames["hi"]))[kin].mean()
    print(f"kinran mean luminance: t={frames['t_lo']:.2f}s {lo:.4f}, t={frames['t_hi']:.2f}s {hi:.4f}, "
          f"fire irradiance ratio {frames['ratio']:.2f}")
    assert hi > 1.05 * lo


def _same_picture(a, b, stage):
    """Bit-identical, the floor mirror included (one instant renders the same whatever was
    drawn before: tests/browser/test_render_repeat.py); `stage` names where a difference is."""
    diff = np.abs(a.astype(int) - b.astype(int)).max(axis=-1)
    assert diff.max() == 0, (int(diff.max()), int((diff > 0).sum()), int((diff > 0)[stage].sum()))


def test_frames_are_deterministic(frames, bundle_dir, tmp_path):
    stage = _ids(frames["close_ids"])["stage"]
    _same_picture(png_array(frames["lo_again"]), frames["lo"], stage)   # same session
    out = render_frame(bundle_dir, frames["t_lo"], tmp_path / "f.png", width=400, height=225,
                       camera="orbit", still=True, quiet=True)           # a new browser
    _same_picture(png_array(out), frames["lo"], stage)


def _break(kind, root):
    if kind == "missing_part":
        (root / "lights/fire.json").unlink()
        return "lights/fire.json", "missing from the bundle"
    if kind == "malformed_json":
        (root / "materials/kinran/btf.json").write_text('{"format": "takigi-btf-web", ')
        return "materials/kinran/btf.json", "not valid JSON"
    if kind == "corrupt_texture":
        p = root / "materials/kikko/L0_diffuse.bin"
        b = bytearray(p.read_bytes())
        b[10] ^= 0xFF
        p.write_bytes(bytes(b))
        return "materials/kikko/L0_diffuse.bin", "CRC-32"
    if kind == "newer_version":
        doc = json.loads((root / "bundle.json").read_text())
        doc["version"] = 99
        (root / "bundle.json").write_text(json.dumps(doc))
        return "bundle.json", "newer than this viewer reads"
    raise AssertionError(kind)


KINDS = ["missing_part", "malformed_json", "corrupt_texture", "newer_version"]


def test_bad_bundles_explained_in_page(bundle_dir, tmp_path):
    import shutil
    servers, expect = [], []
    try:
        for k in KINDS:
            root = tmp_path / k
            shutil.copytree(bundle_dir, root)
            expect.append(_break(k, root))
            servers.append(ViewerServer(root).start())
        steps = [{"goto": f"{s.url}index.html?{viewer_query(160, 90)}", "wait": WAIT_READY} for s in servers]
        out = run_job({"url": servers[0].url + "index.html", "width": 160, "height": 90, "steps": steps}, timeout_s=240)
    finally:
        for s in servers:
            s.close()
    for (part, what), res in zip(expect, out["results"]):
        assert res["wait_error"], part              # the viewer did not pretend to be ready
        assert part in res["page_text"] and what in res["page_text"], res["page_text"]


def test_bad_bundle_explained_by_cli(bundle_copy, tmp_path, capsys):
    part, what = _break("missing_part", bundle_copy)
    rc = main(["render", str(bundle_copy), "--out", str(tmp_path / "f.png"), "--width", "160", "--height", "90", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("takigi: error: ") and part in err and what in err
    assert not (tmp_path / "f.png").exists()
