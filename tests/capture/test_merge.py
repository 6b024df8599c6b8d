"""HDR merge and observation store, end to end on simulated captures."""

import json
import shutil

import numpy as np
import pytest

from takigi.capture import from_arrays, iter_tiles
from takigi.capture.manifest import load_manifest
from takigi.capture.merge import merge_capture, merge_frames, Sensor
from takigi.capture.response import srgb_table
from takigi.capture.store import open_store
from takigi.errors import InputError
from tests.capture.truth import against_truth


def test_merge_recovers_reflectance_with_calibrated_variance(tiny_capture, tmp_path):
    cap, sw = tiny_capture
    store = tmp_path / "obs.zarr"
    merge_capture(cap, store, dtype="float32", quiet=True)
    obs, var, truth, ok = against_truth(store, sw, cap)
    assert ok.mean() > 0.9
    rel = np.abs(obs[ok] / truth[ok] - 1)
    assert np.median(rel) < 0.015
    z = (obs[ok] - truth[ok]) / np.sqrt(var[ok])
    # the noise model's variance is honest: median |z| of a unit Gaussian is 0.674
    assert 0.35 < np.median(np.abs(z)) < 1.2
    o = open_store(store)
    assert o.shape == (18, 24, 24, 3)
    assert np.allclose(np.linalg.norm(o.light_dirs, axis=1), 1)
    assert o.metadata["sample"]["width_px"] == 24
    assert len(o.metadata["response"]) == 256


def test_store_tiles_match_whole_and_chunking(tiny_capture, tmp_path):
    import zarr
    cap, _ = tiny_capture
    store = tmp_path / "obs.zarr"
    merge_capture(cap, store, tile=16, light_chunk=5, quiet=True)
    g = zarr.open_group(str(store), mode="r")
    assert g["obs"].chunks == (5, 16, 16, 3) and g["obs"].dtype == np.float16
    o = open_store(store)
    whole, wv = o.read_tile(0, 24, 0, 24)
    for y0, y1, x0, x1 in iter_tiles(24, 24, 16):
        a, v = o.read_tile(y0, y1, x0, x1)
        assert a.dtype == np.float32 and a.shape == (18, y1 - y0, x1 - x0, 3)
        assert np.array_equal(a, whole[:, y0:y1, x0:x1])
    arr = from_arrays(whole, o.light_dirs, variance=wv)
    assert np.array_equal(arr.read_tile(3, 9, 2, 20)[0], whole[:, 3:9, 2:20])


def test_interrupted_merge_resumes_and_partial_is_never_complete(tiny_capture, tmp_path, monkeypatch):
    import takigi.capture.merge as mg
    from takigi.capture.store import StoreWriter
    cap, _ = tiny_capture
    store = tmp_path / "obs.zarr"
    real = StoreWriter.write_batch
    calls = {"n": 0}

    def boom(self, b, o, v):
        if calls["n"] == 2:
            raise KeyboardInterrupt
        calls["n"] += 1
        real(self, b, o, v)

    monkeypatch.setattr(StoreWriter, "write_batch", boom)
    with pytest.raises(KeyboardInterrupt):
        merge_capture(cap, store, light_chunk=4, quiet=True)
    assert not store.exists() and (tmp_path / "obs.zarr.partial").exists()
    with pytest.raises(InputError, match="unfinished merge"):
        open_store(store)
    monkeypatch.setattr(StoreWriter, "write_batch", real)
    written = []
    monkeypatch.setattr(StoreWriter, "write_batch", lambda self, b, o, v: (written.append(b), real(self, b, o, v)))
    merge_capture(cap, store, light_chunk=4, quiet=True)
    assert written == [2, 3, 4]                  # batches 0 and 1 were kept
    ref = tmp_path / "ref.zarr"
    monkeypatch.setattr(StoreWriter, "write_batch", real)
    merge_capture(cap, ref, light_chunk=4, quiet=True)
    a, _ = open_store(store).read_tile(0, 24, 0, 24)
    b, _ = open_store(ref).read_tile(0, 24, 0, 24)
    assert np.array_equal(a, b)
    assert not (tmp_path / "obs.zarr.partial").exists()


def test_known_srgb_response_and_linear_raw_like(tmp_path):
    from takigi.capture.protocol import ogm_protocol
    from takigi.sim import simulate_swatch
    from takigi.sim.camera import Camera
    from takigi.sim.capture import simulate_capture
    sw = simulate_swatch("shusu", 16, seed=1)
    pr = ogm_protocol(30, 90)
    for name, cam, resp in [("srgb", Camera(), "srgb"), ("raw14", Camera(bit_depth=14, black_level=512), "linear")]:
        cap = simulate_capture(tmp_path / name, swatch=sw, protocol=pr, camera=cam, response=resp, quiet=True)
        merge_capture(cap, tmp_path / f"{name}.zarr", dtype="float32", quiet=True)
        obs, var, truth, ok = against_truth(tmp_path / f"{name}.zarr", sw, cap)
        assert np.median(np.abs(obs[ok] / truth[ok] - 1)) < 0.012, name
    m = json.loads((tmp_path / "raw14" / "manifest.json").read_text())
    assert m["camera"]["bit_depth"] == 14 and m["camera"]["black_level"] == 512


