"""Multi-lobe level-0 fit (takigi.fit.extra_lobes): Jacobian, exact NNLS, recovery of a
2-lobe texel, no extra lobe on single-lobe texels, lobes=1 unchanged, resume identical."""

import json

import numpy as np
import pytest
from scipy.optimize import nnls

from takigi.capture.observations import from_arrays
from takigi.cli import main
from takigi.errors import InputError
from takigi.fit import extra_lobes as el, fit, holdout_mask
from takigi.fit.accuracy import hdr_noise
from takigi.fit.bundles import Lights, model_config
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.models import geometry as geo, get_model
from takigi.sim import noise_free, simulate_swatch

LD = ogm_light_dirs()
LD_COARSE = ogm_light_dirs(theta_step=6.0, phi_step=10.0)   # 540 lights


def _dirs(ld):
    vd = np.tile([0.0, 0.0, 1.0], (len(ld), 1))
    hd = ld + vd
    return vd, hd / np.linalg.norm(hd, axis=1, keepdims=True)


def _ref(model, opts, ld, theta, rho):
    """numpy reference of the K-lobe model: sum of the model's `reflectance` per lobe (L, 3)."""
    m = get_model(model)
    K = len(theta) // 5
    out = 0.0
    for k in range(K):
        a, b, psi, lx, ly = theta[5 * k:5 * k + 5]
        n = geo.normal_from_slopes(np.float64(a), np.float64(b))
        rd = rho[:, 0] if k == 0 else np.zeros(3)
        out = out + m.reflectance(ld, np.array([0.0, 0.0, 1.0]), n, psi, np.exp(lx), np.exp(ly), rd, rho[:, k + 1],
                                  **opts)
    return out


THETA3 = np.array([0.05, -0.03, 0.4, np.log(0.12), np.log(0.07),
                   0.35, 0.10, 1.2, np.log(0.09), np.log(0.15),
                   -0.25, 0.20, 2.0, np.log(0.2), np.log(0.1)])
RHO3 = np.array([[0.3, 0.5, 0.4, 0.2], [0.2, 0.4, 0.3, 0.2], [0.1, 0.2, 0.2, 0.1]])


@pytest.mark.parametrize("model,opts", [("beckmann", {"shadowing": True, "fresnel": False}),
                                        ("beckmann", {"shadowing": False, "fresnel": True}),
                                        ("paper", {})])
@pytest.mark.parametrize("K", [2, 3])
def test_k_lobe_model_and_jacobian_against_numpy_reference(model, opts, K):
    m = get_model(model)
    ld = LD_COARSE[20:]          # theta >= 6 deg
    vd, hd = _dirs(ld)
    th, rho = THETA3[:5 * K].copy(), RHO3[:, :K + 1].copy()
    g, f = float(opts.get("shadowing", False)), float(opts.get("fresnel", False))
    pred = np.zeros((1, len(ld), 3))
    lights, config = Lights(ld, vd, hd), model_config(m.MODEL_ID, g, f, True)
    el.predict_tile_k(lights, config, th[None], rho[None], K, pred)
    ref = _ref(model, opts, ld, th, rho)
    np.testing.assert_allclose(pred[0], ref, rtol=1e-7, atol=1e-9)
    # the Jacobian the normal equations build (column-major Jc, unit weights, no colour free:
    # no projection) against central differences of the numpy reference
    L = len(ld)
    y = np.zeros((L, 3), np.float32)
    w = np.ones((L, 3), np.float32)
    basis = np.empty((K, L, 18))
    el._bases(lights, config, th, K, np.empty((12, 3)), np.empty(32), basis)
    n, ng = K + 1, 5 * K
    JtJ, Jtr = np.empty((ng, ng)), np.empty(ng)
    jac = el.JacobianK(np.empty((n, ng)), np.empty((ng, 3 * L)), np.empty((n, 3 * L)), np.empty(3 * L))
    Jc, Rv = jac.Jc, jac.Rv
    free = np.zeros((3, n))
    el._normal_equations_k(y, w, basis, K, el.ColourK(rho, np.zeros((3, n, n)), free), JtJ, Jtr, jac,
                           el.NNLSWork(np.empty((n, n)), np.empty(n), np.empty(n)))
    eps = 1e-6
    scale = np.abs(ref).max()
    for p in range(ng):
        tp, tm = th.copy(), th.copy()
        tp[p] += eps
        tm[p] -= eps
        fd = (_ref(model, opts, ld, tp, rho) - _ref(model, opts, ld, tm, rho)) / (2 * eps)   # (L, 3)
        np.testing.assert_allclose(-Jc[p].reshape(3, L).T, fd, atol=2e-5 * scale, rtol=2e-5, err_msg=f"param {p}")
    np.testing.assert_allclose(JtJ, Jc @ Jc.T, rtol=1e-9, atol=1e-9 * np.abs(JtJ).max())
    np.testing.assert_allclose(Jtr, Jc @ Rv, rtol=1e-9, atol=1e-9 * np.abs(Jtr).max())


