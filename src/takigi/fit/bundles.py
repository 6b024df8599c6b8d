"""The argument bundles of the fit: what travels together between its steps and into its
compiled kernels.

All are module-level NamedTuples, so numba takes them as kernel arguments (typed by their
members, each member specialised as a plain argument would be; `cache=True` keys on the
class) and Python reads them by name. The kernels' scratch bundles are built inside the
kernels from the same classes.

- `Observations`: a tile's (or a subset's) observations y and weights w.
- `Lights`: the fitted (or held-out) light, view and half-vector directions.
- `ModelConfig`: which model and which of its terms (`model_config` builds one with the
  member types the kernels are compiled for).
- `LightRows`: the lights as the fast paths' structure-of-arrays rows (`kernel.light_rows`).
- `TexelFits`: per-texel LM results (geometry, colour, cost, iterations, status,
  diagnostics), written in place by the LM kernels and by each refit.
- `LMSetup`: what every LM call of one tile's fit shares (lights, model configuration,
  iteration cap).
- `PreparedTile`: a tile's observations as its preparation writes them for the kernels
  (fitted and held-out values and weights, validity, flags, per-texel counts and sums).
- `InitLights`: the per-light constants of the compiled initialisation (`init.init_light_constants`).
- `InitStarts`: the initialisation's per-texel results (starting geometry, lobe found,
  second start).

Stores made directly in a numba `prange` body into arrays taken from a tuple argument
(or unpacked from one) can be lost under numba 0.68; the stores of a function the body
calls land. The parallel kernels taking these bundles therefore write their members only
in the functions their loop bodies call (`kernel._reference_texel`, `core._prepare_row`,
`init._init_texel`); tests/fit hold each kernel to its reference.
"""

from __future__ import annotations

from types import ModuleType
from typing import NamedTuple

import numpy as np


class Observations(NamedTuple):
    """Observations y and weights w = 1 / (variance + floor^2), float32: planar
    (P, 3, L) = (texel, channel, light) for the fast kernels (core.to_planar), (P, L, 3)
    for the reference kernels (`kernel.lm_tile_reference`)."""

    y: np.ndarray
    w: np.ndarray


class Lights(NamedTuple):
    """Unit directions per light, each (L, 3): light l, view v, half vector h = normalize(l + v)."""

    l: np.ndarray
    v: np.ndarray
    h: np.ndarray


def _readonly(a) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.flags.writeable:
        a = a.view()
        a.setflags(write=False)
    return a


def kernel_lights(lights: Lights) -> Lights:
    """`lights` as the fit's own are (fitlights.FitLights: C-contiguous float64, read-only),
    views where they already are float64 and contiguous. numba compiles a kernel anew for
    each combination of argument types, and read-only-ness is part of an array's type: a
    caller's writable lights would compile the whole LM a second time."""
    if all(isinstance(a, np.ndarray) and not a.flags.writeable and a.flags.c_contiguous and a.dtype == np.float64
           for a in lights):
        return lights
    return Lights(*(_readonly(a) for a in lights))


class ModelConfig(NamedTuple):
    """The reflectance model and its options, as the kernels read them."""

    model_id: int        # takigi.models.paper (0) or beckmann (1): the module's MODEL_ID
    shadowing: float     # 1.0: the Smith masking-shadowing term on, 0.0 off
    fresnel: float       # 1.0: Schlick's Fresnel term on, 0.0 off
    const_view: bool     # one view direction for every light (a fixed camera)


def model_config(model_id, shadowing, fresnel, const_view) -> ModelConfig:
    """A ModelConfig with the member types the kernels are compiled for (int, float, float,
    bool), whatever numeric types the caller has."""
    return ModelConfig(int(model_id), float(shadowing), float(fresnel), bool(const_view))


class LightRows(NamedTuple):
    """The lights as the fast paths read them (`kernel.light_rows`): gs (9, L) float64 rows
    l, v, h (geometry.light_soa order), gs32 its float32 copy, zmin (L,) the running
    minimum of the lights' z (`kernel.light_zmin`: the rows skip the Smith term on the
    leading lights, where it is 1)."""

    gs: np.ndarray
    gs32: np.ndarray
    zmin: np.ndarray


