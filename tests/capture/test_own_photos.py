"""Bringing one's own photos (issue 22, item 6): import-table, white-board shots among the
images, `view` as a vector, calibrate-response (8 and 16 bit) and merge --response, one set
of white-reference defaults, 16-bit PNG through OpenCV held bit-exact to the numpy reference."""

import json
import zlib

import numpy as np
import pytest

from takigi.capture.calibrate import calibrate_images
from takigi.capture.manifest import DEFAULT_WHITE_REFERENCE, load_manifest
from takigi.capture.merge import merge_capture
from takigi.capture.response import srgb_table
from takigi.capture.store import open_store
from takigi.capture.table import import_table
from takigi.cli import main
from takigi.errors import InputError


def _hand_images(folder, write_png):
    """2 directions x 2 exposures of an 8-bit sample, and one white-board shot per direction."""
    rng = np.random.default_rng(0)
    for d in range(2):
        for k in range(2):
            write_png(folder / f"img/d{d}_x{k}.png", rng.integers(20, 200, (8, 10, 3)))
        write_png(folder / f"img/w{d}.png", np.full((8, 10, 3), 170 + 10 * d))


CSV = """file,exposure_s,theta_deg,phi_deg,light_x,light_y,light_z,white,view_x,view_y,view_z
img/d0_x0.png,0.01,0,0,,,,,0,0,1
img/d0_x1.png,0.1,0,0,,,,no,0,0,1
img/w0.png,0.01,0,0,,,,yes,0,0,1
img/d1_x0.png,0.01,,,0.5,0,0.8660254,false,,,
img/d1_x1.png,0.1,,,0.5,0,0.8660254,0,,,
img/w1.png,0.01,,,0.5,0,0.8660254,1,,,
"""


def test_import_table_builds_the_manifest_a_hand_written_one_gives(tmp_path, write_png):
    _hand_images(tmp_path, write_png)
    (tmp_path / "shots.csv").write_text(CSV)
    assert main(["capture", "import-table", str(tmp_path / "shots.csv"), "--response", "srgb"]) == 0
    m = load_manifest(tmp_path)
    assert len(m.stacks) == 2 and [len(s.frames) for s in m.stacks] == [2, 2]
    assert [s.white.file.name for s in m.stacks] == ["w0.png", "w1.png"]
    np.testing.assert_allclose(m.stacks[1].light_dir, [0.5, 0, 0.8660254], atol=1e-7)
    assert m.white_reference == DEFAULT_WHITE_REFERENCE
    # the same capture written by hand, white references attached to their images
    hand = tmp_path / "hand"
    hand.mkdir()
    images = []
    for d in range(2):
        for k, ex in enumerate([0.01, 0.1]):
            im = {"file": f"../img/d{d}_x{k}.png", "exposure_s": ex,
                  "white": {"file": f"../img/w{d}.png", "exposure_s": 0.01}}
            im.update({"light": {"theta_deg": 0, "phi_deg": 0}, "view_dir": [0, 0, 1]} if d == 0
                      else {"light_dir": [0.5, 0, 0.8660254]})
            images.append(im)
    (hand / "manifest.json").write_text(json.dumps({"format": "takigi.capture", "version": 1, "camera": {
        "bit_depth": 8, "response": "srgb"}, "white_reference": DEFAULT_WHITE_REFERENCE, "images": images}))
    merge_capture(tmp_path, tmp_path / "a.zarr", dtype="float32", quiet=True)
    merge_capture(hand, tmp_path / "b.zarr", dtype="float32", quiet=True)
    a, b = open_store(tmp_path / "a.zarr").read_tile(0, 8, 0, 10), open_store(tmp_path / "b.zarr").read_tile(0, 8, 0, 10)
    np.testing.assert_array_equal(a[0], b[0])
    assert np.all(a[0] > 0)


def test_import_table_json_rows_with_whole_directions(tmp_path, write_png):
    _hand_images(tmp_path, write_png)
    rows = [{"file": f"img/d{d}_x{k}.png", "exposure_s": ex, "light": light, "view": [0, 0.1, 1]}
            for d, light in enumerate([{"theta_deg": 0, "phi_deg": 0}, [0.5, 0, 0.8660254]])
            for k, ex in enumerate([0.01, 0.1])]
    rows += [{"file": f"img/w{d}.png", "exposure_s": 0.02, "light": r["light"], "view": [0, 0.1, 1], "white": True}
             for d, r in enumerate(rows[::2])]
    (tmp_path / "t.json").write_text(json.dumps({"rows": rows}))
    import_table(tmp_path / "t.json", camera={"response": "srgb"})
    m = load_manifest(tmp_path)
    assert len(m.stacks) == 2 and all(s.white.exposure_s == 0.02 for s in m.stacks)
    np.testing.assert_allclose(m.stacks[0].view_dir, np.array([0, 0.1, 1]) / np.sqrt(1.01))