def test_colour_is_the_exact_nnls_and_projection_is_kaufmans():
    m = get_model("beckmann")
    K = 3
    ld = LD_COARSE
    vd, hd = _dirs(ld)
    rng = np.random.default_rng(4)
    basis = np.empty((K, len(ld), 18))
    el._bases(Lights(ld, vd, hd), model_config(m.MODEL_ID, 1.0, 0.0, True), THETA3, K, np.empty((12, 3)),
              np.empty(32), basis)
    # colours with a negative component: NNLS must clip them (active constraints)
    truth = RHO3.copy()
    truth[1, 2] = -0.2
    truth[2, 0] = -0.05
    R = truth[None, :, 0] * basis[0, :, 0, None] + sum(truth[None, :, k + 1] * basis[k, :, 1, None] for k in range(K))
    y = (R + rng.normal(0, 0.01, R.shape)).astype(np.float32)
    w = rng.uniform(0.5, 2.0, y.shape).astype(np.float32)
    n = K + 1
    colour = el.ColourK(np.empty((3, n)), np.empty((3, n, n)), np.empty((3, n)))
    rho, gram, free = colour
    nnls_work = el.NNLSWork(np.empty((n, n)), np.empty(n), np.empty(n))
    cost = el._solve_colour_k(y, w, basis, K, colour, nnls_work)
    total = 0.0
    for c in range(3):
        Phi = np.column_stack([basis[0, :, 0]] + [basis[k, :, 1] for k in range(K)]) * np.sqrt(w[:, c:c + 1])
        x, rn = nnls(Phi, y[:, c] * np.sqrt(w[:, c]))
        np.testing.assert_allclose(rho[c], x, atol=1e-7)
        np.testing.assert_array_equal(free[c] > 0, x > 0)
        total += rn ** 2
    assert cost == pytest.approx(0.5 * total, rel=1e-6)
    assert (rho[1, 2] == 0.0) and (rho[2, 0] == 0.0)
    # Kaufman: J_K^T J_K = J^T (I - P_F) J per channel, P_F the projector on the free columns
    L, ng = len(ld), 5 * K
    JtJ, Jtr = np.empty((ng, ng)), np.empty(ng)
    jac = el.JacobianK(np.empty((n, ng)), np.empty((ng, 3 * L)), np.empty((n, 3 * L)), np.empty(3 * L))
    Jc, Pc = jac.Jc, jac.Pc
    el._normal_equations_k(y, w, basis, K, colour, JtJ, Jtr, jac, nnls_work)
    expect = np.zeros((ng, ng))
    for c in range(3):
        J = Jc[:, c * L:(c + 1) * L].T
        F = Pc[free[c] > 0, c * L:(c + 1) * L].T
        Q = J - F @ np.linalg.lstsq(F, J, rcond=None)[0]
        expect += Q.T @ Q
    np.testing.assert_allclose(JtJ, expect, rtol=1e-6, atol=1e-8 * np.abs(expect).max())


def _two_lobe_capture(ld, rng, shape=(2, 2), model="beckmann", **opts):
    """Texels of two separated beckmann lobes (flat + tilted sub-facet, as a gold strip's edge)
    rendered with the model's numpy reference plus 1 % relative noise."""
    H, W = shape
    n1 = geo.normal_from_slopes(rng.uniform(-0.05, 0.05, (H, W)), rng.uniform(-0.05, 0.05, (H, W)))
    a2 = rng.uniform(0.3, 0.4, (H, W)) * np.array([1, -1])[rng.integers(0, 2, (H, W))]
    b2 = rng.uniform(-0.1, 0.1, (H, W))
    n2 = geo.normal_from_slopes(a2, b2)
    lob = [dict(normal=n1, psi=rng.uniform(0, np.pi, (H, W)), sx=rng.uniform(0.08, 0.12, (H, W)),
                sy=rng.uniform(0.05, 0.07, (H, W)), rd=rng.uniform(0.05, 0.2, (H, W, 3)),
                rs=rng.uniform(0.3, 0.6, (H, W, 1)) * np.array([1.0, 0.8, 0.4])),
           dict(normal=n2, psi=rng.uniform(0, np.pi, (H, W)), sx=rng.uniform(0.06, 0.09, (H, W)),
                sy=rng.uniform(0.06, 0.09, (H, W)), rd=np.zeros((H, W, 3)),
                rs=rng.uniform(0.2, 0.4, (H, W, 1)) * np.array([1.0, 0.8, 0.4]))]
    m = get_model(model)
    if model == "paper":        # the paper's rho_s is the lobe's amplitude, not its mass
        for o in lob:
            o["rs"] = o["rs"] * 0.3
    l = ld[:, None, None, :]
    R = sum(m.reflectance(l, np.array([0.0, 0.0, 1.0]), o["normal"][None], o["psi"][None], o["sx"][None],
                          o["sy"][None], o["rd"][None], o["rs"][None], **opts) for o in lob)
    var = (0.01 * R) ** 2 + 1e-3 ** 2
    obs = R + rng.normal(size=R.shape) * np.sqrt(var)
    return from_arrays(obs.astype(np.float32), ld, variance=var.astype(np.float32)), lob, obs