class TexelFits(NamedTuple):
    """LM results of n texels, written in place: geometry theta (n, 5K) (per lobe a, b, psi,
    log sigma_x, log sigma_y; in: the start), colour rho (single lobe: (n, 6) = rho_d RGB,
    rho_s RGB; K lobes: (n, 3, K + 1) = per channel rho_d, rho_s,1..K), cost (n,) =
    1/2 sum w r^2, iterations (n,) int64, status (n,) int64 (kernel.STATUS_*), diag (n, 2) =
    (sum (R - y)^2, sum y^2) over the fitted lights."""

    theta: np.ndarray
    rho: np.ndarray
    cost: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    diag: np.ndarray

    @classmethod
    def zeros(cls, n: int, theta: np.ndarray, rho_shape=(6,)) -> "TexelFits":
        """Results to be filled for n texels starting from theta, which is kept, not copied."""
        return cls(theta, np.zeros((n,) + tuple(rho_shape)), np.zeros(n), np.zeros(n, np.int64),
                   np.zeros(n, np.int64), np.zeros((n, 2)))

    def replace(self, idx, theta, rho, cost, status, diag, iterations):
        """Texels idx take a refit's result; its iterations add to theirs."""
        self.theta[idx], self.rho[idx], self.cost[idx] = theta, rho, cost
        self.status[idx], self.diag[idx] = status, diag
        self.iterations[idx] += iterations


class LMSetup(NamedTuple):
    """What every LM call of one tile's fit shares."""

    lights: Lights        # the fitted lights, in the fit's order (fitlights.fit_order)
    model: ModuleType     # takigi.models.beckmann or takigi.models.paper
    config: ModelConfig   # the model's MODEL_ID and options
    max_iter: int         # the single-lobe LM's iteration cap

    @classmethod
    def of(cls, l, v, h, model, shadowing, fresnel, const_view, max_iter) -> "LMSetup":
        return cls(Lights(l, v, h), model, model_config(model.MODEL_ID, shadowing, fresnel, const_view),
                   int(max_iter))

    @property
    def l(self):
        return self.lights.l

    @property
    def h(self):
        return self.lights.h


class PreparedTile(NamedTuple):
    """A tile as its preparation writes it (`core._prepare_tile_rows`; P texels): y, w
    (P, 3, Lu) float32 planar, the fitted lights' observations and weights (`fitted`: as
    Observations); yh, wh (P, Lh, 3) float32, the held-out lights' (`held`); valid (P, Lu)
    bool = all three channels of a fitted light usable; flags (P,) uint16 (core.FLAG_NAN |
    FLAG_NEGATIVE); stats (P, 5) float64 = (lights with all channels usable, usable
    observations, sum y^2, sum y^2 / var, max y) over the fitted lights. Flat (no nested
    bundle): a numba parallel region takes a tuple of arrays, not a tuple of tuples."""

    y: np.ndarray
    w: np.ndarray
    yh: np.ndarray
    wh: np.ndarray
    valid: np.ndarray
    flags: np.ndarray
    stats: np.ndarray

    @property
    def fitted(self) -> Observations:
        return Observations(self.y, self.w)

    @property
    def held(self) -> Observations:
        return Observations(self.yh, self.wh)


class InitLights(NamedTuple):
    """The per-light inputs of the compiled initialisation, float32 (`init.init_light_constants`):
    lcols (3, L) the light directions as three contiguous columns, sxh, syh (L,) the half
    vectors' slopes, area (L,) the slope-space area of each light's cell, conv (L,) the
    model's half-vector conversion factor."""

    lcols: np.ndarray
    sxh: np.ndarray
    syh: np.ndarray
    area: np.ndarray
    conv: np.ndarray


class InitStarts(NamedTuple):
    """The initialisation's results for P texels, written in place: theta (P, 5) the starting
    geometry (a, b, psi, log sigma_x, log sigma_y), has_lobe (P,) bool whether a specular
    lobe stood out, theta_alt (P, 5) the weak lobe's moments as a second start (rows of NaN:
    none)."""

    theta: np.ndarray
    has_lobe: np.ndarray
    theta_alt: np.ndarray
