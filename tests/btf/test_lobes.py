"""Slope-space lobes: the map both ways, its untilted form, and each model's mass constant."""

import numpy as np
import pytest

from takigi.btf import lobes
from takigi.models import get_model


def _random_lobes(n, rng, max_tilt=0.5):
    nrm = rng.normal(size=(n, 3)) * [max_tilt, max_tilt, 1.0]
    nrm[:, 2] = np.abs(nrm[:, 2]) + 0.5
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    return (nrm, rng.uniform(0, np.pi, n), rng.uniform(0.03, 0.5, n), rng.uniform(0.03, 0.5, n),
            rng.uniform(0.01, 1.0, (n, 3)))


@pytest.mark.parametrize("name", ["paper", "beckmann"])
def test_round_trip_reproduces_the_model(name):
    model = get_model(name)
    rng = np.random.default_rng(0)
    n, psi, sx, sy, rs = _random_lobes(500, rng)
    mean, cov, mass = lobes.to_slope(model, n, psi, sx, sy, rs)
    n2, psi2, sx2, sy2, rs2 = lobes.from_slope(model, mean, cov, mass)
    np.testing.assert_allclose(n2, n, atol=1e-12)
    assert np.all(sx2 >= sy2 - 1e-15) and np.all((psi2 >= 0) & (psi2 < np.pi))
    l = rng.normal(size=(500, 3))
    l[:, 2] = np.abs(l[:, 2])
    l /= np.linalg.norm(l, axis=-1, keepdims=True)
    v = np.array([0.3, -0.2, 0.93])
    v /= np.linalg.norm(v)
    zero = np.zeros(3)
    r1 = model.reflectance(l, v, n, psi, sx, sy, zero, rs)
    r2 = model.reflectance(l, v, n2, psi2, sx2, sy2, zero, rs2)
    np.testing.assert_allclose(r2, r1, rtol=1e-9, atol=1e-12)


def test_untilted_lobe_is_rotated_diagonal():
    model = get_model("paper")
    psi, sx, sy = 0.7, 0.2, 0.05
    mean, cov, mass = lobes.to_slope(model, np.array([0.0, 0.0, 1.0]), psi, sx, sy, np.ones(3))
    R = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
    np.testing.assert_allclose(2 * cov, R @ np.diag([sx ** 2, sy ** 2]) @ R.T, atol=1e-15)
    np.testing.assert_allclose(mean, 0.0, atol=1e-15)
    np.testing.assert_allclose(mass, np.pi * sx * sy, rtol=1e-12)


def _slope_integral(model, normal, psi, sx, sy, name, half=1.2, n=801):
    """Integrate the model's specular term, with its (l, v) factor divided out, over the
    texel-frame slope plane, with the camera overhead (l = reflection of v about h)."""
    g = np.linspace(-half, half, n)
    ds = (g[1] - g[0]) ** 2
    sx_, sy_ = np.meshgrid(g, g, indexing="ij")
    h = np.stack([sx_, sy_, np.ones_like(sx_)], -1)
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    v = np.array([0.0, 0.0, 1.0])
    l = 2 * (h @ v)[..., None] * h - v
    ok = l[..., 2] > 0.02
    R = model.reflectance(l, v, normal, psi, sx, sy, np.zeros(3), np.ones(3), **(
        {"shadowing": False, "fresnel": False} if name == "beckmann" else {}))[..., 0]
    nrm = np.asarray(normal, float)
    ci = np.maximum(l @ nrm, 0.0)
    co = v @ nrm
    if name == "paper":        # R_s = rho_s exp(-E) / (max(ci, .05) max(co, .05))
        lobe = R * np.maximum(ci, model.COS_MIN) * max(co, model.COS_MIN)
    else:                      # R_s = rho_s pi D / (4 co), D = exp(-E) / (pi sx sy hz'^4)
        hz = h @ nrm
        lobe = R * 4 * co / np.pi * hz ** 4 * (np.pi * sx * sy)   # = exp(-E)
        lobe = lobe / (np.pi * sx * sy)                             # normalised P22 in lobe slopes
    return float(np.sum(np.where(ok, lobe, 0.0)) * ds)


@pytest.mark.parametrize("name", ["paper", "beckmann"])
@pytest.mark.parametrize("tilt_deg", [0.0, 20.0])
def test_mass_constant_against_the_models_reflectance(name, tilt_deg):
    """lobes.to_slope's mass = model.lobe_mass * |det J| equals the integral of the model's own
    specular lobe over texel slopes (exact untilted, first order tilted)."""
    model = get_model(name)
    t = np.deg2rad(tilt_deg)
    normal = np.array([np.sin(t) * np.cos(0.4), np.sin(t) * np.sin(0.4), np.cos(t)])
    psi, sx, sy = 0.5, 0.06, 0.04
    _, _, mass = lobes.to_slope(model, normal, psi, sx, sy, np.ones(3))
    integral = _slope_integral(model, normal, psi, sx, sy, name)
    # paper: exp(-E) integrates to pi sx sy over lobe slopes; beckmann: P22 to 1. Over texel
    # slopes both gain |det J| (first order in the lobe width).
    expect = float(mass[0])
    assert integral == pytest.approx(expect, rel=0.02 if tilt_deg else 2e-3)
    if tilt_deg == 0:
        assert float(mass[0]) == pytest.approx(model.MASS_CONSTANT * (sx * sy if name == "paper" else 1.0), rel=1e-12)
