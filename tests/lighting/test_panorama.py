import numpy as np
import pytest

from takigi.errors import InputError
from takigi.lighting.panorama import (direction_to_pixel, downsample, pixel_directions, read_panorama,
                                      row_solid_angles, write_exr, write_rgbe)

from lighting_data import EXR, PANORAMAS, hdri


@pytest.mark.parametrize("name", PANORAMAS)
def test_rgbe_matches_opencv(name):
    cv2 = pytest.importorskip("cv2")
    p = hdri(name)
    pano = read_panorama(p)
    ref = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)[..., ::-1]
    assert pano.rgb.shape == (512, 1024, 3)
    np.testing.assert_array_equal(pano.rgb, ref)


@pytest.mark.parametrize("name", ["sunset", "night", "forest", "sunrise"])
def test_dwab_exr_reads(name):
    p = EXR / f"{name}.exr"
    if not p.exists():
        pytest.skip("shared data missing")
    pano = read_panorama(p)
    assert pano.rgb.shape == (512, 1024, 3) and pano.rgb.min() >= 0
    assert 1000 < pano.rgb.max() < 40000        # README peaks: 1437 .. 34560


def test_dwab_sunset_agrees_with_hdr_source():
    # blender's sunset.exr is venice_sunset (lossy DWAB): the power must agree closely
    p = EXR / "sunset.exr"
    if not p.exists():
        pytest.skip("shared data missing")
    a = read_panorama(p).power().sum(axis=(0, 1))
    b = read_panorama(hdri("venice_sunset")).power().sum(axis=(0, 1))
    np.testing.assert_allclose(a, b, rtol=0.03)


def test_solid_angles_and_directions():
    sa = row_solid_angles(64, 128)
    assert abs(sa.sum() * 128 - 4 * np.pi) < 1e-9
    d = pixel_directions(64, 128)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    # centre column looks along +X, u = 0.25 along -Z, u = 0.75 along +Z, top row up
    assert d[32, 64, 0] > 0.99 and d[32, 32, 2] < -0.99 and d[32, 96, 2] > 0.99 and d[0, 0, 1] > 0.99
    # rotation and its inverse mapping agree
    dr = pixel_directions(64, 128, rotate_deg=30.0)
    row, col = direction_to_pixel(dr, 64, 128, rotate_deg=30.0)
    np.testing.assert_allclose(row, np.arange(64)[:, None] + 0.5 + 0 * col, atol=1e-6)
    np.testing.assert_allclose(col % 128, (np.arange(128)[None, :] + 0.5 + 0 * row) % 128, atol=1e-6)


def test_downsample_keeps_power():
    rng = np.random.default_rng(0)
    rgb = rng.gamma(0.5, 2.0, size=(64, 128, 3)).astype(np.float32)
    p0 = (rgb * row_solid_angles(64, 128)[:, None, None]).sum()
    small = downsample(rgb, 4)
    p1 = (small * row_solid_angles(16, 32)[:, None, None]).sum()
    assert abs(p1 / p0 - 1) < 1e-5


def test_rgbe_and_exr_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    rgb = rng.gamma(0.3, 5.0, size=(32, 64, 3)).astype(np.float32)
    write_rgbe(tmp_path / "a.hdr", rgb)
    back = read_panorama(tmp_path / "a.hdr").rgb
    assert np.max(np.abs(back - rgb) / np.maximum(rgb.max(axis=2, keepdims=True), 1e-6)) < 1 / 128
    write_exr(tmp_path / "a.exr", rgb)
    np.testing.assert_allclose(read_panorama(tmp_path / "a.exr").rgb, rgb, rtol=1e-6)


def test_exposure_and_rotation_are_applied(tmp_path):
    rgb = np.ones((16, 32, 3), np.float32)
    write_exr(tmp_path / "u.exr", rgb)
    p = read_panorama(tmp_path / "u.exr", exposure=4.0, rotate_deg=90.0)
    assert np.allclose(p.rgb, 4.0) and p.rotate_deg == 90.0
    d = p.directions()
    assert d[8, 16, 2] < -0.99      # the +X centre turned by 90 degrees about +Y -> -Z


# ---------------------------------------------------------------- bad input

def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_panorama(tmp_path / "nope.hdr")


def test_unknown_suffix(tmp_path):
    (tmp_path / "x.png").write_bytes(b"\x89PNG")
    with pytest.raises(InputError, match="unknown panorama type"):
        read_panorama(tmp_path / "x.png")


def test_not_an_hdr(tmp_path):
    (tmp_path / "x.hdr").write_bytes(b"hello world\n")
    with pytest.raises(InputError, match="not a Radiance"):
        read_panorama(tmp_path / "x.hdr")


def test_truncated_hdr(tmp_path):
    data = hdri("forest_slope").read_bytes()
    (tmp_path / "t.hdr").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated") as e:
        read_panorama(tmp_path / "t.hdr")
    assert "t.hdr" in str(e.value)


def test_truncated_header(tmp_path):
    (tmp_path / "t.hdr").write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n")
    with pytest.raises(InputError, match="truncated header"):
        read_panorama(tmp_path / "t.hdr")


def test_truncated_and_garbage_exr(tmp_path):
    write_exr(tmp_path / "a.exr", np.ones((16, 32, 3), np.float32))
    data = (tmp_path / "a.exr").read_bytes()
    (tmp_path / "t.exr").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="OpenEXR"):
        read_panorama(tmp_path / "t.exr")
    (tmp_path / "g.exr").write_bytes(b"not an exr at all")
    with pytest.raises(InputError, match="OpenEXR"):
        read_panorama(tmp_path / "g.exr")


def test_not_2_to_1(tmp_path):
    write_rgbe(tmp_path / "sq.hdr", np.ones((32, 32, 3), np.float32))
    with pytest.raises(InputError, match="not 2:1"):
        read_panorama(tmp_path / "sq.hdr")


def test_nan_pixels(tmp_path):
    rgb = np.ones((16, 32, 3), np.float32)
    rgb[3, 5, 1] = np.nan
    write_exr(tmp_path / "n.exr", rgb)
    with pytest.raises(InputError, match="NaN or infinite.*row 3, column 5"):
        read_panorama(tmp_path / "n.exr")


def test_negative_pixels(tmp_path):
    rgb = np.ones((16, 32, 3), np.float32)
    rgb[2, 7, 0] = -0.5
    write_exr(tmp_path / "neg.exr", rgb)
    with pytest.raises(InputError, match="negative.*--clamp-negative"):
        read_panorama(tmp_path / "neg.exr")
    p = read_panorama(tmp_path / "neg.exr", allow_negative=True)
    assert p.rgb.min() == 0.0


def test_bad_exposure(tmp_path):
    write_exr(tmp_path / "a.exr", np.ones((16, 32, 3), np.float32))
    with pytest.raises(InputError, match="exposure"):
        read_panorama(tmp_path / "a.exr", exposure=-1.0)
