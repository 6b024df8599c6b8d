"""The fabric mask: default design, and clear errors for a user's bad mask."""

import numpy as np
import pytest
from PIL import Image

from takigi.errors import InputError
from takigi.scene import fabric_mask as fm


def test_default_mask_has_every_slot_and_satin_under_kimono():
    index, colour = fm.default_mask()
    assert index.shape == (960, 1280) and colour.shape == (960, 1280, 3)
    counts = np.bincount(index.ravel(), minlength=4)
    assert np.all(counts > 0)
    u0, v0, w, h, _ = fm.PANELS["under_body"]
    j, i = int((v0 + h / 2) / fm.LAYOUT_M[1] * 960), int((u0 + w / 2) / fm.LAYOUT_M[0] * 1280)
    assert index[j, i] == 3
    # linked hexagons: gold outline (kinran) is a connected lattice crossing the garment panels
    body = index[:, : int(0.6 / fm.LAYOUT_M[0] * 1280)]
    frac = [np.mean(body == k) for k in range(4)]
    assert frac[0] > 0.2 and frac[1] > 0.2 and frac[2] > 0.03 and frac[3] == 0
    # kinran lines link the hexagons inside a kikko band: each kikko cell is enclosed by gold
    from scipy import ndimage
    labels, n = ndimage.label(body == 1)
    assert n > 50
    # the pattern areas carry several colours (their colour is the diffuse colour)
    pat = colour[index == 2]
    assert len(np.unique(pat, axis=0)) >= 3


def test_user_mask_round_trip(tmp_path):
    index, _ = fm.default_mask((640, 480))
    p = tmp_path / "mask.png"
    Image.fromarray(fm.index_to_colors(index)).save(p)
    assert np.array_equal(fm.load_mask(p), index)


def test_wrong_size_is_refused(tmp_path):
    p = tmp_path / "square.png"
    Image.fromarray(np.zeros((512, 512, 3), np.uint8) + np.uint8([255, 200, 0])).save(p)
    with pytest.raises(InputError, match=r"512 x 512.*4:3") as exc:
        fm.load_mask(p)
    assert str(p) in str(exc.value)


def test_unknown_colours_name_the_first_pixel(tmp_path):
    index, _ = fm.default_mask((640, 480))
    rgb = fm.index_to_colors(index)
    rgb[10, 20] = (1, 2, 3)    # an anti-aliased edge, say
    p = tmp_path / "aa.png"
    Image.fromarray(rgb).save(p)
    with pytest.raises(InputError, match=r"column 20, row 10 is \(1, 2, 3\).*kinran = \(255, 200, 0\)"):
        fm.load_mask(p)


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such fabric mask"):
        fm.load_mask(tmp_path / "nope.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(InputError, match="cannot be read as an image"):
        fm.load_mask(bad)


def test_pattern_must_match_mask_size(tmp_path):
    p = tmp_path / "pat.png"
    Image.fromarray(np.zeros((300, 400, 3), np.uint8)).save(p)
    with pytest.raises(InputError, match="same size"):
        fm.load_pattern(p, (480, 640))
