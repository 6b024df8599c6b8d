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


def recover_debevec(samples: np.ndarray, exposures_s: np.ndarray, smoothness: float = 20.0,
                    levels: int = 256, reweight: bool = True, full_well_e: float = 20000.0,
                    read_noise_e: float = 5.0) -> np.ndarray:
    """Recover the inverse response (levels, 3) from samples (N, J, 3) of code values of N
    pixels at J exposures (module docstring). Returns x(z), x(levels-1) = 1.

    The ln E_i are eliminated in closed form (each is the weighted mean of g(z_ij) - ln t_j),
    leaving a levels x levels system in g (the Schur complement of Debevec-Malik's normal
    equations). With reweight=True a second solve replaces the hat weights by the
    noise model's 1 / sd(ln x) at the first solution's x (shot + read + quantisation,
    as in takigi.capture.merge), in the spirit of Granados et al. 2010."""
    samples = np.asarray(samples)
    n, j, _ = samples.shape
    ln_t = np.log(np.asarray(exposures_s, dtype=np.float64))
    zs = np.arange(levels)
    hat = np.minimum(zs, levels - 1 - zs).astype(np.float64) + 1.0
    table = np.empty((levels, 3))
    for c in range(3):
        z = samples[..., c].astype(np.int64)                  # (N, J)
        w = hat
        for it in range(2 if reweight else 1):
            g = _solve_g(z, ln_t, w, smoothness, levels)
            if not reweight or it == 1:
                break
            x = np.exp(g - g[-1])
            step = np.maximum(np.gradient(x), 1e-9) * full_well_e
            e = np.maximum(x * full_well_e, 1e-3)
            sd_ln = np.sqrt(e + read_noise_e ** 2 + step ** 2 / 12.0) / e
            w = 1.0 / sd_ln
            w[[0, levels - 1]] = 0.0            # clipped codes carry no value information
            w[levels - 6:] *= np.linspace(1.0, 0.0, 6)   # near saturation: clipping bias
            w = w / w.max() * hat.max()
        g = np.maximum.accumulate(g)
        table[:, c] = np.exp(g - g[-1])
    table[0] = 0.0
    return table


def _solve_g(z, ln_t, w, smoothness, levels):
    n, j = z.shape
    wz2 = w[z] ** 2                                           # (N, J) squared data weights
    # data term sum_ij wz2 (g(z_ij) - lnE_i - ln t_j)^2; normal equations in (g, lnE)
    a = np.zeros((levels, levels))
    np.add.at(a, (z.ravel(), z.ravel()), wz2.ravel())
    bvec = np.zeros(levels)
    np.add.at(bvec, z.ravel(), (wz2 * ln_t[None, :]).ravel())
    d = wz2.sum(axis=1)                                       # (N,) diagonal block of lnE
    dn = np.maximum(d, 1e-12)
    # coupling B[z, i] = -sum_j wz2 [z_ij = z]; eliminate lnE: A - B D^-1 B^T
    bmat = np.zeros((levels, n))
    np.add.at(bmat, (z.ravel(), np.repeat(np.arange(n), j)), -wz2.ravel())
    rhs_e = -(wz2 * ln_t[None, :]).sum(axis=1)                # lnE rows of A^T b
    a -= (bmat / dn) @ bmat.T
    bvec -= (bmat / dn) @ rhs_e
    # smoothness lambda w(z) g''(z) and the gauge g(mid) = 0
    lap = np.zeros((levels - 2, levels))
    idx = np.arange(levels - 2)
    lap[idx, idx], lap[idx, idx + 1], lap[idx, idx + 2] = 1.0, -2.0, 1.0
    lap *= (smoothness * w[1:-1])[:, None]
    a += lap.T @ lap
    a[levels // 2, levels // 2] += 1.0
    return np.linalg.solve(a, bvec)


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
