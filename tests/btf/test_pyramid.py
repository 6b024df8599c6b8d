"""The pyramid: level 0 is the model, K = 1 is LEAN over the footprint, mass and diffuse
averages are exact where they should be, and K = 2 beats the alternatives on two-way strips."""

import numpy as np
import pytest

from takigi.btf import build_pyramid, evaluate_level, level_sizes, naive_pyramid
from takigi.btf import lobes as lb
from takigi.btf.pyramid import box_reduce, slope_form
from takigi.btf.quality import dense_directions, relative_errors
from takigi.errors import InputError
from takigi.models import get_model


@pytest.mark.parametrize("name", ["paper", "beckmann"])
@pytest.mark.parametrize("K", [1, 2])
def test_level0_is_the_models_reflectance(random_mat, name, K):
    mat = random_mat(8, 8, model=name)
    btf = build_pyramid(mat, lobes=K)
    L, V = dense_directions(16, ((0, 0), (40, 120)))
    for v in ((0.0, 0.0, 1.0), V[-1]):
        got = evaluate_level(btf, 0, L[:16], v)
        model = get_model(name)
        want = model.reflectance(L[None, None, :16], np.asarray(v)[None, None, None], mat.normal[:, :, None].astype(float),
                                 mat.psi[:, :, None], mat.sigma_x[:, :, None], mat.sigma_y[:, :, None],
                                 mat.rho_d[:, :, None], mat.rho_s[:, :, None], **btf.model_options)
        np.testing.assert_allclose(got, want, rtol=2e-6, atol=1e-7)


def test_sizes_halve_to_one():
    assert level_sizes(6, 5) == [(6, 5), (3, 3), (2, 2), (1, 1)]
    assert level_sizes(1024, 1024)[-1] == (1, 1) and len(level_sizes(1024, 1024)) == 11


def test_k1_equals_moment_matching_of_the_footprint(random_mat):
    """K = 1 at level l = the moment-matched Gaussian of every level-0 lobe under it (LEAN)."""
    mat = random_mat(8, 8)
    model = get_model(mat.model)
    btf = build_pyramid(mat, lobes=1)
    mean0, cov0, mass0 = slope_form(model, btf.levels[0])
    w0 = lb.luminance(mass0[:, :, 0])
    for level in (1, 2, 3):
        f = 2 ** level
        mean, cov, mass = slope_form(model, btf.levels[level])
        for (y, x) in ((0, 0), (2 ** (3 - level) - 1, 0)):
            sl = (slice(y * f, (y + 1) * f), slice(x * f, (x + 1) * f))
            w = w0[sl].ravel()
            mu = mean0[sl][:, :, 0].reshape(-1, 2)
            c = cov0[sl][:, :, 0].reshape(-1, 3)
            m = (w[:, None] * mu).sum(0) / w.sum()
            d = mu - m
            S = np.array([(w * (c[:, 0] + d[:, 0] ** 2)).sum(), (w * (c[:, 1] + d[:, 0] * d[:, 1])).sum(),
                          (w * (c[:, 2] + d[:, 1] ** 2)).sum()]) / w.sum()
            np.testing.assert_allclose(mean[y, x, 0], m, atol=2e-6)
            np.testing.assert_allclose(cov[y, x, 0], S, rtol=2e-4, atol=1e-7)
            # mass is area-averaged: the mean of the footprint's masses
            np.testing.assert_allclose(mass[y, x, 0], mass0[sl][:, :, 0].reshape(-1, 3).mean(0), rtol=2e-5)


@pytest.mark.parametrize("K", [2, 3, 4])
@pytest.mark.parametrize("weighting", ["mass", "peak"])
def test_slot_weights_and_mass_are_conserved(random_mat, K, weighting):
    mat = random_mat(16, 16)
    model = get_model(mat.model)
    btf = build_pyramid(mat, lobes=K, weighting=weighting)
    total0 = slope_form(model, btf.levels[0])[2].sum(axis=(2,)).mean(axis=(0, 1))
    for level in range(1, len(btf.levels)):
        lv = btf.levels[level]
        np.testing.assert_allclose(lv.weight.sum(-1), 1.0, atol=1e-6)
        assert np.all(np.diff(lv.weight, axis=-1) <= 1e-7)      # slots sorted by weight
        assert np.all((lv.psi >= 0) & (lv.psi < np.pi + 1e-6))
        mass = slope_form(model, lv)[2].sum(axis=2).mean(axis=(0, 1))
        np.testing.assert_allclose(mass, total0, rtol=1e-4)
    # up to 4^l K-slot inputs per coarse texel: at level 1 all slots of random lobes fill
    assert (btf.levels[1].weight > 0).sum(-1).min() == min(K, 4)