@pytest.mark.parametrize("edit, match", [
    (lambda t: t.replace("img/d0_x1.png,0.1", "img/d0_x1.png,-1"), "row 2 \\(img/d0_x1.png\\), column 'exposure_s'.*> 0"),
    (lambda t: t.replace("img/d0_x1.png,0.1", "img/d0_x1.png,soon"), "row 2 .*column 'exposure_s'.*number"),
    (lambda t: t.replace("img/w0.png,0.01,0,0,,,,yes", "img/w0.png,0.01,0,0,,,,maybe"), "row 3 .*column 'white'"),
    (lambda t: t.replace("img/d1_x0.png", "img/nope.png"), "row 4 .*column 'file'.*missing"),
    (lambda t: t.replace("0.5,0,0.8660254,false", "0.5,0,-0.8,false"), "row 4 .*column 'light_z'.*> 0"),
    (lambda t: t.replace("img/d0_x0.png,0.01,0,0,,,,", "img/d0_x0.png,0.01,0,0,0,0,1,"), "row 1 .*given twice"),
    (lambda t: t.replace("img/d0_x0.png,0.01,0,0", "img/d0_x0.png,0.01,,0"), "row 1 .*'theta_deg' is empty"),
    (lambda t: t.replace("view_z", "veiw_z"), "unknown column 'veiw_z'"),
    (lambda t: t.replace("img/d0_x1.png,0.1", "img/d0_x1.png,0.01"), "row 2 .*duplicate.*row 1"),
    (lambda t: t.replace("img/w1.png,0.01,,,0.5,0,0.8660254,1,,,", "img/w1.png,0.02,0,0,,,,1,0,0,1"),
     "row 6 .*second white reference.*row 3"),
])
def test_import_table_errors_name_the_row_and_column(tmp_path, write_png, capsys, edit, match):
    _hand_images(tmp_path, write_png)
    (tmp_path / "shots.csv").write_text(edit(CSV))
    with pytest.raises(InputError, match=match) as exc:
        import_table(tmp_path / "shots.csv", camera={"response": "srgb"})
    assert "shots.csv" in str(exc.value)
    assert not (tmp_path / "manifest.json").exists()
    assert main(["capture", "import-table", str(tmp_path / "shots.csv")]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_import_never_replaces_a_manifest_takigi_did_not_write(tmp_path, write_png):
    _hand_images(tmp_path, write_png)
    (tmp_path / "shots.csv").write_text(CSV)
    mine = '{"format": "takigi.capture", "version": 1, "images": ["my own, hand-written"]}'
    (tmp_path / "manifest.json").write_text(mine)
    with pytest.raises(InputError, match="not written by a takigi importer"):
        import_table(tmp_path / "shots.csv")
    from takigi.capture.manifest import write_manifest     # the guard every importer shares (ogm, lp, simulate)
    with pytest.raises(InputError, match="not written by a takigi importer"):
        write_manifest(tmp_path, [], {}, {}, extra={"importer": "ogm"})
    assert (tmp_path / "manifest.json").read_text() == mine
    (tmp_path / "manifest.json").unlink()
    import_table(tmp_path / "shots.csv", camera={"response": "srgb"})
    first = json.loads((tmp_path / "manifest.json").read_text())
    assert first["importer"] == "table"
    import_table(tmp_path / "shots.csv", camera={"response": "linear"})       # its own: replaced
    assert json.loads((tmp_path / "manifest.json").read_text())["camera"]["response"] == "linear"


def test_white_flag_must_match_an_image_direction(hand_capture):
    folder, doc = hand_capture
    doc["images"].append({"file": "white/d0.png", "light": {"theta_deg": 45, "phi_deg": 0}, "exposure_s": 0.01,
                          "white": True})
    (folder / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="images\\[4\\].*no image has"):
        load_manifest(folder)
    doc["images"][-1]["white"] = "yes"
    (folder / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="'white' must be true"):
        load_manifest(folder)


def test_view_as_a_vector_or_angles(hand_capture):
    folder, doc = hand_capture
    doc["view"] = [0, 0.2, 1]
    doc["images"][0]["view"] = {"theta_deg": 10, "phi_deg": 90}
    doc["images"][1]["view"] = {"theta_deg": 10, "phi_deg": 90}
    (folder / "manifest.json").write_text(json.dumps(doc))
    m = load_manifest(folder)
    np.testing.assert_allclose(m.stacks[0].view_dir, [0, np.sin(np.radians(10)), np.cos(np.radians(10))], atol=1e-12)
    np.testing.assert_allclose(m.stacks[1].view_dir, np.array([0, 0.2, 1]) / np.sqrt(1.04))
    doc["view"] = [0, 0, -1]
    (folder / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="view direction .* below the sample"):
        load_manifest(folder)


def test_one_set_of_white_reference_defaults(hand_capture):
    from takigi.capture.cli import register
    import argparse
    import inspect
    from takigi.sim.capture import simulate_capture
    folder, doc = hand_capture
    (folder / "manifest.json").write_text(json.dumps(doc))
    assert load_manifest(folder).white_reference == DEFAULT_WHITE_REFERENCE
    sub = argparse.ArgumentParser().add_subparsers()
    register(sub)
    cap = sub.choices["capture"]._subparsers._group_actions[0].choices
    for cmd in ("import-ogm", "import-table"):
        args = cap[cmd].parse_args(["x"])
        assert (args.white_reflectance, args.white_smoothing_px) == (DEFAULT_WHITE_REFERENCE["reflectance"],
                                                                     DEFAULT_WHITE_REFERENCE["smoothing_px"])
    sig = inspect.signature(simulate_capture).parameters
    assert sig["white_reflectance"].default == DEFAULT_WHITE_REFERENCE["reflectance"]
    assert sig["white_smoothing_px"].default == DEFAULT_WHITE_REFERENCE["smoothing_px"]


# --- calibrate-response -------------------------------------------------------------------

def _bracket(folder, bit_depth=8):
    """A bracketed series of one static scene (a ramp of irradiances) through the simulator's
    camera (8-bit: its sRGB-like response, the truth) at the OGM's six exposures."""
    from PIL import Image

    from takigi.capture.protocol import OGM_EXPOSURES_S
    from takigi.sim.camera import Camera
    cam, rng = Camera(), np.random.default_rng(1)
    rate = np.geomspace(2e3, 4e6, 48 * 64).reshape(48, 64)[..., None] * np.array([1.0, 0.8, 0.6])
    files = []
    folder.mkdir(parents=True, exist_ok=True)
    for j, t in enumerate(OGM_EXPOSURES_S):
        files.append(folder / f"b{j}.png")
        Image.fromarray(cam.expose(rate, t, rng)).save(files[-1])
    return files, list(OGM_EXPOSURES_S)


def test_calibrated_curve_matches_the_simulators_srgb_truth(tmp_path):
    files, ex = _bracket(tmp_path / "bracket")
    table = calibrate_images(files, ex)
    codes = np.arange(10, 251)
    rel = np.abs(table[codes] / srgb_table()[codes] - 1)
    # measured: median 0.19 %, max 1.4 % (Debevec-Malik refined by maximum likelihood; docs/capture.md)
    assert np.median(rel) < 0.015 and rel.max() < 0.05
    assert table[255].tolist() == [1.0, 1.0, 1.0] and np.all(np.diff(table, axis=0) >= 0)


def test_merge_with_the_calibrated_file_equals_the_in_merge_recovery(tiny_capture, tmp_path, capsys):
    cap, _ = tiny_capture
    ref = tmp_path / "recover.zarr"
    merge_capture(cap, ref, dtype="float32", quiet=True)
    obs_ref = open_store(ref).read_tile(0, 24, 0, 24)[0]
    # (a) from the capture itself: the same curve, so the same store (the file rounds to 9 digits)
    resp = tmp_path / "resp_capture.json"
    assert main(["capture", "calibrate-response", str(cap), "-o", str(resp)]) == 0
    doc = json.loads(resp.read_text())
    assert doc["format"] == "takigi.response" and len(doc["table"]) == 256 and doc["bit_depth"] == 8
    out = tmp_path / "a.zarr"
    assert main(["capture", "merge", str(cap), str(out), "--response", str(resp), "--dtype", "float32",
                 "--quiet"]) == 0
    o = open_store(out)
    assert o.metadata["camera"]["response"]["file"] == str(resp.resolve())
    np.testing.assert_allclose(o.read_tile(0, 24, 0, 24)[0], obs_ref, rtol=1e-5, atol=1e-7)
    # (b) from a bracket of another scene with the same camera: within the curves' difference
    files, ex = _bracket(tmp_path / "bracket")
    resp_b = tmp_path / "resp_bracket.json"
    assert main(["capture", "calibrate-response", *map(str, files), "--exposures-s", *map(str, ex),
                 "-o", str(resp_b)]) == 0
    out_b = tmp_path / "b.zarr"
    assert main(["capture", "merge", str(cap), str(out_b), "--response", str(resp_b), "--dtype", "float32",
                 "--quiet"]) == 0
    obs_b = open_store(out_b).read_tile(0, 24, 0, 24)[0]
    ok = obs_ref > 1e-3
    rel = np.abs(obs_b[ok] / obs_ref[ok] - 1)
    assert np.median(rel) < 0.01 and np.percentile(rel, 90) < 0.03
    # the output rule: an existing file that is not a takigi response is never replaced
    (tmp_path / "notes.json").write_text("{}")
    assert main(["capture", "calibrate-response", str(cap), "-o", str(tmp_path / "notes.json")]) == 2
    assert (tmp_path / "notes.json").read_text() == "{}"
    assert "not a takigi response file" in capsys.readouterr().err


def test_calibrate_response_16_bit(tmp_path, capsys):
    """A 16-bit bracket through a known non-linear response x = (z / 65535)^2.2 (plus shot
    noise): the curve is solved at knots (response_knots) and matches the truth."""
    from takigi.capture.images import write_png16
    rng = np.random.default_rng(2)
    rate = np.geomspace(0.02, 60.0, 32 * 48).reshape(32, 48)[..., None] * np.array([1.0, 0.7, 0.5])
    ex = [1 / 64, 1 / 16, 1 / 4, 1.0]
    files = []
    for j, t in enumerate(ex):
        x = np.clip(rate * t * (1 + 0.002 * rng.standard_normal(rate.shape)), 0, 1)
        files.append(tmp_path / f"b{j}.png")
        write_png16(files[-1], np.round(x ** (1 / 2.2) * 65535).astype(np.uint16))
    out = tmp_path / "r16.json"
    assert main(["capture", "calibrate-response", *map(str, files), "--exposures-s", *map(str, ex),
                 "--bit-depth", "16", "--full-well-e", "60000", "-o", str(out)]) == 0
    table = np.asarray(json.loads(out.read_text())["table"])
    assert table.shape == (65536, 3)
    codes = np.arange(2000, 65000, 250)
    rel = np.abs(table[codes] / ((codes / 65535.0) ** 2.2)[:, None] - 1)
    assert np.median(rel) < 0.015 and rel.max() < 0.03
    assert main(["capture", "calibrate-response", *map(str, files), "--exposures-s", "1", "2", "-o",
                 str(tmp_path / "x.json")]) == 2
    assert "4 images but 2 exposure times" in capsys.readouterr().err


# --- 16-bit PNG ---------------------------------------------------------------------------

def _filters(path):
    """The set of PNG filter types used by the file's scanlines."""
    data = path.read_bytes()
    pos, idat, h, row = 8, [], 0, 0
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, chans = int.from_bytes(body[:4], "big"), int.from_bytes(body[4:8], "big"), {0: 1, 2: 3, 6: 4}[body[9]]
            row = w * chans * 2 + 1
        elif kind == b"IDAT":
            idat.append(body)
        pos += 12 + n
    raw = zlib.decompress(b"".join(idat))
    return {raw[y * row] for y in range(h)}


def _png16_all_filters(path, rgb):
    """A 16-bit RGB PNG whose scanline y uses filter type y % 5 (PNG spec, section 9.2),
    so None, Sub, Up, Average and Paeth are all exercised."""
    import struct
    a = np.ascontiguousarray(rgb, dtype=">u2")
    h, w = a.shape[:2]
    raw = a.reshape(h, -1).view(np.uint8).astype(np.int32)
    bpp, out = 6, []
    for y in range(h):
        cur = raw[y]
        up = raw[y - 1] if y else np.zeros_like(cur)
        left = np.concatenate([np.zeros(bpp, np.int32), cur[:-bpp]])
        ul = np.concatenate([np.zeros(bpp, np.int32), up[:-bpp]])
        pa, pb, pc = np.abs(up - ul), np.abs(left - ul), np.abs(left + up - 2 * ul)
        paeth = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, ul))
        pred = [0, left, up, (left + up) >> 1, paeth][y % 5]
        out.append(bytes([y % 5]) + ((cur - pred) & 255).astype(np.uint8).tobytes())

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"".join(out))) + chunk(b"IEND", b""))


