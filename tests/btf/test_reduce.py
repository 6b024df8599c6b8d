"""Mixture reduction: the numba kernel against the plain reference, K = 1 = moment matching,
and the EM properties (recovers separated clusters, never worse than its Runnalls start)."""

import numpy as np
import pytest

from takigi.btf.reduce import _reduce_texel, reduce_level, reduce_mixture_reference


def _random_mixture(rng, n):
    w = rng.uniform(0.1, 1.0, n)
    mu = rng.normal(size=(n, 2)) * 0.4
    A = rng.normal(size=(n, 2, 2)) * 0.1
    cov = A @ np.swapaxes(A, 1, 2) + np.eye(2) * 1e-3
    mass = w[:, None] * rng.uniform(0.5, 1.5, (n, 3))
    return w, mu, cov, mass


def _kernel(w, mu, cov, mass, K, iterations=20):
    n = len(w)
    pk = np.stack([cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]], -1)
    om, oc, oms, ow = np.zeros((K, 2)), np.zeros((K, 3)), np.zeros((K, 3)), np.zeros(K)
    s = lambda *shape: np.zeros(shape)  # noqa: E731
    _reduce_texel(n, w.copy(), mu.copy(), pk.copy(), mass.copy(), K, iterations, om, oc, oms, ow,
                  s(n), s(n, 2), s(n, 3), s(n, 3), np.zeros(n, np.int64), np.zeros(n, np.bool_), s(2), s(3))
    full = np.stack([np.stack([oc[:, 0], oc[:, 1]], -1), np.stack([oc[:, 1], oc[:, 2]], -1)], -2)
    return ow, om, full, oms


@pytest.mark.parametrize("K", [1, 2, 3, 4])
def test_kernel_matches_reference(K):
    rng = np.random.default_rng(K)
    for trial in range(40):
        n = int(rng.integers(1, 4 * K + 1))
        w, mu, cov, mass = _random_mixture(rng, n)
        a = _kernel(w, mu, cov, mass, K)
        b = reduce_mixture_reference(w, mu, cov, mass, K)
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12)


def test_k1_is_moment_matching():
    rng = np.random.default_rng(5)
    w, mu, cov, mass = _random_mixture(rng, 8)
    ow, om, oc, oms = _kernel(w, mu, cov, mass, 1)
    W = w.sum()
    m = (w[:, None] * mu).sum(0) / W
    d = mu - m
    S = (w[:, None, None] * (cov + d[:, :, None] * d[:, None, :])).sum(0) / W
    np.testing.assert_allclose(om[0], m, atol=1e-13)
    np.testing.assert_allclose(oc[0], S, atol=1e-13)
    np.testing.assert_allclose(oms[0], mass.sum(0), atol=1e-13)
    assert ow[0] == pytest.approx(mass.sum(0) @ [0.2126, 0.7152, 0.0722])


def test_two_separated_clusters_are_recovered():
    rng = np.random.default_rng(2)
    centres = np.array([[0.35, 0.0], [-0.35, 0.05]])
    lab = np.array([0, 1, 0, 1, 1, 0, 0, 1])
    mu = centres[lab] + rng.normal(size=(8, 2)) * 0.01
    cov = np.tile(np.diag([0.003, 0.006]), (8, 1, 1))
    w = rng.uniform(0.5, 1.0, 8)
    ow, om, oc, oms = _kernel(w, mu, cov, w[:, None] * np.ones(3), 2)
    got = om[np.argsort(om[:, 0])]
    for c, want in zip(got, centres[np.argsort(centres[:, 0])]):
        assert np.linalg.norm(c - want) < 0.02
    # mass of each output = the total mass of its cluster
    for j in range(2):
        members = lab == (0 if om[j, 0] > 0 else 1)
        assert oms[j, 0] == pytest.approx(w[members].sum(), rel=1e-12)


def _objective(w, mu, cov, out_m, out_c, out_w):
    tot = 0.0
    for i in range(len(w)):
        best = np.inf
        for j in range(len(out_w)):
            if out_w[j] <= 0:
                continue
            gi = np.linalg.inv(out_c[j])
            d = out_m[j] - mu[i]
            kl = 0.5 * (np.trace(gi @ cov[i]) + d @ gi @ d - 2 + np.log(np.linalg.det(out_c[j]) / np.linalg.det(cov[i])))
            best = min(best, kl)
        tot += w[i] * best
    return tot


def test_em_never_worse_than_its_runnalls_start():
    rng = np.random.default_rng(9)
    worse = 0
    better = 0
    for trial in range(60):
        w, mu, cov, mass = _random_mixture(rng, 8)
        init = _kernel(w, mu, cov, mass, 2, iterations=0)
        final = _kernel(w, mu, cov, mass, 2, iterations=20)
        a = _objective(w, mu, cov, init[1], init[2], init[0])
        b = _objective(w, mu, cov, final[1], final[2], final[0])
        worse += b > a + 1e-9
        better += b < a - 1e-9
    assert worse == 0
    assert better > 0     # EM does improve on the greedy start for some mixtures


def test_reduce_level_wraps_and_conserves_mass():
    rng = np.random.default_rng(3)
    H, W, K = 5, 3, 2
    mean = rng.normal(size=(H, W, K, 2)) * 0.2
    cov = np.zeros((H, W, K, 3))
    cov[..., 0] = 0.01
    cov[..., 2] = 0.02
    mass = rng.uniform(0.1, 1, (H, W, K, 3))
    H2, W2 = 3, 2
    om, oc, oms, ow = np.zeros((H2, W2, K, 2)), np.zeros((H2, W2, K, 3)), np.zeros((H2, W2, K, 3)), np.zeros((H2, W2, K))
    reduce_level(mean, cov, mass, K, 20, om, oc, oms, ow)
    for py in range(H2):
        for px in range(W2):
            ys = [(2 * py) % H, (2 * py + 1) % H]
            xs = [(2 * px) % W, (2 * px + 1) % W]
            want = sum(mass[y, x].sum(0) for y in ys for x in xs) / 4
            np.testing.assert_allclose(oms[py, px].sum(0), want, rtol=1e-12)
