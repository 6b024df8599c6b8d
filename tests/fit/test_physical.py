"""takigi.fit.physical: non-physical lobes (mass above 2 mirrors, non-finite) flagged and
dropped, physical ones and empty slots left alone."""

import numpy as np

from takigi.fit.physical import MAX_MASS, drop_nonphysical, nonphysical_lobes
from takigi.material import ExtraLobes, Material


def _material(h=2, w=3):
    one = lambda *s: np.ones((h, w) + s, np.float32)  # noqa: E731
    normal = np.zeros((h, w, 3), np.float32)
    normal[..., 2] = 1
    mat = Material(rho_d=0.3 * one(3), rho_s=0.9 * one(3), normal=normal, psi=0 * one(), sigma_x=0.1 * one(),
                   sigma_y=0.2 * one())
    mat.extra_lobes = ExtraLobes(rho_s=0.5 * np.ones((1, h, w, 3), np.float32), normal=normal[None].copy(),
                                 psi=np.zeros((1, h, w), np.float32), sigma_x=0.1 * np.ones((1, h, w), np.float32),
                                 sigma_y=0.1 * np.ones((1, h, w), np.float32))
    return mat


def test_flags_only_the_implausible_lobes():
    mat = _material()
    mat.rho_s[0, 1] = 1e14                        # the reduced protocols' lobe
    mat.extra_lobes.rho_s[0, 1, 2] = [2.5, 2.5, 2.5]   # luminance 2.5 > 2 mirrors
    mat.extra_lobes.rho_s[0, 0, 0] = 0.0          # an empty slot is never flagged
    mat.extra_lobes.sigma_x[0, 1, 0] = np.nan
    mat.rho_s[1, 0] = [MAX_MASS, MAX_MASS, MAX_MASS]   # at the bound: kept
    bad = nonphysical_lobes(mat)
    want = np.zeros((2, 2, 3), bool)
    want[0, 0, 1] = True
    want[1, 1, 2] = want[1, 1, 0] = True
    np.testing.assert_array_equal(bad, want)


def test_drop_empties_the_flagged_lobes_and_copies():
    mat = _material()
    mat.rho_s[0, 1] = 1e14
    mat.extra_lobes.rho_s[0, 1, 2] = 9.0
    clean, dropped = drop_nonphysical(mat)
    assert dropped.sum() == 2 and not nonphysical_lobes(clean).any()
    assert np.all(clean.rho_s[0, 1] == 0) and np.all(clean.rho_d[0, 1] == mat.rho_d[0, 1])
    assert clean.lobe_count()[1, 2] == 1 and mat.lobe_count()[1, 2] == 2   # the slot emptied, the input intact
    assert mat.rho_s[0, 1, 0] == 1e14
    untouched = _material()
    same, none = drop_nonphysical(untouched)
    assert same is untouched and not none.any()



def test_fit_drops_nonphysical_lobes(monkeypatch):
    """takigi.fit.core.fit passes its material through drop_nonphysical before returning or
    writing it, and counts the dropped lobes in the summary."""
    import takigi.fit.core as core
    from takigi.capture.observations import from_arrays
    from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render

    lights = ogm_light_dirs(15.0, 30.0)
    gt = random_parameters((4, 4), np.random.default_rng(3))
    cap = render(gt, lights, rng=np.random.default_rng(3))
    seen = {}

    def implausible(mat):                      # pretend texel (1, 2)'s primary lobe is a 1e14 one
        mat.rho_s[1, 2] = 1e14
        out, bad = drop_nonphysical(mat)
        seen["bad"] = bad
        return out, bad
    monkeypatch.setattr(core, "drop_nonphysical", implausible)
    mat = core.fit(from_arrays(cap.observations, lights, variance=cap.variance), tile=4, quiet=True)
    assert seen["bad"][0, 1, 2] and np.all(mat.rho_s[1, 2] == 0)
    assert mat.metadata["summary"]["nonphysical_lobes_dropped"] == int(seen["bad"].sum()) >= 1