def test_recovers_a_two_lobe_texel():
    rng = np.random.default_rng(11)
    cap, lob, obs = _two_lobe_capture(LD, rng)
    # error_floor 0: pure inverse-variance weights, so chi^2 ~ 1 tests the noise model
    one = fit(cap, "beckmann", holdout=0.2, tile=2, quiet=True, lobes=1, error_floor=0.0)
    mat = fit(cap, "beckmann", holdout=0.2, tile=2, quiet=True, lobes=3, error_floor=0.0)
    assert np.all(mat.lobe_count() == 2), mat.lobe_count()
    s = mat.metadata["summary"]
    assert s["lobe_counts"] == {"1": 0, "2": 4, "3": 0}
    ex = mat.extra_lobes
    assert ex.slots == 2 and not ex.filled()[1].any()
    ang = lambda a, b: np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))  # noqa: E731
    # lobe 1 (shares the diffuse normal) is the flat one, the extra lobe the tilted one
    assert np.all(ang(mat.normal, lob[0]["normal"]) < 0.5)
    assert np.all(ang(ex.normal[0], lob[1]["normal"]) < 0.5)
    for fitted, o in ((mat.rho_s, lob[0]["rs"]), (ex.rho_s[0], lob[1]["rs"])):
        assert np.all(np.linalg.norm(fitted - o, axis=-1) / np.linalg.norm(o, axis=-1) < 0.03)
    assert np.all(np.abs(mat.rho_d / lob[0]["rd"] - 1) < 0.03)
    big = np.maximum(lob[1]["sx"], lob[1]["sy"])
    assert np.all(np.abs(np.maximum(ex.sigma_x[0], ex.sigma_y[0]) / big - 1) < 0.05)
    # held-out error at the noise level (1 % relative), far below the single-lobe fit's
    assert s["holdout"]["relative_rmse"] < 0.015
    assert one.metadata["summary"]["holdout"]["relative_rmse"] > 5 * s["holdout"]["relative_rmse"]
    # the summary's held-out figure (compiled prediction) agrees with the numpy reference
    hm = holdout_mask(len(LD), 0.2)
    pred = el.reference_reflectance(mat, LD[hm])
    rr = np.sqrt(np.sum((pred - obs[hm]) ** 2) / np.sum(obs[hm] ** 2))
    assert rr == pytest.approx(s["holdout"]["relative_rmse"], rel=1e-3)
    # reduced chi^2 counts 11 + 8 parameters per 2-lobe texel, and sits at the noise level
    assert 0.8 < s["median_chi2"] < 1.3


@pytest.mark.parametrize("model,opts", [("paper", {}), ("beckmann", {"shadowing": False, "fresnel": True})])
def test_two_lobe_texel_other_model_and_options(model, opts):
    rng = np.random.default_rng(12)
    cap, lob, obs = _two_lobe_capture(LD_COARSE, rng, (1, 2), model, **opts)
    mat = fit(cap, model, holdout=0.2, tile=2, quiet=True, lobes=2, options=opts)
    assert np.all(mat.lobe_count() == 2)
    ang = lambda a, b: np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))  # noqa: E731
    assert np.all(ang(mat.normal, lob[0]["normal"]) < 1.0)
    assert np.all(ang(mat.extra_lobes.normal[0], lob[1]["normal"]) < 1.0)
    s = mat.metadata["summary"]
    assert s["holdout"]["relative_rmse"] < 0.02
    hm = holdout_mask(len(LD_COARSE), 0.2)
    pred = el.reference_reflectance(mat, LD_COARSE[hm])
    assert np.sqrt(np.sum((pred - obs[hm]) ** 2) / np.sum(obs[hm] ** 2)) == pytest.approx(
        s["holdout"]["relative_rmse"], rel=1e-3)


