"""Camera response: code value z -> linear exposure x in [0, 1] (fraction of saturation).

- "linear": x = (z - black) / (white - black) (RAW, 16-bit linear TIFF/PNG, EXR as given);
- "srgb": the inverse sRGB transfer curve (IEC 61966-2-1) of z / 255;
- "recover": Debevec & Malik, "Recovering high dynamic range radiance maps from
  photographs", SIGGRAPH 1997: per channel, the log inverse response g(z) = ln x(z) and the
  log irradiances ln E_i of sampled pixels solve, in least squares,

      w(z_ij) [g(z_ij) - ln E_i - ln t_j] = 0,   lambda w(z) g''(z) = 0,   g(z_mid) = 0

  with the hat weight w(z) = min(z - z_min, z_max - z) + 1 (their eq. 3 and section 2.1).
  Pixels are sampled across many light directions (stacks), so the samples span the range.
  takigi then rescales g so that x(255) = 1 and makes the curve monotone.
"""

from __future__ import annotations

import numpy as np


def srgb_to_linear(v):
    """Inverse sRGB transfer (IEC 61966-2-1), v in [0, 1]."""
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x):
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def srgb_table(levels: int = 256) -> np.ndarray:
    """(levels, 3) linear value of each 8-bit code."""
    x = srgb_to_linear(np.arange(levels) / (levels - 1))
    return np.repeat(x[:, None], 3, axis=1)


# Above this many code values (16-bit: 65,536) the curve is solved at knots instead of
# at every code: a levels x levels system would not fit in memory (34 GB at 16 bits).
MAX_KNOTS = 1024


def response_knots(levels: int, dense: int = 64, ratio: float = 1.01) -> np.ndarray:
    """Code values at which g is solved: every code up to MAX_KNOTS levels; else every code
    below `dense`, then codes growing by `ratio` (g = ln x is ~linear in ln z for a
    gamma-like curve, so geometric spacing keeps the linear interpolation of g within
    ~(ratio - 1)^2 / 8 of it), and the top code."""
    if levels <= MAX_KNOTS:
        return np.arange(levels, dtype=np.float64)
    n = int(np.ceil(np.log((levels - 1) / dense) / np.log(ratio)))
    hi = np.round(dense * ratio ** np.arange(1, n + 1))
    pos = np.unique(np.concatenate([np.arange(dense), hi[hi < levels - 1], [levels - 1]]))
    return pos.astype(np.float64)


def recover_debevec(samples: np.ndarray, exposures_s: np.ndarray, smoothness: float = 20.0,
                    levels: int = 256, reweight: bool = True, full_well_e: float = 20000.0,
                    read_noise_e: float = 5.0) -> np.ndarray:
    """Recover the inverse response (levels, 3) from samples (N, J, 3) of code values of N
    pixels at J exposures (module docstring). Returns x(z), x(levels-1) = 1.

    The ln E_i are eliminated in closed form (each is the weighted mean of g(z_ij) - ln t_j),
    leaving a system in g (the Schur complement of Debevec-Malik's normal equations). g is
    solved at every code up to MAX_KNOTS levels, else at `response_knots` and linearly
    interpolated between them (each sample's g(z) is then a blend of its two knots). With
    reweight=True a second solve replaces the hat weights by the noise model's
    1 / sd(ln x) at the first solution's x (shot + read + quantisation, as in
    takigi.capture.merge), in the spirit of Granados et al. 2010."""
    samples = np.asarray(samples)
    ln_t = np.log(np.asarray(exposures_s, dtype=np.float64))
    pos = response_knots(levels)
    k = len(pos)
    if k < levels:
        # on geometric knots a gamma-like curve (g linear in ln z) has second differences
        # near 0, so a 10x stronger smoothness costs it no bias and ties sparsely sampled
        # low codes to the rest of the curve
        smoothness = 10.0 * smoothness
    hat = np.minimum(pos, levels - 1 - pos) + 1.0          # Debevec-Malik's hat, at the knots' codes
    table = np.empty((levels, 3))
    for c in range(3):
        z = samples[..., c].astype(np.float64)                # (N, J)
        k0 = np.clip(np.searchsorted(pos, z, side="right") - 1, 0, k - 2)
        a = (z - pos[k0]) / (pos[k0 + 1] - pos[k0])           # 0 at knot k0, 1 at knot k0 + 1
        w = hat
        for it in range(2 if reweight else 1):
            g = _solve_g(k0, a, ln_t, w, smoothness, k)
            if not reweight or it == 1:
                break
            x = np.exp(g - g[-1])
            step = np.maximum(np.gradient(x, pos), 1e-9) * full_well_e     # electrons per code step
            e = np.maximum(x * full_well_e, 1e-3)
            sd_ln = np.sqrt(e + read_noise_e ** 2 + step ** 2 / 12.0) / e
            w = 1.0 / sd_ln
            w[[0, k - 1]] = 0.0            # clipped codes carry no value information
            w[k - 6:] *= np.linspace(1.0, 0.0, 6)   # near saturation: clipping bias
            w = w / w.max() * hat.max()
        g = np.maximum.accumulate(g)
        gz = g if k == levels else np.interp(np.arange(levels, dtype=np.float64), pos, g)
        table[:, c] = np.exp(gz - g[-1])
    table[0] = 0.0
    return table


