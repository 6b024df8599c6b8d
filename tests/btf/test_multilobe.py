"""Multi-lobe level 0 (Material.extra_lobes): level 0 is takigi.relight when a texel's lobes
fit in K slots, is the pyramid's own EM reduction of the texel's lobes when they do not,
round-trips to a Material, and survives build -> store -> web export -> material set."""

import numpy as np
import pytest

import takigi
from takigi.btf import build_pyramid, evaluate_level, naive_pyramid
from takigi.btf import lobes as lb
from takigi.btf.pyramid import clamp_lobe_mass, level0_from_material, material_from_level0, slope_form
from takigi.btf.quality import dense_directions, plausible_texels
from takigi.btf.reduce import reduce_mixture_reference
from takigi.errors import InputError
from takigi.models import get_model

L, V = dense_directions(12, ((0, 0), (40, 120)))
VIEWS = [(0.0, 0.0, 1.0), tuple(V[-1])]


def _relight(mat, view):
    """takigi.relight as (H, W, n, 3), float64 -- evaluate_level's layout."""
    return np.moveaxis(takigi.relight(mat, L[:12], view).astype(np.float64), 0, 2)


@pytest.mark.parametrize("name", ["paper", "beckmann"])
@pytest.mark.parametrize("slots,K", [(1, 2), (2, 3), (1, 4)])
def test_level0_equals_relight_when_lobes_fit(multi_mat, name, slots, K):
    mat = multi_mat(8, 8, model=name, slots=slots, fill=0.6, empty_primary=0.15)
    btf = build_pyramid(mat, lobes=K, levels=2)
    lv = btf.levels[0]
    assert (lv.weight > 0).sum(-1).max() == slots + 1
    for v in VIEWS:
        np.testing.assert_allclose(evaluate_level(btf, 0, L[:12], v), _relight(mat, v), rtol=2e-6, atol=1e-7)
    # slot 0 holds the primary lobe wherever its extra lobes fit beside it
    has = lb.luminance(mat.rho_s) > 0
    np.testing.assert_array_equal(lv.weight[..., 0] > 0, has)
    np.testing.assert_allclose(lv.rho_s[..., 0, :][has], mat.rho_s[has])


def test_primary_empty_and_k_extra_lobes_are_placed_exactly(multi_mat):
    """An empty primary and K = 2 filled extras: the extras take slots 0 and 1, still exact."""
    mat = multi_mat(6, 6, slots=2, fill=1.0, empty_primary=1.0)
    btf = build_pyramid(mat, lobes=2, levels=1)
    assert np.all((btf.levels[0].weight > 0).sum(-1) == 2)
    for v in VIEWS:
        np.testing.assert_allclose(evaluate_level(btf, 0, L[:12], v), _relight(mat, v), rtol=2e-6, atol=1e-7)
    back = material_from_level0(btf)
    assert back.extra_lobes.slots == 2 and np.all(back.rho_s == 0)
    np.testing.assert_allclose(_relight(back, VIEWS[1]), _relight(mat, VIEWS[1]), rtol=2e-5, atol=1e-6)


