"""The argument bundles of one tile's fit: what its LM calls share, and the per-texel
results its steps update.

`core._fit_tile` builds one `LMSetup` (the fitted lights and the model configuration) and
one `TexelFits` (the single-lobe fit of its P texels); the steps after the first LM (the
multi-start, the needle refits, the extra lobes) take those two instead of a dozen
positional arrays and flags. The compiled kernels keep their array arguments (numba
specialises on each): the Python steps unpack the bundles at the kernel call.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import NamedTuple

import numpy as np


class LMSetup(NamedTuple):
    """What every LM call of one tile's fit shares."""

    l: np.ndarray         # (L, 3) fitted light directions, in the fit's order (fitlights.fit_order)
    v: np.ndarray         # (L, 3) view directions
    h: np.ndarray         # (L, 3) half vectors normalize(l + v)
    model: ModuleType     # takigi.models.beckmann or takigi.models.paper (its MODEL_ID)
    shadowing: float      # 1.0: the Smith masking-shadowing term on (the kernels' opt_g)
    fresnel: float        # 1.0: the Fresnel term on (the kernels' opt_f)
    const_view: bool      # one camera direction for every light (a fixed camera)
    max_iter: int         # the single-lobe LM's iteration cap

    @property
    def model_id(self) -> int:
        return self.model.MODEL_ID


@dataclass
class TexelFits:
    """The single-lobe fit of P texels: geometry theta (P, 5) = (a, b, psi, log sigma_x,
    log sigma_y), colour rho (P, 6) = (rho_d RGB, rho_s RGB), cost (P,) = 1/2 sum w r^2,
    iterations (P,) summed over every LM run, status (P,) (kernel.STATUS_*), diag (P, 2) =
    (sum (R - y)^2, sum y^2) over the fitted lights."""

    theta: np.ndarray
    rho: np.ndarray
    cost: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    diag: np.ndarray

    @classmethod
    def zeros(cls, P: int, theta: np.ndarray) -> "TexelFits":
        """Results to be filled for P texels starting from theta (P, 5), which is kept, not copied."""
        return cls(theta, np.zeros((P, 6)), np.zeros(P), np.zeros(P, np.int64), np.zeros(P, np.int64),
                   np.zeros((P, 2)))

    def replace(self, idx, theta, rho, cost, status, diag, iterations):
        """Texels idx take a refit's result (rho (n, 6)); its iterations add to theirs."""
        self.theta[idx], self.rho[idx], self.cost[idx] = theta, rho, cost
        self.status[idx], self.diag[idx] = status, diag
        self.iterations[idx] += iterations
