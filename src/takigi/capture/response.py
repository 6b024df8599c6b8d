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

  Debevec-Malik fits g in the log domain to noisy codes as if they were exact, with a
  smoothness prior, and drops samples by their own (noisy) codes near black and
  saturation; the solution carries smooth wiggles of ~0.5 % common to every pixel at a
  code, which no variance term of the merge holds (docs/capture.md, "Noise calibration").
  Up to MAX_KNOTS codes the merge therefore refines it by maximum likelihood
  (`refine_response_ml`): every sample is an interval-censored Gaussian,

      P(z_ij = m) = Phi((c_m - E_i t_j) / s_ij) - Phi((c_(m-1) - E_i t_j) / s_ij),
      s_ij^2 = E_i t_j + sigma_read^2          (electrons; c_(-1) = -inf, c_(levels-1) = +inf)

  with the code's bin edges c_m and the pixels' irradiances E_i as unknowns (the model of
  Robertson, Borman and Stevenson, "Estimation-theoretic approach to dynamic range
  enhancement using multiple exposures", J. Electronic Imaging 12(2), 2003, with the
  quantisation written as the interval it is instead of a Gaussian about I(m)). Codes at
  0 and at the top are censored bounds, not dropped samples, so nothing is selected by its
  own noise. x(m) is the middle of its bin, (c_(m-1) + c_m) / 2 / full well.
  The refined curve's own relative error variance per code (the inverse observed
  information, `_relative_cov`) goes to the merge's variances, and on captures with few
  pixels its small-sample bias is corrected by parametric bootstrap (`_bootstrap_bias`).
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


# pixels of the maximum-likelihood refinement (`recover_response_from_stacks`): its curve
# error falls from 0.17 % at 5,000 pixels to 0.08 % at 40,000 (bench/results/response_ml.md)
ML_PIXELS = 40000
# parametric-bootstrap refits of the ML curve for its bias (`bootstrap_count`): a budget of
# pixel-refits, at most / at least this many refits
BOOTSTRAP_BUDGET, BOOTSTRAP_MAX, BOOTSTRAP_MIN = 100000, 8, 4
BOOTSTRAP_STEPS = 3         # Newton steps of each refit (`_bootstrap_bias`)


def recover_response_from_stacks(stacks_codes: list[np.ndarray], exposures_s, levels: int, rng,
                                 per_stack: int = 60, smoothness: float = 50.0, full_well_e: float = 20000.0,
                                 read_noise_e: float = 5.0, ml_pixels: int = ML_PIXELS, return_var: bool = False,
                                 bootstrap: int | None = None):
    """The inverse response (levels, 3) from stacks (J, H, W, 3) of code values at the same
    exposures_s (J,): Debevec-Malik (`recover_debevec`) on per_stack pixels of each stack
    (`sample_pixels`), then, up to MAX_KNOTS + 1 codes and for ml_pixels > 0, refined by
    maximum likelihood (`refine_response_ml`) on up to ml_pixels pixels drawn uniformly from
    all stacks (`uniform_pixels`). The one recovery of the merge (`camera.response
    "recover"`) and of `takigi capture calibrate-response`, so that a curve calibrated once
    and reused gives the merge the same values and variances.

    bootstrap: parametric-bootstrap refits for the ML curve's bias (`refine_response_ml`);
    None: `bootstrap_count` of the pixels drawn. return_var: return (table, var) with var
    (levels, 3) the curve's own relative error variance at each code (`refine_response_ml`'s
    covariance diagonal), or None where the curve is not refined (Debevec-Malik alone has no
    such estimate)."""
    ex = np.asarray(exposures_s, np.float64)
    table = recover_debevec(sample_pixels(stacks_codes, per_stack, rng), ex, smoothness=smoothness, levels=levels,
                            full_well_e=full_well_e, read_noise_e=read_noise_e)
    if ml_pixels <= 0 or levels > MAX_KNOTS + 1:
        return (table, None) if return_var else table
    px = uniform_pixels(stacks_codes, ml_pixels, rng)
    n_boot = bootstrap_count(len(px)) if bootstrap is None else int(bootstrap)
    r = refine_response_ml(px, ex, table, full_well_e=full_well_e, read_noise_e=read_noise_e, return_cov=return_var,
                           bootstrap=n_boot, rng=rng)
    if not return_var:
        return r
    return r[0], np.ascontiguousarray(np.diagonal(r[1], axis1=1, axis2=2).T)