def test_weights_are_mass_shares(multi_mat):
    mat = multi_mat(8, 8, slots=2, fill=0.5)
    model = get_model(mat.model)
    lv = level0_from_material(mat, 3)
    mean, cov, mass = slope_form(model, lv)
    lum = lb.luminance(mass)
    np.testing.assert_allclose(lv.weight, lum / lum.sum(-1, keepdims=True), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(lv.weight.sum(-1), 1.0, rtol=1e-6)
    assert np.all(lv.weight[mat.lobe_count() == 1][..., 0] == 1)


@pytest.mark.parametrize("K,weighting,slots", [(1, "mass", 1), (2, "peak", 2), (2, "mass", 2)])
def test_texels_with_more_lobes_than_k_are_reduced_by_the_pyramids_em(multi_mat, K, weighting, slots):
    mat = multi_mat(6, 6, slots=slots, fill=0.7)
    model = get_model(mat.model)
    lv = level0_from_material(mat, K, iterations=20, weighting=weighting)
    lobes = mat.lobes()
    count = mat.lobe_count()
    over = count > K
    assert over.any() and (~over).any()
    mean, cov, mass = slope_form(model, lv)
    for y, x in zip(*np.nonzero(over)):
        ms, cs, ws, masses = [], [], [], []
        for rs, n, psi, sx, sy in lobes:
            if lb.luminance(rs[y, x]) <= 0:
                continue
            m, c, a = lb.to_slope(model, n[y, x], psi[y, x], sx[y, x], sy[y, x], rs[y, x])
            w = lb.luminance(a)
            ms.append(m), cs.append(c), masses.append(a)
            ws.append(w / np.sqrt(np.linalg.det(c)) if weighting == "peak" else w)
        rw, rm, rc, rms = reduce_mixture_reference(ws, ms, cs, masses, K)
        got = lv.weight[y, x] > 0
        np.testing.assert_array_equal(got, rw > 0)
        np.testing.assert_allclose(mean[y, x][got], rm[got], rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(mass[y, x][got], rms[got], rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(cov[y, x][got][:, [0, 2]], rc[got][:, [0, 1], [0, 1]], rtol=1e-3, atol=1e-7)
        # mass is conserved
        np.testing.assert_allclose(mass[y, x].sum(0), np.sum(masses, 0), rtol=1e-4)
    # texels that fit are untouched
    np.testing.assert_allclose(evaluate_level(build_pyramid(mat, lobes=K, levels=1, weighting=weighting), 0,
                                              L[:12], VIEWS[1])[~over], _relight(mat, VIEWS[1])[~over],
                               rtol=2e-6, atol=1e-7)


def test_material_from_level0_round_trips_the_lobes(multi_mat, random_mat):
    mat = multi_mat(8, 8, slots=2, fill=0.5, empty_primary=0.1)
    btf = build_pyramid(mat, lobes=3, levels=1)
    back = material_from_level0(btf)
    assert back.extra_lobes.slots == 2
    np.testing.assert_array_equal(back.lobe_count(), mat.lobe_count())
    for v in VIEWS:
        np.testing.assert_allclose(_relight(back, v), _relight(mat, v), rtol=2e-5, atol=1e-6)
    single = random_mat(6, 6)
    assert material_from_level0(build_pyramid(single, lobes=2, levels=1)).extra_lobes is None


def test_coarse_levels_conserve_the_mass_of_every_level0_lobe(multi_mat):
    mat = multi_mat(8, 8, slots=1, fill=0.6)
    model = get_model(mat.model)
    btf = build_pyramid(mat, lobes=2)
    _, _, m0 = slope_form(model, btf.levels[0])
    total = m0.sum(axis=(0, 1, 2))
    from takigi.btf.quality import relative_errors
    for lv in btf.levels[1:]:
        _, _, m = slope_form(model, lv)
        np.testing.assert_allclose(m.sum(axis=(0, 1, 2)) * (64 / lv.shape[0] / lv.shape[1]), total, rtol=1e-4)
    # the baseline keeps both slots too: its level 0 is the material
    naive = naive_pyramid(mat)
    assert naive.lobes == 2
    np.testing.assert_allclose(evaluate_level(naive, 0, L[:12], VIEWS[1]), _relight(mat, VIEWS[1]),
                               rtol=2e-6, atol=1e-7)
    err = relative_errors(btf, {"K=2": btf, "naive": naive}, [0, 1, 2], n_lights=24)
    assert err["K=2"][0] < 1e-6 and err["naive"][0] < 1e-6
    assert err["K=2"][2] < err["naive"][2]


def test_clamp_and_plausibility_see_extra_lobes(multi_mat):
    mat = multi_mat(4, 4, slots=1, fill=1.0)
    mat.extra_lobes.rho_s[0, 1, 1] = 50.0
    assert not plausible_texels(mat)[1, 1] and plausible_texels(mat).sum() == 15
    out, n = clamp_lobe_mass(mat, 2.0)
    assert n == 1 and out.extra_lobes is not None
    assert lb.luminance(out.extra_lobes.rho_s[0, 1, 1]) == pytest.approx(2.0, rel=1e-5)
    np.testing.assert_array_equal(out.rho_s, mat.rho_s)
    btf = build_pyramid(mat, lobes=2, max_mass=2.0, levels=1)
    assert btf.source["clamped_texels"] == 1 and btf.levels[0].rho_s.max() <= 2.0 / 0.7152 + 1e-5


@pytest.mark.parametrize("field,value,match", [
    ("rho_s", np.nan, "material.extra_lobes.rho_s"),
    ("normal", -1.0, "material.extra_lobes.normal"),
    ("sigma_y", 0.0, "material.extra_lobes.sigma_y"),
])
def test_bad_extra_lobes_name_the_field(multi_mat, field, value, match):
    mat = multi_mat(4, 4, slots=1)
    a = getattr(mat.extra_lobes, field)
    if field == "normal":
        a[0, 2, 2] = (0.0, 0.0, value)
    else:
        a[0, 2, 2] = value
    with pytest.raises(InputError, match=match):
        build_pyramid(mat, lobes=2)


def test_bad_extra_lobe_shapes_and_too_many_slots(multi_mat):
    from takigi.material import ExtraLobes
    mat = multi_mat(4, 4, slots=1)
    mat.extra_lobes.sigma_x = mat.extra_lobes.sigma_x[:, :2]
    with pytest.raises(InputError, match="material.extra_lobes.sigma_x"):
        build_pyramid(mat, lobes=2)
    mat.extra_lobes = ExtraLobes.empty(4, (4, 4))
    with pytest.raises(InputError, match="at most 4 lobes"):
        build_pyramid(mat, lobes=2)


def test_cli_build_export_web_and_material_set_keep_the_lobes(multi_mat, tmp_path, capsys):
    from takigi.btf.materialset import build_material_set, read_material_set
    from takigi.btf.store import read_btf
    from takigi.btf.web import read_web
    from takigi.cli import main
    from takigi.material_io import write_material_files
    mat = multi_mat(8, 8, slots=1, fill=0.6)
    write_material_files(tmp_path / "mat", mat)
    assert main(["btf", "build", str(tmp_path / "mat"), "-o", str(tmp_path / "b.zarr"), "--lobes", "2",
                 "--web", str(tmp_path / "web")]) == 0
    assert main(["btf", "export-web", str(tmp_path / "b.zarr"), "-o", str(tmp_path / "web2")]) == 0
    stored = read_btf(tmp_path / "b.zarr")
    ref = _relight(mat, VIEWS[1])
    np.testing.assert_allclose(evaluate_level(stored, 0, L[:12], VIEWS[1]), ref, rtol=1e-5, atol=1e-6)
    for d in ("web", "web2"):
        web = read_web(tmp_path / d)            # float16: about 1e-3 relative
        assert (web.levels[0].weight > 0).sum(-1).max() == 2
        got = evaluate_level(web, 0, L[:12], VIEWS[1])
        assert np.max(np.abs(got - ref)) / np.max(np.abs(ref)) < 5e-3
    path = build_material_set({"kinran": (mat, 20.0, 8.0)}, tmp_path / "set", lobes=2)
    entry = read_material_set(path)[0]
    web = read_web(path.parent / entry.btf)
    assert (web.levels[0].weight > 0).sum(-1).max() == 2


def test_figure6_draws_every_level0_lobe_of_a_multi_lobe_material(multi_mat, tmp_path):
    """plots.btf's figure 6 takes every filled level-0 slot, and its LEAN / naive comparisons
    rebuild from all lobes (Material.select), not slot 0 alone."""
    from takigi.plots.btf import plot_slope_distribution
    mat = multi_mat(8, 8, slots=2, fill=0.6)
    btf = build_pyramid(mat, lobes=2)
    out = plot_slope_distribution(btf, 2, (0, 0), tmp_path / "fig6.png")
    assert out.stat().st_size > 10_000
    sub = material_from_level0(btf).select(np.ix_(range(4), range(4)))
    assert sub.extra_lobes is not None and sub.lobe_count().max() >= 2


def test_quality_truth_holds_every_fitted_lobe(multi_mat):
    """truth_btf: level 0 = the material (relight) even where a K = 2 level 0 merged 3 lobes."""
    from takigi.btf.quality import relative_errors, truth_btf
    mat = multi_mat(8, 8, slots=2, fill=0.6)
    truth = truth_btf(mat)
    assert truth.lobes == 3 and len(truth.levels) == 1
    np.testing.assert_allclose(evaluate_level(truth, 0, L[:12], VIEWS[1]), _relight(mat, VIEWS[1]), rtol=2e-6, atol=1e-7)
    k2, k3 = build_pyramid(mat, lobes=2), build_pyramid(mat, lobes=3)
    err = relative_errors(truth, {"K=2": k2, "K=3": k3}, [0, 1, 2], n_lights=24)
    assert err["K=3"][0] < 1e-6 < err["K=2"][0]      # K = 2 merged the 3-lobe texels at level 0
    assert all(err[m][lv] > 0 for m in err for lv in (1, 2))


def test_empty_extra_slots_give_the_single_lobe_level0(random_mat):
    """The general placement with all extra slots empty equals the single-lobe fast path."""
    from takigi.material import ExtraLobes
    mat = random_mat(8, 8)
    mat.rho_s[2, 3] = 0.0
    a = level0_from_material(mat, 2)
    mat.extra_lobes = ExtraLobes.empty(2, mat.shape)
    b = level0_from_material(mat, 2)
    for k in a.ARRAYS:
        np.testing.assert_allclose(getattr(b, k), getattr(a, k), rtol=1e-6, atol=1e-7, err_msg=k)


@pytest.mark.parametrize("name", ["paper", "beckmann"])
def test_slope_mass_is_to_slopes_mass(name):
    """|det J| = 1 / N_z^3 for any psi (lobes.slope_mass), as to_slope computes it."""
    rng = np.random.default_rng(3)
    n = rng.normal(size=(500, 3)) * [0.5, 0.5, 1.0]
    n[:, 2] = np.abs(n[:, 2]) + 0.3
    psi, sx, sy = rng.uniform(0, np.pi, 500), rng.uniform(0.03, 0.4, 500), rng.uniform(0.03, 0.4, 500)
    rs = rng.uniform(0, 1, (500, 3))
    model = get_model(name)
    _, _, mass = lb.to_slope(model, n, psi, sx, sy, rs)
    np.testing.assert_allclose(lb.slope_mass(model, n, sx, sy, rs), mass, rtol=1e-12)


def test_build_reports_the_texels_it_merged_at_level0(multi_mat, tmp_path, capsys):
    from takigi.cli import main
    from takigi.material_io import write_material_files
    mat = multi_mat(8, 8, slots=2, fill=0.6)
    n3 = int((mat.lobe_count() == 3).sum())
    btf = build_pyramid(mat, lobes=2, levels=1)
    assert btf.source["level0_max_lobes"] == 3 and btf.source["level0_merged_texels"] == n3 > 0
    assert build_pyramid(mat, lobes=3, levels=1).source["level0_merged_texels"] == 0
    write_material_files(tmp_path / "m", mat)
    assert main(["btf", "build", str(tmp_path / "m"), "-o", str(tmp_path / "b.zarr"), "--lobes", "2"]) == 0
    assert f"{n3} level-0 texels hold up to 3 lobes, more than K = 2" in capsys.readouterr().out
    # the default K is the material's most lobes per texel: nothing merged at level 0
    assert main(["btf", "build", str(tmp_path / "m"), "-o", str(tmp_path / "c.zarr")]) == 0
    out = capsys.readouterr().out
    assert "K = 3" in out and "merged to K" not in out


def test_two_facet_texels_keep_both_glints_at_every_level(strips):
    """Every texel holds two gold facets tilted +-20 degrees (primary + one extra lobe, which
    is which alternating in 2 x 2 blocks): K = 2 keeps both directions at every level
    (measured 0.013, 0.008, 0.006 at levels 1-3); the naive mipmap of each slot's maps mixes
    +20 and -20 facets from level 2 on (2.3); K = 1 merges them into one lobe already at
    level 0 (0.90)."""
    from takigi.btf.quality import relative_errors, truth_btf
    from takigi.material import ExtraLobes
    mat = strips(16, 16, tilt_deg=20.0, jitter=0.02, seed=4)
    flip = mat.normal * np.array([-1.0, 1.0, 1.0], np.float32)          # the other facet of each texel
    e = ExtraLobes(rho_s=mat.rho_s[None].copy(), normal=flip[None], psi=mat.psi[None].copy(),
                   sigma_x=mat.sigma_x[None].copy(), sigma_y=mat.sigma_y[None].copy())
    mat.extra_lobes = e
    methods = {"K=2": build_pyramid(mat, lobes=2), "K=1": build_pyramid(mat, lobes=1), "naive": naive_pyramid(mat)}
    err = relative_errors(truth_btf(mat), methods, [0, 1, 2, 3], n_lights=48)
    assert err["K=2"][0] < 1e-6 and err["naive"][0] < 1e-6
    for lv in (1, 2, 3):
        assert err["K=2"][lv] < 0.1 < err["K=1"][lv], err
        assert err["K=2"][lv] <= 0.5 * err["naive"][lv], err
