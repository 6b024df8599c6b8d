"""The virtual gonioreflectometer: swatches, renderer (kernel vs reference), ground truth."""

import numpy as np
import pytest

from takigi.capture.protocol import ogm_protocol
from takigi.errors import InputError
from takigi.sim import KINDS, noise_free, simulate_swatch, single_lobe_truth


@pytest.mark.parametrize("kind", KINDS)
def test_swatch_is_deterministic_and_physical(kind):
    a = simulate_swatch(kind, 20, seed=5)
    b = simulate_swatch(kind, 20, seed=5)
    c = simulate_swatch(kind, 20, seed=6)
    assert np.array_equal(a.normal, b.normal)
    assert not np.array_equal(a.normal, c.normal)
    assert a.normal.shape == (9, 20, 20, 3)
    assert np.allclose(np.linalg.norm(a.normal, axis=-1), 1.0)
    assert a.normal[..., 2].min() > np.cos(np.deg2rad(61))
    assert np.all((a.psi >= 0) & (a.psi < np.pi))
    assert np.all(a.sigma_x > 0) and np.all(a.sigma_y > 0)
    assert a.region.shape == (20, 20)


def test_kinran_has_gold_and_ground_and_multi_lobe_texels():
    sw = simulate_swatch("kinran", 48, seed=0)
    t = single_lobe_truth(sw)
    assert set(np.unique(t.region)) == {0, 1}
    assert 0.15 < t.single_lobe.mean() < 0.9          # both kinds of texel exist
    gold = t.region == 1
    assert np.median(t.rho_s[gold][:, 0]) > 0.5        # gold is specular
    # sub-facets of mixed texels disagree: their normals spread more than single-lobe ones
    spread = np.degrees(np.arccos(np.clip(np.einsum("shwc,hwc->shw", sw.normal, t.normal), -1, 1))).max(0)
    assert np.median(spread[~t.single_lobe]) > np.median(spread[t.single_lobe])


def test_kernel_matches_model_reference():
    sw = simulate_swatch("kikko", 12, seed=1)
    pr = ogm_protocol(15, 40)
    k = noise_free(sw, pr.light_dirs, method="kernel")
    r = noise_free(sw, pr.light_dirs, method="reference")
    assert np.allclose(k, r, rtol=1e-5, atol=1e-7)
    assert k.max() > 1.0                     # a gold specular peak


def test_other_model_renders_through_its_reference():
    sw = simulate_swatch("kikko", 8, seed=1)
    pr = ogm_protocol(15, 40)
    k = noise_free(sw, pr.light_dirs, model="paper")
    r = noise_free(sw, pr.light_dirs, model="paper", method="reference")
    assert np.array_equal(k, r)
    assert not np.allclose(k, noise_free(sw, pr.light_dirs))   # not silently beckmann


def test_white_diffuser_reads_cos_theta():
    sw = simulate_swatch("cotton", 8, seed=0)
    sw.rho_s[:] = 0.0
    sw.rho_d[:] = 1.0
    sw.normal[:] = (0.0, 0.0, 1.0)
    pr = ogm_protocol(10, 90)
    r = noise_free(sw, pr.light_dirs)
    assert np.allclose(r[..., 0], pr.light_dirs[:, 2][:, None, None], atol=1e-6)


def test_truth_is_what_a_single_lobe_fit_finds():
    """A Levenberg-Marquardt single-lobe fit to the noise-free data lands on the truth."""
    from scipy.optimize import least_squares

    from takigi.models import beckmann
    from takigi.models.geometry import normal_from_slopes

    sw = simulate_swatch("kinran", 32, seed=2)
    t = single_lobe_truth(sw)
    pr = ogm_protocol(6, 10)
    rng = np.random.default_rng(0)
    idx = np.argwhere(t.single_lobe)
    idx = idx[rng.choice(len(idx), 8, replace=False)]
    errs = []
    for i, j in idx:
        s = slice(i, i + 1), slice(j, j + 1)
        one = sw.__class__(kind=sw.kind, normal=sw.normal[:, s[0], s[1]], psi=sw.psi[:, s[0], s[1]],
                           sigma_x=sw.sigma_x[:, s[0], s[1]], sigma_y=sw.sigma_y[:, s[0], s[1]],
                           rho_d=sw.rho_d[:, s[0], s[1]], rho_s=sw.rho_s[:, s[0], s[1]],
                           material=sw.material[:, s[0], s[1]], region=sw.region[s], regions=sw.regions,
                           texel_m=sw.texel_m, seed=0, subsamples=3)
        y = noise_free(one, pr.light_dirs)[:, 0, 0]
        n0 = t.normal[i, j]
        x0 = np.r_[n0[0] / n0[2], n0[1] / n0[2], t.psi[i, j], np.log(t.sigma_x[i, j]),
                   np.log(t.sigma_y[i, j]), t.rho_d[i, j], t.rho_s[i, j]]

        def f(x):
            r = beckmann.reflectance(pr.light_dirs, (0, 0, 1.0), normal_from_slopes(x[0], x[1]), x[2],
                                     np.exp(x[3]), np.exp(x[4]), x[5:8], x[8:11])
            return ((r - y) / (0.01 + np.abs(y))).ravel()

        x = least_squares(f, x0, method="lm").x
        n = normal_from_slopes(x[0], x[1])
        errs.append([np.degrees(np.arccos(min(1.0, n @ n0))), abs(np.exp(x[3]) / t.sigma_x[i, j] - 1),
                     abs(np.exp(x[4]) / t.sigma_y[i, j] - 1), np.max(np.abs(x[8:11] / t.rho_s[i, j] - 1)),
                     abs(np.degrees(np.angle(np.exp(2j * (x[2] - t.psi[i, j])))) / 2)])
    med = np.median(np.array(errs), axis=0)
    # the fit engineer's tolerances are 2 deg, 10 %, 10 %, 5 %, 5 deg; the truth is far inside them
    assert med[0] < 1.0 and med[1] < 0.05 and med[2] < 0.05 and med[3] < 0.03 and med[4] < 2.0, med


def test_bad_kind_and_size():
    with pytest.raises(InputError, match="kind"):
        simulate_swatch("denim", 16)
    with pytest.raises(InputError, match="size"):
        simulate_swatch("kinran", 2)


def test_truth_roundtrip(tmp_path):
    from takigi.sim import load_truth, save_truth
    t = single_lobe_truth(simulate_swatch("shusu", 16, seed=0))
    save_truth(t, tmp_path / "truth.npz")
    u = load_truth(tmp_path / "truth.npz")
    assert np.allclose(u.psi, t.psi, atol=1e-5) and np.array_equal(u.single_lobe, t.single_lobe)
    assert u.regions == t.regions
    m = u.as_material()
    assert m.rho_d.shape == (16, 16, 3) and m.model == "beckmann"
