"""HDR merge: per light direction, exposures -> linear irradiance + variance -> reflectance factors.

For each light position (a *stack* of the manifest) and each pixel and channel:

1. code values z_j (exposure t_j) -> linear fraction of saturation x_j by the camera
   response (takigi.capture.response; for non-linear 8-bit recovered with Debevec-Malik and
   refined by maximum likelihood, `recover_response`),
   minus the dark frame's if given; electrons e_j = x_j * full_well.
2. noise model (shot + read + quantisation, after Granados, Ajdin, Wand, Theobalt, Seidel,
   Lensch, "Optimal HDR reconstruction with linear digital cameras", CVPR 2010, eq. 4-6):
   var(e_j) = E t_j + sigma_read^2 + sigma_q,j^2 + k^2 (E t_j)^2, with E the irradiance in
   electrons per second, sigma_q,j = (electrons per code step at z_j) / sqrt(12), and k^2
   (`Sensor.rel_var`) the relative variance of each exposure that those terms lack (lamp
   flicker, a response curve's error), calibrated per capture from the exposures' mutual
   consistency (`calibrate_rel_var`; docs/capture.md "Noise calibration"); with a
   recovered response, plus v(z_j) (x_j full_well)^2, v(z) (`Sensor.curve_var`) the
   recovered curve's own relative error variance at code z, which the exposures' consistency
   cannot show (takigi.capture.response.recover_response_from_stacks, return_var);
3. samples with z_j >= saturation * white_level (saturated) or z_j - black <= near_black_dn
   (near-black) are dropped; the rest combine with inverse-variance weights
   w_j = t_j^2 / var(e_j) into E = sum w_j (e_j / t_j) / sum w_j, var(E) = 1 / sum w_j.
   Two passes: the first takes var from the measured e_j, the second from the first E
   (Granados et al.'s iteration). A pixel black in every exposure keeps its longest
   unsaturated exposure; one saturated in every exposure gets var = inf (missing) and,
   as value, the lower bound saturation / shortest time.
4. reflectance factor (docs/conventions.md): with the direction's white reference W (a
   white diffuser of reflectance rho_w shot under the same light, merged the same way and
   smoothed by a Gaussian of white_reference.smoothing_px about its quadratic trend to
   suppress its noise without bias, its variance that of the weights applied: `smooth_white`),
   R = rho_w cos(theta_i) E / E_W, so a perfect white diffuser reads cos(theta_i);
   without white references R = E / camera.white_rate_e_per_s. var(R) combines both
   relative variances.

Merging streams: one stack is in memory at a time (plus one being read ahead), and the
store receives one batch of lights at a time (takigi.capture.store).
"""

from __future__ import annotations

import functools
import json
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit, prange
from scipy.ndimage import correlate1d, gaussian_filter, gaussian_filter1d

from takigi.atomic import OBSERVATION_STORE, check_output
from takigi.capture.images import read_image
from takigi.capture.manifest import Frame, Manifest, Stack, load_manifest
from takigi.capture.resume_keys import batch_keys
from takigi.capture.response import ML_PIXELS, recover_response_from_stacks, srgb_table
from takigi.capture.store import StoreWriter, check_chunking
from takigi.errors import InputError
from takigi.progress import progress


@dataclass
class Sensor:
    """What the merge needs of the camera (manifest 'camera')."""
    table: np.ndarray | None      # (levels, 3) code -> linear fraction, or None for linear
    black: float
    white: float
    full_well: float
    read_noise: float
    saturation: float
    near_black: float
    is_float: bool = False
    rel_var: float = 0.0        # response-error variance, relative to e^2 (`calibrate_rel_var`)
    curve_var: np.ndarray | None = None   # (levels, 3) the response curve's relative error variance per code

    def linear(self, z: np.ndarray) -> np.ndarray:
        """Code values (H, W, 3) -> fraction of saturation x, float32."""
        if self.table is not None:
            return _lut(self.table, z.astype(np.intp))
        return ((z.astype(np.float32) - np.float32(self.black)) / np.float32(self.white - self.black))

    def quant_var_e(self, z: np.ndarray) -> np.ndarray:
        """Quantisation variance in electrons^2 at code values z."""
        if self.is_float:
            return np.zeros(z.shape, np.float32)
        if self.table is not None:
            step = _lut(self.step_table, z.astype(np.intp))
        else:
            step = np.full(z.shape, 1.0 / (self.white - self.black), np.float32)
        return (step * np.float32(self.full_well)) ** 2 / np.float32(12.0)

    @property
    def step_table(self) -> np.ndarray:
        """Linear size of one code step at each code (for the quantisation noise)."""
        if getattr(self, "_steps", None) is None:
            self._steps = np.maximum(np.gradient(self.table, axis=0), 1e-6)
        return self._steps