def test_png16_through_opencv_is_bit_exact_with_the_reference(tmp_path):
    import cv2

    from takigi.capture.images import read_image, write_png16
    from takigi.capture.png_reference import decode_png16
    rng = np.random.default_rng(0)
    rgb = (np.cumsum(rng.integers(0, 400, (37, 53, 3)), axis=1) % 65536).astype(np.uint16)
    rgb[5:9] = rng.integers(0, 65536, (4, 53, 3))
    cv2.imwrite(str(tmp_path / "cv.png"), np.ascontiguousarray(rgb[..., ::-1]))      # libpng's adaptive filters
    cv2.imwrite(str(tmp_path / "grey.png"), rgb[..., 1].copy())
    cv2.imwrite(str(tmp_path / "rgba.png"), np.concatenate([rgb[..., ::-1], rgb[..., :1]], -1))
    write_png16(tmp_path / "own.png", rgb)
    _png16_all_filters(tmp_path / "filters.png", rgb)
    assert _filters(tmp_path / "filters.png") == {0, 1, 2, 3, 4}
    for name in ("cv.png", "own.png", "rgba.png", "filters.png"):
        got = read_image(tmp_path / name)
        assert got.dtype == np.uint16
        np.testing.assert_array_equal(got, decode_png16((tmp_path / name).read_bytes()), err_msg=name)
        np.testing.assert_array_equal(got, rgb, err_msg=name)
    grey = read_image(tmp_path / "grey.png")
    np.testing.assert_array_equal(grey, np.repeat(rgb[..., 1:2], 3, -1))
    np.testing.assert_array_equal(decode_png16((tmp_path / "grey.png").read_bytes()), rgb[..., 1])
    (tmp_path / "cut.png").write_bytes((tmp_path / "cv.png").read_bytes()[:300])
    with pytest.raises(InputError, match="cut.png"):
        read_image(tmp_path / "cut.png")