def bootstrap_count(n_pixels: int) -> int:
    """Parametric-bootstrap refits for the ML curve's bias correction: BOOTSTRAP_BUDGET
    pixel-refits shared out, at most BOOTSTRAP_MAX; none below BOOTSTRAP_MIN (a bias
    estimate from fewer refits is too noisy to subtract: its sd is the curve's sampling sd
    over sqrt(B)). Small captures (all their pixels fewer than ~25,000) get the correction;
    at ML_PIXELS pixels the curve's error is small enough without it."""
    b = min(BOOTSTRAP_MAX, BOOTSTRAP_BUDGET // max(int(n_pixels), 1))
    return int(b) if b >= BOOTSTRAP_MIN else 0


def refine_response_ml(codes: np.ndarray, exposures_s, x_init: np.ndarray, full_well_e: float = 20000.0,
                       read_noise_e: float = 5.0, max_iter: int = 20, prior_rel: float = 0.1,
                       tol: float = 1e-4, return_cov: bool = False, bootstrap: int = 0, rng=None):
    """Maximum-likelihood inverse response (levels, 3) from codes (N, J, 3) of N pixels at
    J exposures (all integer codes of each pixel, none dropped), starting from x_init
    (levels, 3), e.g. recover_debevec's (module docstring). Returns x(z) on x_init's scale
    (the median ratio over codes 5..levels-7 is 1), x(0) = 0.

    Per channel, Newton's method on the bin edges and the pixels' irradiances together:
    the irradiances are eliminated in closed form (their Hessian block is diagonal), leaving
    a (levels - 1)^2 system in the edges; the noise sd is held at the current estimate
    within a step (a quasi-likelihood: its score has mean zero at the true values), with a
    backtracking line search on the log-likelihood. A weak Gaussian prior (relative sd
    `prior_rel`) ties each edge to x_init's, so that codes no pixel shows keep x_init's
    value. Stops when no edge moves by more than `tol` (relative), or after max_iter steps.

    bootstrap: B > 0 parametric-bootstrap refits (`_bootstrap_bias`, seeded by rng) estimate
    the ML curve's bias b(z), and the curve returned is x / (1 + b), rescaled as above.
    return_cov: also return the covariance (3, levels, levels) of the curve's relative
    error x_err(z) / x(z) between codes, the common scale conditioned out (`_relative_cov`);
    with the bias corrected, times 1 + 1 / B (the bias estimate's own sampling variance)."""
    codes = np.asarray(codes)
    x_init = np.asarray(x_init, np.float64)
    levels = len(x_init)
    if levels > MAX_KNOTS + 1:
        raise ValueError(f"refine_response_ml solves one edge per code; {levels} codes is above {MAX_KNOTS + 1}")
    t = np.asarray(exposures_s, np.float64)
    out = np.empty((levels, 3))
    cov = np.zeros((3, levels, levels)) if return_cov else None
    for c in range(codes.shape[-1]):
        args = (t, float(full_well_e), float(read_noise_e), max_iter, prior_rel, tol)
        full = return_cov or bootstrap > 0
        r = _ml_channel(codes[..., c].astype(np.int64), t, x_init[:, c], *args[1:], want_cov=full)
        if not full:
            out[:, c] = r
            continue
        x, cv, edges, irr = r
        if bootstrap > 0:
            x = _rescale(x / (1.0 + _bootstrap_bias(x, edges, irr, args, bootstrap, rng)), x_init[:, c])
            cv = cv * (1.0 + 1.0 / bootstrap)
        out[:, c] = x
        if return_cov:
            cov[c] = cv
    return (out, cov) if return_cov else out


def _norm_pdf(v):
    f = np.isfinite(v)
    return np.where(f, np.exp(-0.5 * np.where(f, v, 0.0) ** 2) * (1.0 / np.sqrt(2.0 * np.pi)), 0.0)


def _interval_prob(a, b):
    """Phi(b) - Phi(a), a <= b (either may be infinite), without cancellation in the upper tail."""
    from scipy.special import ndtr
    upper = a > 0                     # both in the upper tail: Phi(-a) - Phi(-b)
    return ndtr(np.where(upper, -a, b)) - ndtr(np.where(upper, -b, a))


def _ml_channel(z, t, x0, fw, read, max_iter, prior_rel, tol, want_cov=False):
    """refine_response_ml for one channel: z (N, J) codes, x0 (levels,) starting curve."""
    import scipy.sparse as sp

    levels = len(x0)
    k = levels - 1                                   # edges: c[m] is the upper edge of code m
    top = levels - 1
    z = z[((z > 0) & (z < top)).any(axis=1)]         # a pixel with no code inside the range bounds nothing
    n, j = z.shape
    x0 = np.maximum.accumulate(np.maximum(x0, 0.0))
    c = 0.5 * (x0[:-1] + x0[1:]) * fw
    for m in range(1, k):                            # strictly increasing
        c[m] = max(c[m], c[m - 1] + 1e-6 * fw)
    c_prior = c.copy()
    prior_sd = prior_rel * np.abs(c_prior) + read
    tt = np.broadcast_to(t[None, :], z.shape)
    has_lo, has_hi = z > 0, z < top
    lo = np.where(has_lo, z - 1, 0)
    hi = np.where(has_hi, z, 0)
    both = has_lo & has_hi
    rows = np.broadcast_to(np.arange(n)[:, None], z.shape)
    # starting irradiances: the middle of each inside code's bin, weighted by exposure
    mid = np.concatenate([[0.0], 0.5 * (c[:-1] + c[1:]), [c[-1]]])
    inside = has_lo & has_hi
    e = np.maximum((np.where(inside, tt, 0) * mid[z]).sum(1) / np.maximum((np.where(inside, tt, 0) * tt).sum(1),
                                                                          1e-30), 1e-6)

    def loglik(c, e, sd):
        mu = e[:, None] * tt
        b = np.where(has_hi, (c[hi] - mu) / sd, np.inf)
        a = np.where(has_lo, (c[lo] - mu) / sd, -np.inf)
        p = np.maximum(_interval_prob(a, b), 1e-300)
        return float(np.log(p).sum() - 0.5 * (((c - c_prior) / prior_sd) ** 2).sum()), a, b, p

    def derivatives(c, e):
        sd = np.sqrt(np.maximum(e[:, None] * tt, 0.0) + read * read)
        ll, a, b, p = loglik(c, e, sd)
        # h = ln(Phi(b) - Phi(a)): first and second derivatives in a and b
        pa, pb = _norm_pdf(a), _norm_pdf(b)
        af, bf = np.where(np.isfinite(a), a, 0.0), np.where(np.isfinite(b), b, 0.0)
        ga, gb = -pa / p, pb / p
        haa, hbb, hab = af * pa / p - ga * ga, -bf * pb / p - gb * gb, -ga * gb
        # a = (c_lo - mu) / sd, b = (c_hi - mu) / sd, mu = E t
        s2 = 1.0 / (sd * sd)
        g_e = (-(ga + gb) / sd * tt).sum(1)
        h_ee = np.minimum(((haa + 2 * hab + hbb) * s2 * tt * tt).sum(1), -1e-300)
        g_c = (np.bincount(lo[has_lo], (ga / sd)[has_lo], minlength=k)
               + np.bincount(hi[has_hi], (gb / sd)[has_hi], minlength=k) - (c - c_prior) / prior_sd ** 2)
        h_cc = sp.coo_matrix((np.concatenate([(haa * s2)[has_lo], (hbb * s2)[has_hi], (hab * s2)[both],
                                              (hab * s2)[both]]),
                              (np.concatenate([lo[has_lo], hi[has_hi], lo[both], hi[both]]),
                               np.concatenate([lo[has_lo], hi[has_hi], hi[both], lo[both]]))),
                             shape=(k, k)).toarray() - np.diag(1.0 / prior_sd ** 2)
        h_ce = sp.csr_matrix((np.concatenate([(-(haa + hab) * s2 * tt)[has_lo], (-(hab + hbb) * s2 * tt)[has_hi]]),
                              (np.concatenate([lo[has_lo], hi[has_hi]]),
                               np.concatenate([rows[has_lo], rows[has_hi]]))), shape=(k, n))
        return sd, ll, g_e, h_ee, g_c, h_cc, h_ce

    for _ in range(max_iter):
        sd, ll, g_e, h_ee, g_c, h_cc, h_ce = derivatives(c, e)
        # Newton step, the irradiances eliminated (Schur complement of their diagonal block)
        hd = h_ce @ sp.diags(1.0 / h_ee)
        dc = np.linalg.solve(h_cc - (hd @ h_ce.T).toarray(), -(g_c - hd @ g_e))
        de = -(g_e + h_ce.T @ dc) / h_ee
        step = 1.0
        for _ in range(40):
            c_new = c + step * dc
            e_new = np.maximum(e + step * de, 0.1 * e)       # an irradiance may not jump to <= 0
            if np.all(np.diff(c_new) > 0):
                ll_new = loglik(c_new, e_new, sd)[0]
                if ll_new >= ll:
                    break
            step *= 0.5
        else:
            break                                            # no ascent left: converged to rounding
        moved = float(np.max(np.abs(step * dc) / np.maximum(np.abs(c), read)))
        c, e = c_new, e_new
        if moved < tol:
            break
    x = np.empty(levels)
    x[1:-1] = 0.5 * (c[:-1] + c[1:]) / fw
    x = _rescale(x, x0)
    if not want_cov:
        return x
    # the edges' Hessian at the solution, the irradiances profiled out; a pixel whose
    # irradiance the codes do not bound (h_ee ~ 0: every code censored) says nothing of the
    # edges and is left out of the elimination, whose 1 / h_ee it would overflow
    _, _, _, h_ee, _, h_cc, h_ce = derivatives(c, e)
    keep = h_ee < -1e-12 * np.median(-h_ee)
    hk = h_ce[:, np.flatnonzero(keep)]
    schur = h_cc - (hk @ sp.diags(1.0 / h_ee[keep]) @ hk.T).toarray()
    return x, _relative_cov(schur, c), c, e


def _rescale(x, x0):
    """x (levels,) on x0's scale (median ratio 1 over codes 5..levels-7), x(0) = 0, the top
    code at least x0's, non-decreasing."""
    levels = len(x)
    x = x.copy()
    x[0], x[-1] = 0.0, x[-2]
    sel = slice(5, levels - 6)
    good = (x0[sel] > 0) & (x[sel] > 0)
    x *= np.median(x0[sel][good] / x[sel][good])
    x[0] = 0.0
    x[-1] = max(x0[-1], x[-2])
    return np.maximum.accumulate(np.maximum(x, 0.0))


def _bootstrap_bias(x, edges, irr, args, n_boot, rng):
    """The ML curve's relative bias at each code, (levels,), by parametric bootstrap (Efron &
    Tibshirani, "An Introduction to the Bootstrap", 1993, sec. 10.2 and 10.6): n_boot
    captures simulated from the fitted model itself -- each pixel's fitted irradiance irr
    through the exposures, Gaussian shot + read noise, coded by the fitted bin edges -- are
    refitted from x; the mean of x_b / x - 1 estimates the estimator's bias (each refit's
    error against a known truth). With few informative exposures per pixel (8-bit codes,
    exposures 4-6x apart) the irradiances are incidental parameters and the ML edges are
    biased by up to twice their sampling sd (docs/capture.md, "Noise calibration")."""
    t, fw, read = args[0], args[1], args[2]
    mu = irr[:, None] * t[None, :]
    sd = np.sqrt(mu + read * read)
    acc = np.zeros(len(x))
    pos = x > 0
    pos[[0, -1]] = False                  # code 0 and the top code: censored, no value to correct
    # Newton from the simulated data's own truth: 3 steps reach the refit's solution to a
    # median 0.006 % of x (20 steps: the same bias estimate, at twice the cost)
    fit = (args[1], args[2], min(args[3], BOOTSTRAP_STEPS), args[4], args[5])
    for _ in range(n_boot):
        zb = np.searchsorted(edges, mu + sd * rng.standard_normal(mu.shape), side="left")
        xb = _ml_channel(zb, t, x, *fit)
        acc[pos] += xb[pos] / x[pos] - 1.0
    # a bias beyond +-50 % is no small-sample bias but a code the data do not determine
    return np.clip(acc / n_boot, -0.5, 0.5)


def _relative_cov(schur, c):
    """Covariance (levels, levels) of the relative errors x_err(m) / x(m) of the codes' values
    x(m) = (c_(m-1) + c_m) / 2, from the edges' Hessian `schur` (k, k) at the solution:
    cov(c) = (-schur)^-1 (the inverse of the observed information, the irradiances
    profiled out), mapped through x = J c and divided by x. The common scale of all codes
    (no exposure series fixes it, and it cancels in R = rho_w cos E / E_white) is
    conditioned out: S - S 1 1^T S / (1^T S 1). Codes 0 and the top code (censored, no value
    estimate) get 0."""
    k = len(c)
    cov_c = np.linalg.pinv(-0.5 * (schur + schur.T), hermitian=True)
    jm = np.zeros((k - 1, k))                       # interior codes 1..k-1 from their two edges
    idx = np.arange(k - 1)
    jm[idx, idx] = jm[idx, idx + 1] = 0.5
    xm = jm @ c
    jr = jm / xm[:, None]
    s = jr @ cov_c @ jr.T
    s1 = s.sum(axis=1)
    s = s - np.outer(s1, s1) / s1.sum()
    out = np.zeros((k + 1, k + 1))
    out[1:-1, 1:-1] = s
    d = np.diag_indices(k + 1)
    out[d] = np.maximum(out[d], 0.0)          # rounding of a nearly singular code's row
    return out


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


def uniform_pixels(stacks_codes: list[np.ndarray], n: int, rng) -> np.ndarray:
    """Up to n pixels drawn uniformly (without replacement) from stacks (J, H, W, 3) of code
    values -> (N, J, 3): all of them where they are fewer. Chosen without looking at the
    values, so that no pixel is kept or dropped by its own noise."""
    flat = [np.moveaxis(c.reshape(c.shape[0], -1, c.shape[-1]), 0, 1) for c in stacks_codes]
    total = sum(len(f) for f in flat)
    if total <= n:
        return np.concatenate(flat, axis=0)
    pick = np.sort(rng.choice(total, size=n, replace=False))
    starts = np.cumsum([0] + [len(f) for f in flat])
    return np.concatenate([f[pick[(pick >= s0) & (pick < s1)] - s0]
                           for f, s0, s1 in zip(flat, starts[:-1], starts[1:])], axis=0)
