"""Per-light-set constants (takigi.fit.memo): cached by content, equal to a fresh computation,
read-only, and distinct for distinct light sets."""

import numpy as np
import pytest

from takigi.fit import extra_lobes
from takigi.fit.init import light_solid_angles
from takigi.fit.memo import per_light_set
from takigi.fit.synthetic import ogm_light_dirs


def test_cached_by_content_and_read_only():
    calls = []

    @per_light_set
    def f(d):
        calls.append(1)
        return d.sum(axis=1)

    a = ogm_light_dirs(theta_step=9.0, phi_step=30.0)
    r1 = f(a)
    r2 = f(a.copy())                       # same content, another array: cached
    assert len(calls) == 1 and r1 is r2
    with pytest.raises(ValueError):
        r1[0] = 5.0                         # nobody can change what the next caller gets
    b = a.copy()
    b[0, 0] += 1e-12                        # one bit of difference is another light set
    f(b)
    assert len(calls) == 2
    f.cache_clear()
    f(a)
    assert len(calls) == 3


def test_memoised_constants_equal_fresh_computation():
    ld = ogm_light_dirs(theta_step=6.0, phi_step=10.0)
    om = light_solid_angles(ld)
    np.testing.assert_array_equal(om, light_solid_angles.__wrapped__(np.ascontiguousarray(ld)))
    h = (ld + [0, 0, 1.0]) / np.linalg.norm(ld + [0, 0, 1.0], axis=1, keepdims=True)
    assert extra_lobes.sigma_floor(h) == extra_lobes.sigma_floor.__wrapped__(h)
    assert light_solid_angles(ld[::2]).shape == (len(ld[::2]),)