# --- fuzz: the new readers (tests/fuzz/harness.py; docs/fuzz.md) ----------------------------

@pytest.mark.parametrize("name", ["shots.csv", "shots.json"])
def test_fuzz_image_table(tmp_path, write_png, name):
    from takigi.capture.table import table_images
    from tests.fuzz.harness import fuzz, record
    _hand_images(tmp_path, write_png)
    (tmp_path / "shots.csv").write_text(CSV)
    if name.endswith(".json"):
        import csv as _csv
        rows = [{k: v for k, v in r.items() if v} for r in _csv.DictReader(CSV.splitlines())]
        (tmp_path / name).write_text(json.dumps(rows))
    report = fuzz(f"image table ({name[-4:]})", tmp_path / name, table_images, 200, seed=21)
    record(report)
    assert report.count("traceback") == 0 and report.count("hang") == 0, report.failures()
    assert report.count("clean") > 0


def test_fuzz_response_file(tmp_path, hand_capture):
    from takigi.capture.calibrate import write_response
    from takigi.capture.merge import resolve_response
    from tests.fuzz.harness import fuzz, record
    folder, doc = hand_capture
    write_response(folder / "resp.json", srgb_table(), 8, {"test": "srgb"})
    doc["camera"]["response"] = {"file": "resp.json"}
    (folder / "manifest.json").write_text(json.dumps(doc))
    m = load_manifest(folder)
    report = fuzz("camera response file (JSON)", folder / "resp.json", lambda p: resolve_response(m), 200, seed=22)
    record(report)
    assert report.count("traceback") == 0 and report.count("hang") == 0, report.failures()
    assert report.count("clean") > 0