def _solve_g(k0, a, ln_t, w, smoothness, k):
    """g at the k knots from samples blending knots k0 and k0 + 1 by a (N, J); knot weights w."""
    n, j = k0.shape
    k1 = k0 + 1
    ws = (1.0 - a) * w[k0] + a * w[k1]
    wz2 = ws ** 2                                             # (N, J) squared data weights
    b0, b1 = 1.0 - a, a                                       # each sample's blend of its two knots
    # data term sum_ij wz2 (b0 g(k0) + b1 g(k1) - lnE_i - ln t_j)^2; normal equations in (g, lnE)
    m = np.zeros((k, k))
    for p, bp in ((k0, b0), (k1, b1)):
        for q, bq in ((k0, b0), (k1, b1)):
            np.add.at(m, (p.ravel(), q.ravel()), (wz2 * bp * bq).ravel())
    bvec = np.zeros(k)
    for p, bp in ((k0, b0), (k1, b1)):
        np.add.at(bvec, p.ravel(), (wz2 * bp * ln_t[None, :]).ravel())
    d = wz2.sum(axis=1)                                       # (N,) diagonal block of lnE
    dn = np.maximum(d, 1e-12)
    # coupling B[knot, i] = -sum_j wz2 b [knot of z_ij]; eliminate lnE: M - B D^-1 B^T
    bmat = np.zeros((k, n))
    rows = np.repeat(np.arange(n), j)
    for p, bp in ((k0, b0), (k1, b1)):
        np.add.at(bmat, (p.ravel(), rows), -(wz2 * bp).ravel())
    rhs_e = -(wz2 * ln_t[None, :]).sum(axis=1)                # lnE rows of A^T b
    m -= (bmat / dn) @ bmat.T
    bvec -= (bmat / dn) @ rhs_e
    # smoothness lambda w g'' (second differences over the knots) and the gauge g(mid) = 0
    lap = np.zeros((k - 2, k))
    idx = np.arange(k - 2)
    lap[idx, idx], lap[idx, idx + 1], lap[idx, idx + 2] = 1.0, -2.0, 1.0
    lap *= (smoothness * w[1:-1])[:, None]
    m += lap.T @ lap
    m[k // 2, k // 2] += 1.0
    return np.linalg.solve(m, bvec)


def sample_pixels(stacks_codes: list[np.ndarray], per_stack: int, rng) -> np.ndarray:
    """Pick per_stack pixels from each stack (J, H, W, 3) of code values -> (N, J, 3).

    Prefers pixels whose values vary over the stack (not saturated or black throughout),
    spread over the value range, as Debevec & Malik advise."""
    out = []
    for codes in stacks_codes:
        j, h, w, _ = codes.shape
        flat = codes.reshape(j, h * w, 3)
        mid = flat[j // 2, :, 1].astype(np.float64)
        order = np.argsort(mid + rng.uniform(0, 0.5, size=mid.shape))
        pick = order[np.linspace(0, len(order) - 1, per_stack).astype(int)]
        out.append(np.moveaxis(flat[:, pick], 0, 1))
    return np.concatenate(out, axis=0)