def test_single_lobe_texels_get_no_extra_lobe_and_are_unchanged():
    rng = np.random.default_rng(7)
    gt = random_parameters((4, 4), rng)
    cap = render(gt, LD_COARSE, rng=rng)
    a = fit(cap, "beckmann", tile=4, quiet=True, lobes=1)
    b = fit(cap, "beckmann", tile=4, quiet=True, lobes=3)
    assert a.extra_lobes is None and np.all(a.lobe_count() == 1)
    assert np.all(b.lobe_count() == 1) and b.metadata["summary"]["lobe_counts"]["1"] == 16
    for k in ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual", "flags"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


@pytest.fixture(scope="module")
def kinran():
    sw = simulate_swatch("kinran", size=8, seed=0)
    obs, var = hdr_noise(noise_free(sw, LD_COARSE), np.random.default_rng(0))
    return from_arrays(obs, LD_COARSE, variance=var)


def test_lobes_1_is_the_single_lobe_fit_and_extra_lobes_never_worse(kinran):
    a = fit(kinran, "beckmann", tile=8, holdout=0.2, quiet=True, lobes=1)
    b = fit(kinran, "beckmann", tile=8, holdout=0.2, quiet=True, lobes=3)
    assert a.extra_lobes is None
    assert a.metadata["summary"]["settings"]["lobes"] == 1 and b.metadata["summary"]["settings"]["lobes"] == 3
    n = b.lobe_count()
    assert (n > 1).sum() >= 10          # the kinran gold needs more lobes
    one = n == 1
    for k in ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual"):
        np.testing.assert_array_equal(getattr(a, k)[one], getattr(b, k)[one], err_msg=k)
    ca, cb = a.metadata["_maps"]["cost"], b.metadata["_maps"]["cost"]
    assert np.all(cb[~one] <= 0.8 * ca[~one])   # kept only with >= 20 % lower cost
    assert (b.metadata["summary"]["holdout"]["relative_rmse"]
            < 0.85 * a.metadata["summary"]["holdout"]["relative_rmse"])


def test_resume_with_extra_lobes_is_identical(tmp_path, kinran):
    ref = fit(kinran, "beckmann", tile=4, holdout=0.2, quiet=True)
    out = tmp_path / "mat"
    with pytest.raises(KeyboardInterrupt):
        fit(kinran, "beckmann", out=out, tile=4, holdout=0.2, quiet=True, _stop_after_tiles=2)
    with pytest.raises(InputError, match="different settings.*lobes"):
        fit(kinran, "beckmann", out=out, tile=4, holdout=0.2, quiet=True, lobes=2)
    mat = fit(kinran, "beckmann", out=out, tile=4, holdout=0.2, quiet=True)
    assert mat.metadata["summary"]["tiles_resumed"] == 2
    for k in ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y", "residual", "flags"):
        np.testing.assert_array_equal(getattr(mat, k), getattr(ref, k), err_msg=k)
    for k in ("rho_s", "normal", "psi", "sigma_x", "sigma_y"):
        np.testing.assert_array_equal(getattr(mat.extra_lobes, k), getattr(ref.extra_lobes, k), err_msg=k)
    np.testing.assert_array_equal(mat.metadata["_maps"]["chi2"], ref.metadata["_maps"]["chi2"])
    assert mat.metadata["summary"]["holdout"] == ref.metadata["summary"]["holdout"]
    assert mat.metadata["summary"]["lobe_counts"] == ref.metadata["summary"]["lobe_counts"]
    # the written material keeps every lobe, and relighting it renders all of them
    from takigi.material_io import read_material
    from takigi.relighting import relight
    back = read_material(out)
    np.testing.assert_array_equal(back.lobe_count(), ref.lobe_count())
    for k in ("rho_s", "normal", "sigma_x", "sigma_y"):
        np.testing.assert_array_equal(getattr(back.extra_lobes, k), getattr(ref.extra_lobes, k), err_msg=k)
    ld = LD_COARSE[::37]
    np.testing.assert_allclose(relight(back, ld), el.reference_reflectance(ref, ld), rtol=1e-4, atol=1e-5)


def test_bad_lobes_and_cli(tmp_path, kinran, capsys):
    with pytest.raises(InputError, match="lobes.*1..3"):
        fit(kinran, quiet=True, lobes=4)
    np.savez(tmp_path / "c.npz", observations=kinran.read_tile(0, 8, 0, 8)[0], light_dirs=LD_COARSE)
    assert main(["fit", str(tmp_path / "c.npz"), "-o", str(tmp_path / "m"), "--lobes", "2", "-q", "--tile", "8"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(line["lobe_counts"]) == {"1", "2"} and sum(line["lobe_counts"].values()) == 64
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert summary["settings"]["lobes"] == 2
