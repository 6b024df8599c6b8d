"""Image readers: each format round-trips; RAW goes through the linear super-pixel path."""

import numpy as np
import pytest

from takigi.capture.images import raw_to_rgb, read_image, write_exr, write_png16
from takigi.errors import InputError


def test_png_8_and_16_bit(tmp_path):
    from PIL import Image
    rng = np.random.default_rng(0)
    a8 = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    Image.fromarray(a8).save(tmp_path / "a.png")
    assert np.array_equal(read_image(tmp_path / "a.png"), a8)
    a16 = rng.integers(0, 65536, (5, 7, 3), dtype=np.uint16)
    write_png16(tmp_path / "b.png", a16)
    assert np.array_equal(read_image(tmp_path / "b.png"), a16)


def test_png16_with_filters_from_another_encoder(tmp_path):
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(1)
    a16 = (np.cumsum(rng.integers(0, 300, (6, 9, 3)), axis=1)).astype(np.uint16)  # smooth rows: filters used
    cv2.imwrite(str(tmp_path / "c.png"), a16[..., ::-1])
    assert np.array_equal(read_image(tmp_path / "c.png"), a16)


def test_tiff_jpeg_exr(tmp_path):
    import tifffile
    from PIL import Image
    a16 = np.arange(4 * 5 * 3, dtype=np.uint16).reshape(4, 5, 3) * 1000
    tifffile.imwrite(tmp_path / "a.tif", a16)
    assert np.array_equal(read_image(tmp_path / "a.tif"), a16)
    a8 = np.full((8, 8, 3), 120, np.uint8)
    Image.fromarray(a8).save(tmp_path / "a.jpg", quality=95)
    assert np.abs(read_image(tmp_path / "a.jpg").astype(int) - 120).max() <= 2
    f = np.linspace(0, 40, 4 * 6 * 3, dtype=np.float32).reshape(4, 6, 3)
    write_exr(tmp_path / "a.exr", f)
    assert np.allclose(read_image(tmp_path / "a.exr"), f)


def test_raw_super_pixels_are_linear():
    # RGGB mosaic; colour indices as rawpy's raw_colors (R=0, G=1, B=2, G2=3 for "RGBG")
    mosaic = np.array([[100, 200, 110, 210], [220, 300, 230, 310]], np.uint16)
    colors = np.array([[0, 1, 0, 1], [3, 2, 3, 2]])
    rgb = raw_to_rgb(mosaic, colors, b"RGBG")
    assert rgb.shape == (1, 2, 3)
    assert rgb[0, 0].tolist() == [100, 210, 300] and rgb[0, 1].tolist() == [110, 220, 310]


def test_unsupported_and_missing(tmp_path):
    (tmp_path / "a.bmp").write_bytes(b"BM")
    with pytest.raises(InputError, match="unsupported image type"):
        read_image(tmp_path / "a.bmp")
    with pytest.raises(InputError, match="missing"):
        read_image(tmp_path / "nope.png")