def test_import_table_with_a_response_file_merges_as_the_named_curve(tmp_path, write_png):
    from takigi.capture.calibrate import write_response
    _hand_images(tmp_path, write_png)
    (tmp_path / "shots.csv").write_text(CSV)
    write_response(tmp_path / "srgb.json", srgb_table(), 8, {"test": "the sRGB curve as a file"})
    assert main(["capture", "import-table", str(tmp_path / "shots.csv"), "--response-file",
                 str(tmp_path / "srgb.json")]) == 0
    m = load_manifest(tmp_path)
    assert m.camera["response"] == {"file": str((tmp_path / "srgb.json").resolve())}
    merge_capture(tmp_path, tmp_path / "file.zarr", dtype="float32", quiet=True)
    doc = json.loads((tmp_path / "manifest.json").read_text())
    doc["camera"]["response"] = "srgb"
    (tmp_path / "manifest.json").write_text(json.dumps(doc))
    merge_capture(tmp_path, tmp_path / "srgb.zarr", dtype="float32", quiet=True)
    a = open_store(tmp_path / "file.zarr").read_tile(0, 8, 0, 10)[0]
    b = open_store(tmp_path / "srgb.zarr").read_tile(0, 8, 0, 10)[0]
    np.testing.assert_allclose(a, b, rtol=1e-6)          # the file keeps 9 significant digits
