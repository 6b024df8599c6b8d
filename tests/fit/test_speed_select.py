"""The initialisation's in-place selection (init._select, branch-free quickselect) against
np.partition: the same order statistic and the partition invariant, on random data, many
ties, sorted, reversed and all-equal arrays (the cases where a naive Lomuto quickselect
turns quadratic or wrong)."""

import numpy as np
import pytest

from takigi.fit.init import _select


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


def test_select_nested_as_the_initialisation_uses_it():
    # the 50th percentile, then the 10th among the values at or below it (init._init_texel)
    rng = np.random.default_rng(5)
    x = rng.exponential(size=1800)
    n = len(x)
    k50, k10 = int(np.floor(0.5 * (n - 1))), int(np.floor(0.1 * (n - 1)))
    a = x.copy()
    hi = _select(a, n, k50)
    lo = _select(a, k50 + 1, k10)
    assert hi == np.partition(x, k50)[k50] and lo == np.partition(x, k10)[k10]
