"""The constants of one fit's lights, computed once per fit and shared by all its tiles
(the measurement's light directions; not a rendering light set, takigi.lighting.lightset).

Every tile of a fit sees the same light and view directions and the same fitted / held-out
split, so everything that depends on those alone (the fitted lights' half vectors, their
solid angles, the initialisation's per-light columns, the light-spacing floor of the lobe
width, whether the camera is fixed) is worked out here once, by `fit`, and handed to each
`core.fit_tile` call. A tile's fit is then a pure function of its observations and this
object, which is what a Dask worker needs (the object is small: ~20 arrays of L values).

Recomputing these per tile cost ~0.3 ms of serial Python per 32 x 32 tile (boolean row
selections of (L, 3) arrays, norms, the digests of the memoised constants), and building
the set ~0.6 ms per fit, ~1 % and ~1 % of a one-tile fit on two cores (line_profiler).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takigi.fit import extra_lobes
from takigi.fit.bundles import InitLights
from takigi.fit.init import init_light_constants, light_solid_angles


MAX_CACHED = 16     # light sets kept by `cached` (a process rarely fits more than a few protocols)
_CACHE: dict = {}


def cached(key, light_dirs, view_dirs, use, model_name: str) -> "FitLights":
    """FitLights.build, kept per key: the caller's digest of exactly what the light set is
    built from (core.fit keys it by the directions' digest it computes for its settings, the
    fitted-light mask and the model), so that repeated fits of one protocol build it once."""
    key = (key, np.asarray(use, np.bool_).tobytes(), model_name)
    if key not in _CACHE:
        if len(_CACHE) >= MAX_CACHED:
            _CACHE.clear()
        _CACHE[key] = FitLights.build(light_dirs, view_dirs, use, model_name)
    return _CACHE[key]


def fit_order(light_dirs, use):
    """The indices of the fitted lights (use True) in the order the fit works in: by falling
    z, ties in capture order (a stable sort; the OGM protocol's theta-major order is already
    so). The mixed LM's rows skip the Smith term on the leading lights, those near enough the
    zenith that G1(l) = 1 (beckmann._fixed_view_grad_loop), so the near-zenith lights come
    first. Every other part of a fit is a sum over lights, indifferent to their order."""
    idx = np.flatnonzero(use)
    return idx[np.argsort(-np.asarray(light_dirs, np.float64)[idx, 2], kind="stable")]


@dataclass(frozen=True, eq=False)
class FitLights:
    """One fit's per-light constants (read-only arrays; build with `FitLights.build`).

    use_idx, hold_idx: indices of the fitted lights (in the fit's order, `fit_order`) and of
    the held-out ones; l, v, h (Lu, 3): the fitted
    lights' light, view and half vectors (C order, float64); l_hold, v_hold, h_hold: the
    held-out ones'; omega (Lu,): the fitted lights' solid angles (init.light_solid_angles);
    const_view: every view direction is the same (the OGM's fixed camera); log_sigma_floor:
    log of extra_lobes.sigma_floor(h); init: init.init_light_constants for the model (bundles.InitLights)."""

    use_idx: np.ndarray
    hold_idx: np.ndarray
    l: np.ndarray
    v: np.ndarray
    h: np.ndarray
    l_hold: np.ndarray
    v_hold: np.ndarray
    h_hold: np.ndarray
    omega: np.ndarray
    const_view: bool
    log_sigma_floor: float
    init: InitLights

    @classmethod
    def build(cls, light_dirs, view_dirs, use, model_name: str) -> "FitLights":
        """From (L, 3) light and view directions, the fitted-light mask `use` (L,) bool (the
        rest are held out) and the model's name."""
        ld = np.ascontiguousarray(light_dirs, dtype=np.float64)
        vd = np.ascontiguousarray(view_dirs, dtype=np.float64)
        use = np.asarray(use, dtype=np.bool_)
        hd = ld + vd
        hd /= np.linalg.norm(hd, axis=1, keepdims=True)
        use_idx, hold_idx = fit_order(ld, use), np.flatnonzero(~use)
        l, v, h = (np.ascontiguousarray(a[use_idx]) for a in (ld, vd, hd))
        omega = light_solid_angles(l)
        arrays = dict(use_idx=use_idx, hold_idx=hold_idx, l=l, v=v, h=h, l_hold=np.ascontiguousarray(ld[hold_idx]),
                      v_hold=np.ascontiguousarray(vd[hold_idx]), h_hold=np.ascontiguousarray(hd[hold_idx]),
                      omega=omega)
        init = init_light_constants(l, v, omega, model_name)
        for a in (*arrays.values(), *init):
            if isinstance(a, np.ndarray) and a.flags.writeable:
                a.setflags(write=False)
        return cls(**arrays, const_view=bool(np.all(vd == vd[0])),
                   log_sigma_floor=float(np.log(extra_lobes.sigma_floor(h))), init=init)