def test_diffuse_mean_and_toksvig_length_are_exact_when_nothing_faces_away(strips):
    """For grey rho_d and lights every child normal faces, rho_d t max(l.n, 0) is exactly the
    footprint mean of the diffuse reflectance (docs/formats/btf.md)."""
    mat = strips(8, 8, tilt_deg=25.0, model="paper")
    mat.rho_d[:] = mat.rho_d[..., :1]                 # grey
    mat.rho_s[:] = 0.0
    btf = build_pyramid(mat, lobes=2)
    L = np.array([[0.0, 0.0, 1.0], [0.3, 0.2, 0.93], [-0.4, 0.1, 0.91]])
    L /= np.linalg.norm(L, axis=-1, keepdims=True)
    R0 = evaluate_level(btf, 0, L)
    for level in (1, 2, 3):
        R0 = box_reduce(R0)
        np.testing.assert_allclose(evaluate_level(btf, level, L), R0, rtol=1e-5, atol=1e-7)
    t = btf.levels[2].diffuse_length        # +-25 deg normals: shortened towards cos 25
    assert np.all(t >= np.cos(np.deg2rad(25.0)) - 1e-6) and t.max() < 0.92


def test_odd_sizes_wrap_at_the_borders(random_mat):
    mat = random_mat(6, 5)
    btf = build_pyramid(mat, lobes=2)
    assert btf.sizes == [(6, 5), (3, 3), (2, 2), (1, 1)]
    # texel (0, 2) of level 1 groups columns 4 and 0 (wrap-around)
    want = (mat.rho_d[0:2, 4].astype(float).sum(0) + mat.rho_d[0:2, 0].astype(float).sum(0)) / 4
    np.testing.assert_allclose(btf.levels[1].rho_d[0, 2], want, rtol=1e-6)


@pytest.mark.parametrize("name", ["paper", "beckmann"])
def test_two_lobes_beat_lean_and_naive_on_two_way_strips(strips, name):
    mat = strips(16, 16, model=name, jitter=0.02)
    methods = {"naive": naive_pyramid(mat), "K=1": build_pyramid(mat, lobes=1),
               "K=2": build_pyramid(mat, lobes=2), "K=2 mass": build_pyramid(mat, lobes=2, weighting="mass")}
    err = relative_errors(methods["K=2"], methods, [2, 3], n_lights=96, views_deg=((0, 0), (30, 90)))
    for lv in (2, 3):
        for k2 in ("K=2", "K=2 mass"):
            assert err[k2][lv] <= 0.5 * err["naive"][lv]
            assert err[k2][lv] < err["K=1"][lv]


def test_bad_inputs_name_the_parameter(random_mat):
    mat = random_mat(4, 4)
    with pytest.raises(InputError, match="lobes"):
        build_pyramid(mat, lobes=5)
    mat.sigma_x[1, 1] = np.nan
    with pytest.raises(InputError, match="material.sigma_x"):
        build_pyramid(mat, lobes=2)
    mat = random_mat(4, 4)
    mat.normal[0, 0] = [0.0, 1.0, 0.0]
    with pytest.raises(InputError, match="material.normal"):
        build_pyramid(mat)
    with pytest.raises(InputError, match="level"):
        evaluate_level(build_pyramid(random_mat(4, 4)), 7, [[0, 0, 1.0]])


def test_peak_weighting_keeps_a_glint_sharp_and_conserves_mass(random_mat):
    """A sharp bright lobe beside three broad ones: mass-weighted moments (LEAN-like) smear
    it, peak-height weights keep its width; both keep the total mass."""
    mat = random_mat(2, 2)
    mat.normal[:] = [0.0, 0.0, 1.0]
    mat.psi[:] = 0.0
    mat.sigma_x[:] = mat.sigma_y[:] = 0.5
    mat.sigma_x[0, 0] = mat.sigma_y[0, 0] = 0.03
    mat.rho_s[:] = 0.5
    model = get_model(mat.model)
    out = {}
    for w in ("mass", "peak"):
        btf = build_pyramid(mat, lobes=1, weighting=w)
        out[w] = btf.levels[1]
        m1 = slope_form(model, btf.levels[1])[2].sum(2)
        np.testing.assert_allclose(m1[0, 0], slope_form(model, btf.levels[0])[2].sum(2).mean((0, 1)), rtol=1e-5)
        assert btf.source["weighting"] == w
    assert out["mass"].sigma[0, 0, 0, 0] > 0.4
    assert out["peak"].sigma[0, 0, 0, 0] < 0.1
    with pytest.raises(InputError, match="weighting"):
        build_pyramid(mat, weighting="energy")


def test_default_weighting_is_lean_for_one_lobe_and_peak_for_more(random_mat):
    mat = random_mat(4, 4)
    assert build_pyramid(mat, lobes=1).source["weighting"] == "mass"
    assert build_pyramid(mat, lobes=2).source["weighting"] == "peak"
