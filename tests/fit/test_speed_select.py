"""The initialisation's selections against np.partition: init._select (in-place,
branch-free quickselect) and init._select_pair (histogram-narrowed, two ranks at once,
+inf entries left out): the same order statistic, on random data, many ties, sorted,
reversed and all-equal arrays, mixed signs, values spanning many octaves, and the
+inf padding the initialisation uses for lights outside a step's set."""

import numpy as np
import pytest

from takigi.fit.init import _scratch, _select, _select_pair


def _cases():
    rng = np.random.default_rng(4)
    yield rng.normal(size=1001)
    yield rng.integers(0, 5, size=700).astype(np.float64)        # many ties
    yield np.sort(rng.uniform(size=513))
    yield np.sort(rng.uniform(size=513))[::-1].copy()
    yield np.full(2000, 0.25)
    yield np.array([3.0])
    yield np.array([2.0, 1.0])


@pytest.mark.parametrize("i", range(7))
def test_select_matches_partition(i):
    a0 = list(_cases())[i]
    n = len(a0)
    for k in sorted({0, n // 10, (n - 1) // 2, n - 1}):
        a = np.concatenate([a0, [np.nan, np.nan]])                 # only a[:n] is looked at
        v = _select(a, n, k)
        assert v == np.partition(a0, k)[k]
        assert a[k] == v
        assert np.all(a[:k] <= v) and np.all(a[k + 1:n] >= v)
        np.testing.assert_array_equal(np.sort(a[:n]), np.sort(a0))  # a permutation
        assert np.isnan(a[n:]).all()


def test_select_nested_as_the_initialisation_used_it():
    # the 50th percentile, then the 10th among the values at or below it
    rng = np.random.default_rng(5)
    x = rng.exponential(size=1800)
    n = len(x)
    k50, k10 = int(np.floor(0.5 * (n - 1))), int(np.floor(0.1 * (n - 1)))
    a = x.copy()
    hi = _select(a, n, k50)
    lo = _select(a, k50 + 1, k10)
    assert hi == np.partition(x, k50)[k50] and lo == np.partition(x, k10)[k10]


def _pair_cases():
    rng = np.random.default_rng(6)
    yield from _cases()
    yield rng.exponential(size=2160) * 1e-3                       # |residual|-like
    yield np.concatenate([rng.normal(0.3, 0.05, 1800), rng.uniform(2, 50, 72)])   # specular outliers
    yield rng.normal(0.0, 1e-4, size=1500)                        # straddles zero: both signs
    yield 10.0 ** rng.uniform(-30, 30, size=1200)                 # 200 octaves
    yield np.concatenate([np.zeros(300), -np.zeros(300), rng.uniform(size=300)])  # +-0
    yield np.round(rng.normal(size=2160), 1)                      # ties across buckets
    yield np.array([1e300, -1e300, 0.0, 5e-324])                  # float32 over/underflow
    yield rng.normal(size=5) + 1e6                                # nearly equal


@pytest.mark.parametrize("i", range(15))
@pytest.mark.parametrize("pad", [0, 333])
def test_select_pair_matches_partition(i, pad):
    a0 = list(_pair_cases())[i]
    n = len(a0)
    rng = np.random.default_rng(i)
    v = np.concatenate([a0, np.full(pad, np.inf)])
    rng.shuffle(v)                                                # +inf entries anywhere
    v0 = v.copy()
    s = _scratch(len(v))
    ks = sorted({0, n // 10, (n - 1) // 2, (n - 1) * 9 // 10, n - 1})
    for k1 in ks:
        for k2 in ks:
            if k2 < k1:
                continue
            r1, r2 = _select_pair(v, len(v), k1, k2, s)
            assert r1 == np.partition(a0, k1)[k1] and r2 == np.partition(a0, k2)[k2], (k1, k2)
    np.testing.assert_array_equal(v, v0)                          # v is not changed


def test_select_pair_on_random_texel_like_data():
    # many draws of the initialisation's two percentiles and medians, against np.partition
    rng = np.random.default_rng(7)
    s = _scratch(2160)
    for t in range(200):
        n = int(rng.integers(1, 2160))
        x = rng.lognormal(rng.normal(), rng.uniform(0.1, 3.0), size=n) * rng.choice([1.0, -1.0], p=[0.9, 0.1])
        v = np.full(2160, np.inf)
        v[rng.choice(2160, n, replace=False)] = x
        k10, k50 = int(np.floor(0.1 * (n - 1))), int(np.floor(0.5 * (n - 1)))
        lo, hi = _select_pair(v, 2160, k10, k50, s)
        assert lo == np.partition(x, k10)[k10] and hi == np.partition(x, k50)[k50]
