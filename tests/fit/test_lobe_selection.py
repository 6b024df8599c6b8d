"""Lobe selection with the defaults (issue 23, item 1): `fit(from_arrays(obs, lights))` adds the
lobes the data support, with no variance, the right one, or one 10x off either way.

Data: takigi.fit.offmodel, texels of 1, 2 and 3 beckmann lobes (a third each) on the OGM
protocol, 1 % relative noise; once as the model's own lobes (the true lobe count is then
well defined), once with a shadowing factor and a sheen the model lacks (docs/fit.md, "Noise
level and lobe selection", measured rates)."""

import numpy as np
import pytest

from takigi.capture import from_arrays
from takigi.fit import fit
from takigi.fit import offmodel as om
from takigi.fit.synthetic import ogm_light_dirs

LD = ogm_light_dirs()


def _data(off_model, seed=1, shape=(6, 6)):
    rng = np.random.default_rng(seed)
    p = om.parameters(shape, rng)
    obs, var, _ = om.render(p, LD, rng=rng, off_model=off_model)
    return p["lobes"], obs, var


VARIANCES = {"none": lambda v: None, "right": lambda v: v, "10x too small": lambda v: v / 10,
             "10x too large": lambda v: v * 10}


@pytest.fixture(scope="module")
def model_lobes():
    return _data(off_model=False)


@pytest.mark.parametrize("case", list(VARIANCES))
def test_true_lobe_counts_are_found_whatever_the_variance(model_lobes, case):
    K, obs, var = model_lobes
    mat = fit(from_arrays(obs, LD, variance=VARIANCES[case](var)), holdout=0.2, quiet=True)
    lc = mat.lobe_count()
    # measured 36 / 36 without a variance, 35 / 36 with one (a 2-lobe texel given 3)
    assert (lc == K).mean() >= 0.9, (case, [[int(((K == a) & (lc == b)).sum()) for b in (1, 2, 3)] for a in (1, 2, 3)])
    assert mat.metadata["summary"]["holdout"]["relative_rmse"] < 0.02


def test_without_variance_the_multi_lobe_fit_is_on_and_as_good_as_a_small_constant_variance():
    """Off-model texels: the default call adds lobes (the unit-variance fit that trusted its
    'variance' added one, measured: held-out 33 %), and relights held-out lights at least as well as
    the same fit given a small constant variance (the workaround the issue measured)."""
    K, obs, var = _data(off_model=True)
    default = fit(from_arrays(obs, LD), holdout=0.2, quiet=True)
    const = fit(from_arrays(obs, LD, variance=np.full_like(var, 1e-6)), holdout=0.2, quiet=True, noise="given")
    trusted = fit(from_arrays(obs, LD), holdout=0.2, quiet=True, noise="given")
    e = {k: m.metadata["summary"]["holdout"]["relative_rmse"] for k, m in
         (("default", default), ("const", const), ("trusted", trusted))}
    lc = default.lobe_count()
    assert e["default"] <= 1.02 * e["const"] and e["default"] < 0.025, e
    assert e["trusted"] > 0.2 and (trusted.lobe_count() > 1).mean() < 0.1
    # not the true count everywhere (an extra lobe may take up the shadowing or the sheen
    # where it predicts held-out lights better), but no 3-lobe texel left with one lobe
    assert (lc == K).mean() >= 0.75 and not np.any((K == 3) & (lc == 1))
    assert default.metadata["summary"]["noise"]["recalibrated_fraction"] == 1.0