def test_merge_frames_drops_saturated_and_marks_missing():
    s = Sensor(table=srgb_table(), black=0, white=255, full_well=20000, read_noise=5, saturation=0.98,
               near_black=2)
    z_short = np.array([[[255, 100, 1]]], np.uint8)
    z_long = np.array([[[255, 255, 40]]], np.uint8)
    e, var, used, all_sat = merge_frames([z_short, z_long], [0.01, 0.1], s)
    assert np.isinf(var[0, 0, 0]) and np.isfinite(var[0, 0, 1:]).all()
    assert used[0, 0].tolist() == [0, 1, 1]      # saturated long exposure and black short one dropped
    expect_g = srgb_table()[100, 1] * 20000 / 0.01
    assert e[0, 0, 1] == pytest.approx(expect_g, rel=1e-5)
    assert not all_sat


def test_exr_float_capture_is_linear_and_exact(tmp_path):
    from takigi.capture.images import write_exr
    from takigi.capture.manifest import write_manifest
    rng = np.random.default_rng(0)
    r_true = rng.uniform(0.05, 0.4, (6, 5, 3)).astype(np.float32)
    images = []
    for d, (t, p) in enumerate([(0, 0), (60, 45)]):
        cos = np.cos(np.radians(t))
        white = np.full((6, 5, 3), 0.5 * cos, np.float32)          # white board: radiance ~ cos(theta)
        write_exr(tmp_path / f"w{d}.exr", white)
        for k, ex in enumerate([0.5, 1.0]):
            write_exr(tmp_path / f"i{d}_{k}.exr", (r_true * cos * 0.5 * ex).astype(np.float32))  # R = rho cos
            images.append({"file": f"i{d}_{k}.exr", "light": {"theta_deg": t, "phi_deg": p}, "exposure_s": ex,
                           "white": {"file": f"w{d}.exr", "exposure_s": 1.0}})
    write_manifest(tmp_path, images, {"bit_depth": 32, "response": "linear", "white_level": 1.0}, {},
                   white_reference={"reflectance": 1.0, "smoothing_px": 0})    # a perfect board, exact
    merge_capture(tmp_path, tmp_path / "o.zarr", dtype="float32", quiet=True)
    obs, var = open_store(tmp_path / "o.zarr").read_tile(0, 6, 0, 5)
    assert np.allclose(obs[0], r_true, rtol=1e-5)
    assert np.allclose(obs[1], r_true * np.cos(np.radians(60)), rtol=1e-5)   # R = rho cos(theta_i)


def test_simulate_resumes_after_interruption(tmp_path, monkeypatch):
    import takigi.sim.capture as sc
    from takigi.capture.protocol import ogm_protocol
    from takigi.sim import simulate_swatch
    sw = simulate_swatch("shusu", 8, seed=0)
    pr = ogm_protocol(45, 120)
    real = sc._write_png
    n = {"k": 0}

    def flaky(path, codes, level=1):
        n["k"] += 1
        if n["k"] == 20:
            raise KeyboardInterrupt
        real(path, codes, level)

    monkeypatch.setattr(sc, "_write_png", flaky)
    with pytest.raises(KeyboardInterrupt):
        sc.simulate_capture(tmp_path / "c", swatch=sw, protocol=pr, quiet=True)
    assert not (tmp_path / "c").exists() and (tmp_path / "c.partial").exists()
    monkeypatch.setattr(sc, "_write_png", real)
    out = sc.simulate_capture(tmp_path / "c", swatch=sw, protocol=pr, quiet=True)
    ref = sc.simulate_capture(tmp_path / "ref", swatch=sw, protocol=pr, quiet=True)
    for f in sorted((ref / "images").iterdir()):
        assert (out / "images" / f.name).read_bytes() == f.read_bytes(), f.name
    assert len(load_manifest(out).stacks) == len(pr)