def _lut(table: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """table (levels, 3) looked up per channel at integer codes zi (..., 3) -> float32."""
    t = table.astype(np.float32)
    out = np.empty(zi.shape, np.float32)
    for c in range(3):
        out[..., c] = t[np.clip(zi[..., c], 0, len(t) - 1), c]
    return out


def _sensor(m: Manifest, table) -> Sensor:
    cam = m.camera
    return Sensor(table=table, black=float(cam["black_level"]), white=float(cam["white_level"]),
                  full_well=float(cam["full_well_e"]), read_noise=float(cam["read_noise_e"]),
                  saturation=float(cam["saturation"]), near_black=float(cam["near_black_dn"]),
                  is_float=int(cam["bit_depth"]) == 32)


def _read_checked(frame, shape, camera) -> np.ndarray:
    a = read_image(frame.file)
    if shape is not None and a.shape != shape:
        raise InputError(f"image is {a.shape[1]} x {a.shape[0]} but the capture's images are "
                         f"{shape[1]} x {shape[0]}; every image of a capture must have one size",
                         path=frame.file, entry=frame.entry)
    bd = int(camera["bit_depth"])
    if bd == 8 and a.dtype != np.uint8:
        raise InputError(f"camera.bit_depth is 8 but the file holds {a.dtype} pixels; fix the manifest's "
                         "camera.bit_depth", path=frame.file, entry=frame.entry)
    if bd in (10, 12, 14, 16) and a.dtype != np.uint16:
        raise InputError(f"camera.bit_depth is {bd} but the file holds {a.dtype} pixels", path=frame.file,
                         entry=frame.entry)
    if bd == 32 and a.dtype.kind != "f":
        raise InputError(f"camera.bit_depth is 32 (float) but the file holds {a.dtype} pixels",
                         path=frame.file, entry=frame.entry)
    if bd != 32 and a.max(initial=0) > camera["white_level"]:
        raise InputError(f"pixel value {int(a.max())} exceeds camera.white_level {camera['white_level']}; "
                         "fix camera.white_level", path=frame.file, entry=frame.entry)
    return a


def recover_response(m: Manifest, n_stacks: int = 48, per_stack: int = 60, smoothness: float = 50.0,
                     seed: int = 0, ml_pixels: int = ML_PIXELS, return_var: bool = False,
                     bootstrap: int | None = None):
    """Inverse response from up to n_stacks stacks spread over the capture
    (takigi.capture.response.recover_response_from_stacks: Debevec-Malik from per_stack
    pixels of each, refined by maximum likelihood on ml_pixels pixels; the camera's full
    well and read noise from the manifest). return_var: (table, the curve's relative error
    variance per code or None)."""
    levels = int(m.camera["white_level"]) + 1
    rng = np.random.default_rng(seed)
    pick = np.unique(np.linspace(0, len(m.stacks) - 1, min(n_stacks, len(m.stacks))).astype(int))
    ex = [fr.exposure_s for fr in m.stacks[pick[0]].frames]
    codes = []
    shape = None
    for i in pick:
        st = m.stacks[i]
        if [fr.exposure_s for fr in st.frames] != ex:
            continue      # Debevec-Malik needs one set of exposure times
        imgs = [_read_checked(fr, shape, m.camera) for fr in st.frames]
        shape = imgs[0].shape
        codes.append(np.stack(imgs))
    if len(ex) < 2:
        raise InputError("camera.response is 'recover' but stacks have a single exposure; a response "
                         "can only be recovered from several exposures: set camera.response to 'srgb', "
                         "'linear' or a response file", path=m.path, entry="camera.response")
    return recover_response_from_stacks(codes, ex, levels, rng, per_stack=per_stack, smoothness=smoothness,
                                        full_well_e=float(m.camera["full_well_e"]),
                                        read_noise_e=float(m.camera["read_noise_e"]), ml_pixels=ml_pixels,
                                        return_var=return_var, bootstrap=bootstrap)


def resolve_response(m: Manifest) -> np.ndarray | None:
    """The response table of the manifest's camera.response (None: linear)."""
    return resolve_response_var(m)[0]


def resolve_response_var(m: Manifest):
    """(table or None, the curve's relative error variance (levels, 3) or None): recovered
    (`recover_response`) or a response file's optional "relative_variance"; None for known
    curves (linear, sRGB)."""
    cam = m.camera
    resp = cam["response"]
    bd = int(cam["bit_depth"])
    if resp == "linear" or bd == 32:
        return None, None
    if resp == "srgb":
        if bd != 8:
            raise InputError("response 'srgb' applies to 8-bit images only", path=m.path, entry="camera.response")
        return srgb_table(), None
    if resp == "recover":
        if bd != 8:
            raise InputError("response recovery is for non-linear 8-bit images; RAW and 16-bit linear "
                             "data are 'linear'", path=m.path, entry="camera.response")
        return recover_response(m, return_var=True)
    f = m.root / resp["file"]
    try:
        doc = json.loads(f.read_text())
        table = np.asarray(doc["table"], dtype=np.float64)
        rvar = doc.get("relative_variance")
        rvar = None if rvar is None else np.asarray(rvar, dtype=np.float64)
    except (OSError, KeyError, ValueError, TypeError, RecursionError) as exc:
        raise InputError(f"cannot read the response table ({exc}); expected JSON {{\"table\": "
                         "[[r, g, b], ...]}} with one row per code value", path=f) from None
    levels = int(cam["white_level"]) + 1
    if table.shape != (levels, 3):
        raise InputError(f"response table must have {levels} rows of 3 values, got {table.shape}", path=f)
    bad = ~np.isfinite(table) | (table < 0)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise InputError(f"response values must be finite and >= 0 (linear exposure of each code), row {row} is "
                         f"{table[row].tolist()}", path=f, entry=f"table[{row}]")
    if np.any(np.diff(table, axis=0) < 0):
        row = int(np.argwhere(np.diff(table, axis=0) < 0)[0][0]) + 1
        raise InputError(f"the response must not decrease with the code value (row {row} is below row "
                         f"{row - 1}); a camera's response is monotone", path=f, entry=f"table[{row}]")
    if not table[-1].max() > 0:
        raise InputError("the response of the largest code is 0; expected the linear exposure of each code, "
                         "1 at saturation", path=f, entry=f"table[{levels - 1}]")
    if rvar is not None and (rvar.shape != (levels, 3) or not np.all(np.isfinite(rvar)) or np.any(rvar < 0)):
        raise InputError(f"relative_variance must be {levels} rows of 3 finite values >= 0 (the curve's relative "
                         "error variance per code), or absent", path=f, entry="relative_variance")
    return table, rvar


def merge_frames(codes: list[np.ndarray], exposures: list[float], sensor: Sensor,
                 darks: list[np.ndarray | None] | None = None, method: str = "kernel"):
    """Merge one stack -> (E electrons/s (H,W,3) float32, var float32, n_used int8, all_saturated bool).

    method "kernel": a numba loop over pixels (integer codes); "reference": the numpy
    formulation below (also used for float images). Tests hold the two together."""
    if method == "kernel" and not sensor.is_float:
        return _merge_frames_kernel(codes, exposures, sensor, darks)
    return merge_frames_reference(codes, exposures, sensor, darks)


def _tables(sensor: Sensor, curve: bool = True):
    """Per-code linear value and per-code variance (electrons^2), (levels, 3) float32: the
    quantisation variance, plus with `curve` the response curve's own error
    curve_var (x full_well)^2 (treated as independent between the exposures of a pixel,
    whose codes lie far apart: docs/capture.md "Noise calibration")."""
    key = "_kernel_tables" if curve else "_kernel_tables_nocurve"
    cached = getattr(sensor, key, None)
    if cached is not None:
        return cached
    levels = int(round(sensor.white)) + 1
    if sensor.table is not None:
        lin = sensor.table.astype(np.float32)
        step = sensor.step_table
    else:
        z = np.arange(levels, dtype=np.float64)
        lin = np.repeat(((z - sensor.black) / (sensor.white - sensor.black))[:, None], 3, 1).astype(np.float32)
        step = np.full((levels, 3), 1.0 / (sensor.white - sensor.black))
    qv = (step * sensor.full_well) ** 2 / 12.0
    if curve and sensor.curve_var is not None:
        qv = qv + sensor.curve_var * (sensor.table * sensor.full_well) ** 2
    out = (lin, qv.astype(np.float32))
    setattr(sensor, key, out)
    return out


@njit(cache=True)
def _merge_pixel(z, t, lin, qv, sat_code, black, near_black, fw, r2, sat_frac, dark, has_dark,
                 out_e, out_v, out_n, rv, out_chi, p):
    """Merge pixel p's exposures, all three channels (module docstring, steps 1-3)."""
    n_j = z.shape[0]
    for c in range(3):
        any_valid = False
        last_unsat = -1
        for j in range(n_j):
            zz = z[j, p, c]
            if zz < sat_code:
                last_unsat = j
                if zz - black > near_black:
                    any_valid = True
        if last_unsat < 0:
            out_e[p, c] = fw * sat_frac / t[0]
            out_v[p, c] = np.inf
            out_n[p, c] = 0
            continue
        est = 0.0
        var = np.inf
        used = 0
        for it in range(2):
            sw = 0.0
            swr = 0.0
            used = 0
            for j in range(n_j):
                zz = z[j, p, c]
                ok = zz < sat_code and (zz - black > near_black if any_valid else j == last_unsat)
                if not ok:
                    continue
                x = lin[zz, c]
                if has_dark:
                    x -= dark[j, p, c]
                e = x * fw
                q = qv[zz, c]
                if it == 0:
                    ve = max(e, 0.0) + r2 + q + rv * e * e
                else:
                    et = est * t[j]
                    ve = max(et, 0.0) + r2 + q + rv * et * et
                w = t[j] * t[j] / ve
                sw += w
                swr += w * e / t[j]
                used += 1
            est = swr / sw
            var = 1.0 / sw
        out_e[p, c] = est
        out_v[p, c] = var
        out_n[p, c] = used
        if out_chi is not None:
            # the exposures' mutual consistency: sum w_j (e_j / t_j - E)^2 ~ chi^2_(used - 1)
            chi = 0.0
            for j in range(n_j):
                zz = z[j, p, c]
                if not (zz < sat_code and (zz - black > near_black if any_valid else j == last_unsat)):
                    continue
                x = lin[zz, c]
                if has_dark:
                    x -= dark[j, p, c]
                e = x * fw
                et = est * t[j]
                ve = max(et, 0.0) + r2 + qv[zz, c] + rv * et * et
                d = e / t[j] - est
                chi += t[j] * t[j] / ve * d * d
            out_chi[p, c] = chi


@njit(cache=True)
def _count_all_saturated(out_n):
    n = 0
    for p in range(out_n.shape[0]):
        for c in range(3):
            if out_n[p, c] == 0:
                n += 1
    return n


@njit(cache=True, nogil=True)      # nogil: the merge's worker threads run their stacks at once
def _merge_serial(z, t, lin, qv, sat_code, black, near_black, fw, r2, sat_frac, dark, has_dark,
                  out_e, out_v, out_n, rv, out_chi):
    for p in range(z.shape[1]):
        _merge_pixel(z, t, lin, qv, sat_code, black, near_black, fw, r2, sat_frac, dark, has_dark,
                     out_e, out_v, out_n, rv, out_chi, p)
    return _count_all_saturated(out_n)


@njit(parallel=True, cache=True)
def _merge_parallel(z, t, lin, qv, sat_code, black, near_black, fw, r2, sat_frac, dark, has_dark,
                    out_e, out_v, out_n, rv, out_chi):
    for p in prange(z.shape[1]):
        _merge_pixel(z, t, lin, qv, sat_code, black, near_black, fw, r2, sat_frac, dark, has_dark,
                     out_e, out_v, out_n, rv, out_chi, p)
    return _count_all_saturated(out_n)


# Below this many pixels a merge runs on one thread: starting the parallel loop's thread
# team costs ~2.7 ms of CPU a call on a busy 2-core machine (bench/results/merge_overhead.md),
# more than merging a 30 x 30 stack (0.17 ms); the stacks already run on the merge's own
# worker threads. Each pixel is computed alone, so both paths give the same bits.
SERIAL_MERGE_PIXELS = 16384


def _merge_kernel(z, t, lin, qv, sat_code, black, near_black, fw, r2, sat_frac, dark, has_dark,
                  out_e, out_v, out_n, rv=0.0, out_chi=None):
    """Merge every pixel of z (J, P, 3) into out_e, out_v, out_n (and the exposures' chi^2
    into out_chi if given); returns the number of (pixel, channel) saturated everywhere."""
    run = _merge_serial if z.shape[1] < SERIAL_MERGE_PIXELS else _merge_parallel
    return run(z, t, lin, qv, sat_code, black, near_black, fw, r2, sat_frac, dark, has_dark,
               out_e, out_v, out_n, rv, out_chi)


def _merge_frames_kernel(codes, exposures, sensor, darks):
    lin, qv = _tables(sensor)
    shape = codes[0].shape
    z = np.stack([c.reshape(-1, 3) for c in codes])
    t = np.asarray(exposures, np.float64)
    if darks is not None:
        dark = np.stack([np.zeros((z.shape[1], 3), np.float32) if d is None else sensor.linear(d).reshape(-1, 3)
                         for d in darks])
    else:
        dark = np.zeros((1, 1, 3), np.float32)
    n = z.shape[1]
    e = np.empty((n, 3), np.float32)
    v = np.empty((n, 3), np.float32)
    used = np.empty((n, 3), np.int8)
    n_allsat = _merge_kernel(z, t, lin, qv, float(sensor.saturation * sensor.white), float(sensor.black),
                             float(sensor.near_black), float(sensor.full_well), float(sensor.read_noise ** 2),
                             float(sensor.saturation), dark, darks is not None, e, v, used, float(sensor.rel_var))
    return e.reshape(shape), v.reshape(shape), used.reshape(shape), n_allsat == n * 3


def merge_frames_reference(codes: list[np.ndarray], exposures: list[float], sensor: Sensor,
                           darks: list[np.ndarray | None] | None = None):
    """Numpy reference of merge_frames (module docstring, steps 1-3)."""
    j = len(codes)
    z = np.stack(codes)                                           # (J, H, W, 3)
    t = np.asarray(exposures, np.float32)[:, None, None, None]
    fw = np.float32(sensor.full_well)
    if sensor.is_float:
        x = z.astype(np.float32) / np.float32(sensor.white)
        sat = x >= np.float32(sensor.saturation)
        dark = np.zeros_like(sat)
    else:
        x = np.stack([sensor.linear(c) for c in codes])
        sat = z >= np.float32(sensor.saturation * sensor.white)
        dark = (z.astype(np.float32) - np.float32(sensor.black)) <= np.float32(sensor.near_black)
    if darks is not None:
        for k, d in enumerate(darks):
            if d is not None:
                x[k] -= (d.astype(np.float32) / np.float32(sensor.white) if sensor.is_float else sensor.linear(d))
    e = x * fw
    q = np.stack([sensor.quant_var_e(c) for c in codes])
    r2 = np.float32(sensor.read_noise ** 2)
    valid = ~sat & ~dark
    # pixels dark in every exposure keep their longest unsaturated exposure
    none = ~valid.any(axis=0)
    unsat_any = (~sat).any(axis=0)
    fallback = none & unsat_any
    if fallback.any():
        last = j - 1 - np.argmax((~sat)[::-1], axis=0)            # longest unsaturated exposure
        valid = valid | (fallback[None] & (np.arange(j)[:, None, None, None] == last[None]))
    rate = e / t
    rv = np.float32(sensor.rel_var)
    var_e = np.maximum(e, 0) + r2 + q + rv * e * e
    w = np.where(valid, t * t / var_e, 0).astype(np.float32)
    sw = w.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        est = (w * rate).sum(axis=0) / sw
        et = est[None] * t
        var_e = np.maximum(et, 0) + r2 + q + rv * et * et          # second pass: noise from the estimate
        w = np.where(valid, t * t / var_e, 0).astype(np.float32)
        sw = w.sum(axis=0)
        est = (w * rate).sum(axis=0) / sw
        var = 1.0 / sw
    all_sat = ~unsat_any
    if all_sat.any():
        est = np.where(all_sat, fw * np.float32(sensor.saturation) / t[0], est)
        var = np.where(all_sat, np.float32(np.inf), var)
    return est.astype(np.float32), var.astype(np.float32), valid.sum(axis=0).astype(np.int8), bool(all_sat.all())


REL_VAR_MAX = 0.01       # calibrate_rel_var's search range: a response error of at most 10 %


def calibrate_rel_var(m: Manifest, sensor: Sensor, n_stacks: int = 24, per_stack: int = 4096,
                      seed: int = 0) -> float:
    """The relative variance of each exposure's linearised value that the shot + read +
    quantisation model lacks (a recovered response's 1-3 % wiggles, docs/capture.md "Noise
    calibration"), from the exposures' mutual consistency: for a pixel with n >= 2 usable
    exposures, sum_j w_j (e_j / t_j - E)^2 is chi^2 with n - 1 degrees of freedom when the
    noise model is right. On up to `per_stack` pixels of each of `n_stacks` stacks spread
    over the capture, the smallest rel_var >= 0 whose pooled chi^2 / dof is <= 1 (bisection on
    log rel_var); 0 where the model is already consistent. Deterministic (seeded pixels)."""
    if sensor.is_float or len(m.stacks[0].frames) < 2:
        return 0.0
    rng = np.random.default_rng(seed)
    pick = np.unique(np.linspace(0, len(m.stacks) - 1, min(n_stacks, len(m.stacks))).astype(int))
    # without the curve's own error: the curve was fitted to make the exposures agree, so
    # their consistency cannot show it (docs/capture.md "Noise calibration")
    lin, qv = _tables(sensor, curve=False)
    samples = []
    for i in pick:
        st = m.stacks[i]
        if any(fr.dark is not None for fr in st.frames):
            continue
        codes = [_read_checked(fr, None, m.camera) for fr in st.frames]
        n = codes[0].shape[0] * codes[0].shape[1]
        idx = rng.choice(n, size=min(per_stack, n), replace=False)
        z = np.stack([c.reshape(-1, 3)[idx] for c in codes])
        samples.append((z, np.asarray([fr.exposure_s for fr in st.frames], np.float64)))
    if not samples:
        return 0.0

    def ratio(rv):
        chi = dof = 0.0
        for z, t in samples:
            n = z.shape[1]
            e = np.empty((n, 3), np.float32)
            v = np.empty((n, 3), np.float32)
            used = np.empty((n, 3), np.int8)
            out = np.zeros((n, 3))
            _merge_kernel(z, t, lin, qv, float(sensor.saturation * sensor.white), float(sensor.black),
                          float(sensor.near_black), float(sensor.full_well), float(sensor.read_noise ** 2),
                          float(sensor.saturation), np.zeros((1, 1, 3), np.float32), False, e, v, used, rv, out)
            ok = used >= 2
            chi += float(out[ok].sum())
            dof += float((used[ok] - 1).sum())
        return chi / dof if dof > 0 else 0.0

    if ratio(0.0) <= 1.0:
        return 0.0
    lo, hi = -10.0, float(np.log10(REL_VAR_MAX))
    if ratio(10.0 ** hi) > 1.0:
        return 10.0 ** hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if ratio(10.0 ** mid) > 1.0:
            lo = mid
        else:
            hi = mid
    return float(10.0 ** hi)


WHITE_TREND_PIXELS = 65536     # pixels (at most) the white's quadratic trend is fitted to


@functools.lru_cache(maxsize=8)
def _gauss_weights(s: float) -> np.ndarray:
    """The 1-D weights scipy.ndimage.gaussian_filter applies at sigma s (truncate 4), read-only
    (cached: every white reference of a capture is smoothed at one sigma)."""
    r = int(4.0 * s + 0.5)
    d = np.zeros(2 * r + 1)
    d[r] = 1.0
    g = gaussian_filter1d(d, s, mode="constant")
    g.setflags(write=False)
    return g


def _smooth(a: np.ndarray, s: float) -> np.ndarray:
    return gaussian_filter(a, s, mode="nearest")


def _smooth_sq(v: np.ndarray, s: float) -> np.ndarray:
    """sum_q K_pq^2 v_q for the 2-D filter K of `_smooth` as applied (mode "nearest": the taps
    past an edge fold onto the edge pixel, so there its weight is their sum, squared whole)."""
    g = _gauss_weights(s)
    r = len(g) // 2
    cs = np.cumsum(g)
    out = np.array(v, dtype=np.result_type(v.dtype, np.float32))
    for axis in (0, 1):
        n = out.shape[axis]
        if n == 1:
            continue
        edge_lo = np.take(out, [0], axis=axis)
        edge_hi = np.take(out, [n - 1], axis=axis)
        res = correlate1d(out, g * g, axis=axis, mode="constant", cval=0.0)
        rows = np.arange(min(r, n - 1) + 1)
        # output row i takes input row 0 with the weight of taps k <= -i, input row n - 1 with k >= n - 1 - i
        lo = cs[r - rows] ** 2 - g[r - rows] ** 2
        hi = (g.sum() - np.concatenate([[0.0], cs])[r + rows]) ** 2 - g[r + rows] ** 2
        shape = [1, 1]
        shape[axis] = len(rows)
        idx = [slice(None)] * 2
        idx[axis] = rows
        res[tuple(idx)] += lo.reshape(shape) * edge_lo
        idx[axis] = n - 1 - rows
        res[tuple(idx)] += hi.reshape(shape) * edge_hi
        out = res
    return out


def _quadratic_trend(f: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Least-squares quadratic surface in (x, y) through f's pixels `ok` (up to
    WHITE_TREND_PIXELS of them, on a regular stride), evaluated on the whole image; 0 with
    fewer than 6 pixels."""
    h, w = f.shape
    step = max(1, int(np.ceil(np.sqrt(h * w / WHITE_TREND_PIXELS))))
    u = (np.arange(w) - 0.5 * (w - 1)) / max(0.5 * (w - 1), 1.0)
    v = (np.arange(h) - 0.5 * (h - 1)) / max(0.5 * (h - 1), 1.0)
    sub = ok[::step, ::step]
    if sub.sum() < 6:
        return np.zeros((h, w))
    us, vs = np.broadcast_arrays(u[None, ::step], v[::step, None])
    a = np.stack([np.ones(int(sub.sum())), us[sub], vs[sub], us[sub] ** 2, us[sub] * vs[sub], vs[sub] ** 2], -1)
    c = np.linalg.lstsq(a, f[::step, ::step][sub].astype(np.float64), rcond=None)[0]
    return (c[0] + c[2] * v + c[5] * v * v)[:, None] + (c[1] + c[4] * v)[:, None] * u[None, :] + c[3] * (u * u)[None, :]


def smooth_white(ew: np.ndarray, varw: np.ndarray, s: float, rel) -> tuple[np.ndarray, np.ndarray]:
    """A merged white reference (H, W, 3) and its variance, Gaussian-smoothed at sigma s
    (pixels) -> (values, variances), float32 (docs/capture.md "The white reference's smoothing").

    Per channel: the white's quadratic trend Q (least squares) is kept and only the rest,
    ew - Q, is smoothed, so the smoothing has no bias where the fall-off is quadratic (a
    Gaussian's is (s^2 / 2) laplacian(f) inside the image and more at its edges, where
    "nearest" flattens a slope); pixels with infinite variance (saturated) get no weight
    (normalised convolution). The variance is that of the weights applied, pixel by
    pixel (`_smooth_sq`: the sum of their squares, the edges' folded taps included), for
    the noise independent between pixels, varw - rel ew^2; the part rel ew^2 (the
    response's error, common to neighbouring pixels at one code) is kept whole."""
    rel = np.asarray(rel, np.float32)
    out_e = np.empty(ew.shape, np.float32)
    out_v = np.empty(ew.shape, np.float32)
    for c in range(ew.shape[-1]):
        f = np.ascontiguousarray(ew[..., c], np.float32)
        rc = rel[..., c] if rel.ndim else rel
        ok = np.isfinite(varw[..., c]) & np.isfinite(f)
        q = _quadratic_trend(f, ok).astype(np.float32)
        if ok.all():
            noise = np.maximum(varw[..., c] - rc * f * f, np.float32(0))
            e = q + _smooth(f - q, s)
            var = _smooth_sq(noise, s)
        else:
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                noise = np.where(ok, np.maximum(varw[..., c] - rc * f * f, 0), 0).astype(np.float32)
                wsum = _smooth(ok.astype(np.float32), s)
                e = q + np.where(wsum > 0, _smooth(np.where(ok, f - q, 0).astype(np.float32), s) / wsum, 0)
                var = np.where(wsum > 0, _smooth_sq(noise, s) / (wsum * wsum), np.inf)
        out_e[..., c] = e
        out_v[..., c] = np.where(ok, var + rc * e * e, np.inf)
    return out_e, out_v


def merge_stack(m: Manifest, st: Stack, sensor: Sensor, shape):
    """Reflectance factors (H, W, 3) and variance of one stack (module docstring)."""
    codes = [_read_checked(fr, shape, m.camera) for fr in st.frames]
    darks = [(_read_checked(Frame(fr.dark, fr.exposure_s, fr.entry + ".dark"), codes[0].shape, m.camera)
              if fr.dark is not None else None) for fr in st.frames]
    e, var, _, all_sat = merge_frames(codes, [fr.exposure_s for fr in st.frames], sensor,
                                      darks if any(d is not None for d in darks) else None)
    if all_sat:
        raise InputError(f"all {len(codes)} exposures of this light direction are saturated everywhere "
                         f"({', '.join(fr.file.name for fr in st.frames)}); add shorter exposures or dim the lamp",
                         path=m.path, entry=st.frames[0].entry)
    if st.white is not None:
        wc = _read_checked(st.white, codes[0].shape, m.camera)
        wd = (_read_checked(Frame(st.white.dark, st.white.exposure_s, st.white.entry + ".dark"), wc.shape, m.camera)
              if st.white.dark is not None else None)
        ew, varw, _, wsat = merge_frames([wc], [st.white.exposure_s], sensor, [wd] if wd is not None else None)
        if wsat:
            raise InputError("the white reference is saturated everywhere; shoot it with a shorter exposure",
                             path=st.white.file, entry=st.white.entry)
        s = float(m.white_reference.get("smoothing_px", 0.0))
        if s > 0:
            # the response error (sensor.rel_var, sensor.curve_var) is the same for
            # neighbouring pixels of the flat white at one code: smoothing does not reduce it
            rel = np.float32(sensor.rel_var)
            if sensor.curve_var is not None:
                rel = rel + _lut(sensor.curve_var, wc)
            ew, varw = smooth_white(ew, varw, s, rel)
        scale = np.float32(m.white_reference.get("reflectance", 1.0) * st.light_dir[2])
        with np.errstate(divide="ignore", invalid="ignore"):
            r = scale * e / ew
            # var(a / b) ~ var(a) / b^2 + a^2 var(b) / b^4 (first order)
            vr = scale * scale * (var / (ew * ew) + e * e * varw / (ew * ew * ew * ew))
            vr = np.where(np.isfinite(var) & np.isfinite(varw) & (ew > 0), vr, np.inf)
        r = np.where(ew > 0, r, 0.0)
    else:
        k = np.float32(1.0 / float(m.camera["white_rate_e_per_s"]))
        r, vr = e * k, var * k * k
    return r.astype(np.float32), vr.astype(np.float32)


def input_files(m: Manifest) -> list[Path]:
    """Every file a merge of `m` reads: the manifest, images, darks, white references."""
    files = [m.path]
    for st in m.stacks:
        for fr in st.frames + ([st.white] if st.white is not None else []):
            files.append(fr.file)
            if fr.dark is not None:
                files.append(fr.dark)
    resp = m.camera.get("response")
    if isinstance(resp, dict):
        files.append(m.root / resp["file"])
    return files


def merge_capture(manifest, out, dtype: str = "float16", tile: int = 64, light_chunk: int | None = None,
                  quiet: bool = False, resume: bool = True, workers: int = 2, force: bool = False,
                  cluster=None) -> Path:
    """Merge a capture (manifest path or folder) into an observation store at `out`.

    Streams: one stack in memory at a time (plus one read ahead), one batch of lights in
    the store's buffer. Resumes `<out>.partial`, keeping the batches whose inputs are
    unchanged (takigi.capture.resume_keys). `out` may replace only an older observation
    store (another takigi output with `force`; never a user's folder, never an input:
    takigi.atomic.check_output). cluster: merge the batches on a Dask cluster ("local",
    "local:N", a scheduler address or a distributed.Client: takigi.capture.distributed,
    docs/cluster.md), the same store bit for bit. Returns the committed path."""
    check_chunking(tile, light_chunk)
    m = manifest if isinstance(manifest, Manifest) else load_manifest(manifest)
    check_output(out, OBSERVATION_STORE, inputs=input_files(m), force=force)
    first = _read_checked(m.stacks[0].frames[0], None, m.camera)
    shape = first.shape
    table, curve_var = resolve_response_var(m)
    sensor = _sensor(m, table)
    sensor.curve_var = curve_var
    sensor.rel_var = calibrate_rel_var(m, sensor)
    meta = {"source": "takigi capture merge", "manifest": str(m.path), "sample": m.sample,
            "noise_calibration": {"response_relative_sd": float(np.sqrt(sensor.rel_var)),
                                  "method": "exposures' mutual consistency (takigi.capture.merge.calibrate_rel_var)",
                                  "curve_relative_variance": None if curve_var is None else curve_var.tolist(),
                                  "curve_method": "the recovered curve's ML covariance "
                                                  "(takigi.capture.response.recover_response_from_stacks)"},
            "camera": {k: v for k, v in m.camera.items()},
            "response": None if table is None else table.round(8).tolist(),
            "white_reference": m.white_reference,
            "lights": [{"key": s.key, "theta_deg": s.theta_deg, "phi_deg": s.phi_deg,
                        "exposures_s": [f.exposure_s for f in s.frames]} for s in m.stacks]}
    h, w = shape[:2]
    writer = StoreWriter(out, m.light_dirs, m.view_dirs, h, w, dtype=dtype, tile=tile,
                         light_chunk=light_chunk, metadata=meta, resume=resume,
                         batch_keys=lambda lc: batch_keys(m, table if curve_var is None else
                                                          np.concatenate([table, curve_var]), dtype, lc))
    fmax = np.float32(np.finfo(np.dtype(dtype)).max)
    pending = writer.pending()
    if cluster is not None:     # the workers write the batches; nothing left for the loop below
        from takigi.capture.distributed import merge_on_cluster
        merge_on_cluster(cluster, m, sensor, shape, writer, pending, fmax, quiet=quiet)
        pending = writer.pending()
    todo = [(b, i) for b in pending for i in range(*writer.batch_range(b))]
    with progress("merging", total=len(todo), quiet=quiet or cluster is not None) as advance, \
            ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = {}

        def submit(k):
            if k < len(todo) and k not in futures:
                futures[k] = pool.submit(merge_stack, m, m.stacks[todo[k][1]], sensor, shape)

        for k in range(min(len(todo), max(1, workers))):
            submit(k)
        buf_o = buf_v = None
        for k, (b, i) in enumerate(todo):
            submit(k + max(1, workers))
            r, v = futures.pop(k).result()
            l0, l1 = writer.batch_range(b)
            if buf_o is None or buf_o.shape[0] != l1 - l0:
                buf_o = np.empty((l1 - l0, h, w, 3), np.float32)
                buf_v = np.empty((l1 - l0, h, w, 3), np.float32)
            buf_o[i - l0] = np.minimum(r, fmax)
            buf_v[i - l0] = v
            if i == l1 - 1:
                writer.write_batch(b, buf_o, buf_v)
            advance()
    return writer.commit(force=force)
