"""takigi.lighting.spread_reference against brute-force quadrature of the integrals it
stands for (issue 21, item 7):

- the spread rule (lobe widened by s^2 / 2, energy kept) against the area-light integral: a
  uniform disk of angular radius r (lights.md: spread r / 2) integrated over a fine polar grid
  with the point-light lobe. The rule must be close to the integral (within a few % of the
  lobe's peak) and much closer than the point light it replaces;
- sphere_light's spread against lights.md's definition sqrt(1 - |sum w omega| / sum w)
  evaluated over the disk;
- sh_irradiance against quadrature of L(omega) max(0, n . omega) for a band-limited L (exact:
  the clamped cosine's bands above 2 are orthogonal to L);
- level_radiance's diffuse clamp of the total, lights + SH.
"""

from __future__ import annotations

import numpy as np
import pytest

from takigi.lighting.spread_reference import (Light, disk_directions, level_radiance, lobe_specular, sh_irradiance,
                                              sphere_light)

V = np.array([0.3, -0.2, 0.93]) / np.linalg.norm([0.3, -0.2, 0.93])
N = (np.array([[0.05, 0.02, 1.0]]) / np.linalg.norm([0.05, 0.02, 1.0]))
PSI = np.array([0.4])
WHITE = np.array([[1.0, 1.0, 1.0]])


def _centres(n=40, seed=0):
    """Light centres scattered around the lobe's mirror direction, above the surface."""
    rng = np.random.default_rng(seed)
    m = 2 * (N[0] @ V) * N[0] - V
    out = []
    while len(out) < n:
        c = m + rng.normal(0, 0.35, 3)
        c /= np.linalg.norm(c)
        if c[2] > 0.2:
            out.append(c)
    return out


@pytest.mark.parametrize("model", ["paper", "beckmann"])
@pytest.mark.parametrize("sigma", [(0.15, 0.15), (0.3, 0.15), (0.4, 0.4)])
@pytest.mark.parametrize("radius", [0.05, 0.2])
def test_spread_rule_matches_the_disk_integral(model, sigma, radius):
    opts = {"shadowing": True} if model == "beckmann" else {}
    sig = np.array([sigma])
    exact, rule, point = [], [], []
    for c in _centres():
        d, w = disk_directions(c, radius, 24, 48)
        exact.append(w @ lobe_specular(model, d, V, N, PSI, sig, WHITE, 0.0, opts)[:, 0])
        rule.append(lobe_specular(model, c, V, N, PSI, sig, WHITE, radius / 2, opts)[0, 0])
        point.append(lobe_specular(model, c, V, N, PSI, sig, WHITE, 0.0, opts)[0, 0])
    exact, rule, point = map(np.asarray, (exact, rule, point))
    peak = exact.max()
    err_rule = np.abs(rule - exact).max() / peak
    err_point = np.abs(point - exact).max() / peak
    # measured: <= 0.3 % (r = 0.05), <= 2.6 % (r = 0.2) of the peak; the point light 2.5-10x worse
    assert err_rule < (0.005 if radius <= 0.05 else 0.04)
    assert err_rule < 0.5 * err_point
    assert abs(rule.sum() / exact.sum() - 1) < 0.01          # the energy the rule keeps


@pytest.mark.parametrize("dist", [1.5, 4.0, 12.0])
def test_sphere_light_spread_is_the_disks_rms_angle(dist):
    a = 0.25
    lt = sphere_light([0.0, 0.0, dist], [3.0, 0.7, 0.0], a)
    np.testing.assert_allclose(lt.irradiance, np.array([3.0, 0.7, 0.0]) / dist ** 2)
    np.testing.assert_allclose(lt.direction, [0, 0, 1])
    d, w = disk_directions(lt.direction, np.arcsin(a / dist), 200, 8)
    spread_def = np.sqrt(1 - np.linalg.norm(w @ d))            # lights.md's definition
    assert abs(lt.spread / spread_def - 1) < 2e-3


def test_sh_irradiance_matches_quadrature():
    rng = np.random.default_rng(5)
    c = rng.normal(0, 1, (9, 3))
    # quadrature grid on the sphere (midpoint in cos theta and phi)
    nt, nph = 400, 800
    ct = 1 - 2 * (np.arange(nt) + 0.5) / nt
    ph = 2 * np.pi * (np.arange(nph) + 0.5) / nph
    ct, ph = np.meshgrid(ct, ph, indexing="ij")
    st = np.sqrt(1 - ct * ct)
    w_ = np.stack([st * np.cos(ph), st * np.sin(ph), ct], -1).reshape(-1, 3)
    x, y, z = w_.T
    Y = np.stack([0.282095 + 0 * x, 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y, 1.092548 * y * z,
                  0.315392 * (3 * z * z - 1), 1.092548 * x * z, 0.546274 * (x * x - y * y)], -1)
    L = Y @ c                                                    # (m, 3) radiance
    dw = 4 * np.pi / w_.shape[0]
    for n in ([0, 0, 1.0], [0.6, -0.48, 0.64], [-1.0, 0, 0]):
        n = np.asarray(n)
        E = (L * np.maximum(w_ @ n, 0)[:, None]).sum(0) * dw
        np.testing.assert_allclose(sh_irradiance(c, n), E, rtol=0, atol=2e-3 * np.abs(E).max())


class _Level:
    """A 1 x 2 BTF level: diffuse only (both slots empty)."""

    def __init__(self):
        self.rho_d = np.full((1, 2, 3), 0.5)
        self.diffuse_length = np.ones((1, 2))
        self.diffuse_normal = np.array([[[0, 0, 1.0], [0.6, 0, 0.8]]])
        self.weight = np.zeros((1, 2, 2))
        self.slope_mean = np.zeros((1, 2, 2, 2))
        self.sigma = np.full((1, 2, 2, 2), 0.2)
        self.psi = np.zeros((1, 2, 2))
        self.rho_s = np.zeros((1, 2, 2, 3))


def test_total_diffuse_is_clamped_as_a_whole():
    lights = [Light(np.array([0, 0, 1.0]), np.array([1.0, 1.0, 1.0]))]
    sh = np.zeros((9, 3))
    sh[3] = -2.0                                                 # irradiance -2.05 n.x
    L = level_radiance(_Level(), "paper", [0, 0, 1.0], lights, sh9=sh)
    assert np.allclose(L[0, 0], 0.5 * 1.0 / np.pi)               # n.x = 0: the SH adds nothing
    assert np.allclose(L[0, 1], 0.0)                             # 0.8 - 1.23 < 0: clamped to 0
    sh[3] = -0.5                                                 # 0.8 - 0.307 > 0: lights + SH
    L = level_radiance(_Level(), "paper", [0, 0, 1.0], lights, sh9=sh)
    np.testing.assert_allclose(L[0, 1], 0.5 * (0.8 - 2 * 0.511664 * 0.5 * 0.6) / np.pi)