def test_ogm_import_with_white_and_dark_frames(tmp_path):
    from takigi.capture.images import write_png16
    from takigi.capture.ogm import import_ogm
    (tmp_path / "images").mkdir()
    (tmp_path / "white").mkdir()
    (tmp_path / "dark").mkdir()
    exps = [0.01, 0.1]
    rng = np.random.default_rng(0)
    rho = rng.uniform(0.1, 0.5, (4, 6, 3))
    dark = np.full((4, 6, 3), 300, np.uint16)
    for k in range(2):
        write_png16(tmp_path / "dark" / f"x{k}.png", dark)
    for t, p in [(0, 0), (30, 0), (30, 90)]:
        cos = np.cos(np.radians(t))
        wsig = 0.99 * cos * 3e6 * exps[1]               # white board at exposure index 1 (codes)
        write_png16(tmp_path / "white" / f"t{t:02d}_p{p:03d}_x1.png", np.round(300 + np.full((4, 6, 3), wsig / 50)).astype(np.uint16))
        for k, ex in enumerate(exps):
            sig = rho * cos * 3e6 * ex / 50
            write_png16(tmp_path / "images" / f"t{t:02d}_p{p:03d}_x{k}.png", np.round(300 + sig).astype(np.uint16))
    import_ogm(tmp_path, exposures_s=exps, camera={"bit_depth": 16, "response": "linear", "full_well_e": 65535 * 50},
               white_reference={"reflectance": 0.99})
    m = load_manifest(tmp_path)
    assert len(m.stacks) == 3 and all(s.white is not None and s.frames[0].dark is not None for s in m.stacks)
    merge_capture(tmp_path, tmp_path / "o.zarr", dtype="float32", quiet=True)
    obs, var = open_store(tmp_path / "o.zarr").read_tile(0, 4, 0, 6)
    cos = np.cos(np.radians([0, 30, 30]))[:, None, None, None]
    assert np.allclose(obs, rho[None] * cos, rtol=3e-3)          # dark frames subtracted


def test_merge_kernel_serial_and_parallel_agree_bit_for_bit(monkeypatch):
    """Small images merge on one thread (merge.SERIAL_MERGE_PIXELS), large ones in a
    parallel loop: the same bits either way, the exposures' chi^2 included."""
    import takigi.capture.merge as merge
    rng = np.random.default_rng(3)
    s = Sensor(table=srgb_table(), black=0, white=255, full_well=20000, read_noise=5, saturation=0.98,
               near_black=2, rel_var=1e-4)
    codes = [rng.integers(0, 256, (130, 131, 3)).astype(np.uint8) for _ in range(4)]
    z = np.stack([c.reshape(-1, 3) for c in codes])
    assert z.shape[1] >= merge.SERIAL_MERGE_PIXELS
    lin, qv = merge._tables(s)
    ex = [0.001, 0.01, 0.1, 1.0]

    def run(threshold):
        monkeypatch.setattr(merge, "SERIAL_MERGE_PIXELS", threshold)
        out = [np.empty((z.shape[1], 3), np.float32), np.empty((z.shape[1], 3), np.float32),
               np.empty((z.shape[1], 3), np.int8), np.zeros((z.shape[1], 3))]
        n = merge._merge_kernel(z, np.asarray(ex), lin, qv, 0.98 * 255.0, 0.0, 2.0, 20000.0, 25.0, 0.98,
                                np.zeros((1, 1, 3), np.float32), False, *out[:3], 1e-4, out[3])
        return n, out, merge.merge_frames(codes, ex, s)

    (n_par, out_par, m_par), (n_ser, out_ser, m_ser) = run(z.shape[1]), run(z.shape[1] + 1)
    assert n_par == n_ser
    for a, b in zip(out_par + list(m_par[:3]), out_ser + list(m_ser[:3])):
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("linear", [False, True])
def test_merge_kernel_matches_reference(linear):
    from takigi.capture.merge import merge_frames_reference
    rng = np.random.default_rng(0)
    if linear:
        s = Sensor(table=None, black=64, white=4095, full_well=20000, read_noise=5, saturation=0.98, near_black=8)
        codes = [rng.integers(0, 4096, (7, 9, 3)).astype(np.uint16) for _ in range(4)]
        darks = [rng.integers(60, 70, (7, 9, 3)).astype(np.uint16) for _ in range(4)]
    else:
        s = Sensor(table=srgb_table(), black=0, white=255, full_well=20000, read_noise=5, saturation=0.98,
                   near_black=2)
        codes = [rng.integers(0, 256, (7, 9, 3)).astype(np.uint8) for _ in range(4)]
        codes[0][0, 0] = 255
        codes[1][0, 0] = 255
        codes[2][0, 0] = 255
        codes[3][0, 0] = 255                      # one pixel saturated everywhere
        codes[0][1, 1] = codes[1][1, 1] = codes[2][1, 1] = 1
        codes[3][1, 1] = 2                        # one pixel black everywhere
        darks = None
    ex = [0.001, 0.01, 0.1, 1.0]
    a = merge_frames(codes, ex, s, darks, method="kernel")
    b = merge_frames_reference(codes, ex, s, darks)
    assert np.allclose(a[0], b[0], rtol=1e-4, equal_nan=True)
    assert np.allclose(a[1], b[1], rtol=1e-4)
    assert np.array_equal(a[2], b[2]) and a[3] == b[3]
