"""The quality metric and the figure-6 plot."""

import numpy as np
import pytest

from takigi.btf import build_pyramid, naive_pyramid
from takigi.btf.quality import (coarse_mask, dense_directions, fibonacci_hemisphere, format_table, median_errors,
                                plausible_texels, pooled_errors, texel_sums)


def test_directions_cover_the_hemisphere():
    d = fibonacci_hemisphere(256, 80.0)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
    assert d[:, 2].min() >= np.cos(np.deg2rad(80.0)) - 1e-12
    L, V = dense_directions(32)
    assert L.shape == V.shape == (32 * 7, 3)


def test_metric_is_zero_for_the_reference_and_positive_for_the_baseline(strips):
    mat = strips(16, 16)
    k2 = build_pyramid(mat, lobes=2)
    num, den = texel_sums(k2, {"same": k2, "naive": naive_pyramid(mat)}, [0, 2], n_lights=32,
                          views_deg=((0, 0), (30, 0)))
    err = pooled_errors(num, den)
    assert err["same"][0] == 0.0
    assert err["naive"][2] > 0.3
    med = median_errors(num, den)
    assert med["same"][0] == 0.0
    table = format_table(err, baseline="naive")
    assert "| 2 |" in table and "same/naive" in table


def test_plausibility_mask_and_coarse_mask(strips):
    mat = strips(8, 8)
    mat.rho_s[3, 5] = 1e6
    v = plausible_texels(mat)
    assert v.sum() == 63 and not v[3, 5]
    keep = coarse_mask(v, [1, 2, 3], [(8, 8), (4, 4), (2, 2), (1, 1)])
    assert keep[1].sum() == 15 and not keep[1][1, 2]
    assert not keep[3][0, 0]


def test_figure6_plot_and_cli(strips, tmp_path):
    pytest.importorskip("matplotlib")
    from takigi.btf.store import write_btf
    from takigi.cli import main
    from takigi.plots.btf import most_bimodal_texel, plot_errors, plot_slope_distribution
    btf = build_pyramid(strips(16, 16), lobes=2)
    y, x = most_bimodal_texel(btf, 2)
    lv = btf.levels[2]
    assert lv.weight[y, x, 1] > 0.3          # two real lobes under it
    out = plot_slope_distribution(btf, 2, None, tmp_path / "fig6.png")
    assert out.stat().st_size > 10_000
    plot_errors({"naive": {1: 1.0, 2: 0.9}, "K=2": {1: 0.1, 2: 0.2}}, tmp_path / "err.png")
    assert (tmp_path / "err.png").stat().st_size > 5_000
    write_btf(btf, tmp_path / "s.btf.zarr")
    assert main(["plot", "btf", str(tmp_path / "s.btf.zarr"), "-o", str(tmp_path / "c.png"), "--level", "2"]) == 0
    assert main(["plot", "btf", str(tmp_path / "s.btf.zarr"), "-o", str(tmp_path / "d.png"), "--level", "9"]) == 2
