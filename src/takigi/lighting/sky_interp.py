"""Sky frames between key frames of the full model: per-pixel log-linear interpolation.

Why: the full model (sky.py) costs ~1-2 s of CPU per 64 x 128 frame, and a continuous sky wants
a frame every minute. Through twilight the sky's radiance falls nearly exponentially with time
(about 10x per 10 minutes at the zenith, docs/lighting.md), so ln L of each pixel and channel is
close to linear in time between key frames a few minutes apart, and

    L(t) = L_a^(1 - w) L_b^w,    w = (t - t_a) / (t_b - t_a),

is exact at the keys. Where the sky does not behave so (as the sun crosses the horizon the
Earth's shadow cuts the sunlit low atmosphere in a few minutes), keys are added by bisection
(`adaptive_keys`): an interval's midpoint is rendered, compared with the interpolation of its
ends, and kept as a key, the halves refined again, while the error exceeds the tolerance. The sun and moon disks are not interpolated (their directions and
irradiances are computed at every frame: that is cheap). The error against the full model at
the frames between keys is measured by `interpolation_error` (docs/lighting.md, "A continuous
sky": the command and the numbers).
"""

from __future__ import annotations

import numpy as np

TINY = 1e-30      # radiance floor before the logarithm (the night floor keeps the sky far above it)


def log_lerp(a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    """a^(1 - w) b^w elementwise (a, b >= 0), exact at w = 0 and 1."""
    if w <= 0.0:
        return np.array(a, copy=True)
    if w >= 1.0:
        return np.array(b, copy=True)
    la = np.log(np.maximum(np.asarray(a, dtype=np.float64), TINY))
    lb = np.log(np.maximum(np.asarray(b, dtype=np.float64), TINY))
    return np.exp((1.0 - w) * la + w * lb).astype(np.asarray(a).dtype)


def key_bracket(key_t: np.ndarray, t: float) -> tuple[int, int, float]:
    """(i, j, w): the keys around time t (key_t ascending) and the weight of key j."""
    key_t = np.asarray(key_t, dtype=np.float64)
    if t <= key_t[0] or len(key_t) == 1:
        return 0, 0, 0.0
    if t >= key_t[-1]:
        n = len(key_t) - 1
        return n, n, 0.0
    j = int(np.searchsorted(key_t, t, side="right"))
    i = j - 1
    return i, j, float((t - key_t[i]) / (key_t[j] - key_t[i]))


def interpolation_error(full: np.ndarray, interp: np.ndarray, solid_angle: np.ndarray,
                        up: np.ndarray) -> dict:
    """Errors of an interpolated panorama against the full model's, over the sky (up) pixels:
    the relative error of the luminance integrated over the dome (what the light sets carry),
    and the 99th percentile and maximum of the per-pixel relative luminance error."""
    luma = np.array([0.2126, 0.7152, 0.0722])
    yf, yi = full @ luma, interp @ luma
    sa = np.broadcast_to(solid_angle, yf.shape)
    tot_f, tot_i = float((yf * sa)[up].sum()), float((yi * sa)[up].sum())
    rel = np.abs(yi - yf)[up] / np.maximum(yf[up], TINY)
    return {"dome": abs(tot_i - tot_f) / tot_f, "p99": float(np.percentile(rel, 99)), "max": float(rel.max())}


def adaptive_keys(render, t0: float, t1: float, coarse: float, finest: float, solid_angle: np.ndarray,
                  up: np.ndarray, tol_p99: float = 0.35, tol_dome: float = 0.04) -> dict[float, object]:
    """Key frames {t: render(t)} on [t0, t1]: every `coarse` (and t1), then each interval whose
    midpoint's interpolation error (`interpolation_error`) exceeds `tol_dome` in the dome's
    integral (what the light sets carry) or `tol_p99` in the 99th percentile of the per-pixel
    luminance error (what the background shows) is split at the midpoint, down to intervals of `finest` (the frame step; midpoints are put on
    that grid). `render(t)` returns (dome, zenith); a rendered midpoint is always kept."""
    grid = lambda t: t0 + round((t - t0) / finest) * finest  # noqa: E731
    ts = list(np.arange(t0, t1 + 1e-9, coarse))
    if t1 - ts[-1] > 1e-9:
        ts.append(t1)
    keys = {float(t): render(float(t)) for t in ts}
    todo = [(float(a), float(b)) for a, b in zip(ts[:-1], ts[1:])]
    while todo:
        a, b = todo.pop()
        m = grid((a + b) / 2)
        if m - a < finest - 1e-9 or b - m < finest - 1e-9:
            continue
        keys[m] = render(m)
        w = (m - a) / (b - a)
        err = interpolation_error(keys[m][0], log_lerp(keys[a][0], keys[b][0], w), solid_angle, up)
        if err["dome"] > tol_dome or err["p99"] > tol_p99:
            todo += [(a, m), (m, b)]
    return dict(sorted(keys.items()))
