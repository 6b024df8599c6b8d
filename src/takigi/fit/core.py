"""`takigi.fit.fit`: per-texel reflectance fit over an observation store, tile by tile.

The Python loop is over tiles; inside a tile every texel's Levenberg-Marquardt runs in
compiled code, one texel per thread (takigi.fit.kernel). Memory is bounded by one tile:
(lights x tile^2 x 3) observations plus their weights and the model's prediction.

Resume: with `out`, every finished tile is saved as `<out>.partial/tiles/<y0>_<x0>.npz`
(atomic); a rerun with the same settings on the same capture loads them and fits only the
rest. `fit_config.json` records the settings and the capture's identity (the store's
`identity`, a digest of what it was merged from; a digest of in-memory arrays): a rerun
with other settings or on another or re-merged capture is refused with a message, never
mixed (docs/formats/capture.md, "Resume"). Each texel's fit depends only on its own data,
so a resumed fit equals an uninterrupted one bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import threading
import time
from typing import NamedTuple

import numba
import numpy as np
from numba import njit, prange

from takigi import __version__
from takigi.atomic import MATERIAL, atomic_file, check_output, commit_dir, partial_dir, write_text_atomic
from takigi.capture.blocks import iter_tiles_by_block, tile_reader
from takigi.errors import InputError
from takigi.fit import extra_lobes, fitlights, kernel, noise as noise_mod
from takigi.fit.bundles import Lights, LMSetup, Observations, PreparedTile, TexelFits
from takigi.fit.init import SIGMA_DEFAULT, initialise_with
from takigi.fit.physical import drop_nonphysical
from takigi.fit.prefetch import prefetch, row
from takigi.fit.transpose import store_fence, transpose16, transpose16_stream
from takigi.material import ExtraLobes, Material
from takigi.models import geometry as geo, get_model

# Per-texel flags (bit field, diagnostics.exr "flags"; docs/fit.md)
FLAG_TOO_FEW = 1         # fewer than MIN_VALID usable lights: parameters are NaN
FLAG_DARK = 2            # no signal above noise: rho_d = rho_s = 0, N = +z, lobe nominal
FLAG_NAN = 4             # some observations were NaN/inf: excluded
FLAG_NEGATIVE = 8        # some observations were negative beyond noise: excluded
FLAG_NOT_CONVERGED = 16  # LM hit max_iter: parameters are the best found
FLAG_NO_LOBE = 32        # initialisation found no specular lobe (sigma, psi weakly determined)

N_PARAMS = 11            # 5 geometric + 6 colour
MIN_VALID = 16           # lights with all three channels usable, per texel
NEG_SIGMAS = 5.0
DARK_ABS = 1e-5          # reflectance factor below which an unweighted texel is dark
CHI2_RETRY = 3.0         # reduced chi^2 above which a texel is refitted from other starts
# Discrepancy floor (reflectance factor, 0.2 % of a white diffuser) added in quadrature to
# each observation's HDR standard deviation. Merged dark observations (shadowed, grazing)
# are measured to ~1e-5, far better than one analytic lobe per texel can represent them
# (sub-texel shadowing, facets' soft terminator); without a floor they dominate the
# weighted fit and pull the lobe off the bright data (docs/fit.md, "Weights": measured).
ERROR_FLOOR = 2e-3
NOISE_MODES = ("estimate", "given")   # fit(noise=...): takigi.fit.noise, or the variance as given


def holdout_mask(n_lights: int, holdout: float) -> np.ndarray:
    """True for held-out lights: a fixed selection, every k-th light by store index.

    holdout 0.2 -> k = 5: lights with index % 5 == 4. On the OGM grid (72 azimuths per
    elevation, 72 % 5 = 2) this takes every 25 deg of azimuth at each elevation with a
    shifting offset, so held-out lights cover all elevations and azimuths."""
    if holdout <= 0:
        return np.zeros(n_lights, dtype=bool)
    if not 0 < holdout < 0.5:
        raise InputError(f"must be in (0, 0.5), got {holdout}", entry="--holdout")
    k = int(round(1.0 / holdout))
    return (np.arange(n_lights) % k) == (k - 1)


def _capture_identity(capture) -> str | None:
    """What the capture is (Observations.identity), for the resume check; None where an
    Observations implementation has none."""
    ident = getattr(capture, "identity", None)
    return ident if isinstance(ident, str) else None


def _digest(*arrays) -> str:
    h = hashlib.sha1()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def fit(capture, model: str = "beckmann", *, out: str | os.PathLike | None = None, tile: int = 32,
        holdout: float = 0.0, max_iter: int = 100, options: dict | None = None, quiet: bool = False,
        source: str | None = None, lobes: int = 3, error_floor: float | None = None,
        noise: str = "estimate", force: bool = False, cluster=None,
        _stop_after_tiles: int | None = None) -> Material:
    """Fit the reflectance model to every texel of `capture` (an Observations).

    model: "beckmann" (default) or "paper"; options: the model's options (docs/models.md);
    out: a material directory to write (resumable); tile: tile edge in texels;
    holdout: fraction of lights left out of the fit and used to measure relighting error
    (fixed selection, `holdout_mask`); lobes: at most this many specular lobes per texel,
    added where the data demand them (takigi.fit.extra_lobes; 1 = the paper's single-lobe
    fit); error_floor: a discrepancy floor (reflectance-factor units, default ERROR_FLOOR)
    added in quadrature to every observation's standard deviation, weights
    1 / (var + error_floor^2) (docs/fit.md, "Weights"; 0 = pure inverse variance);
    noise: "estimate" (default): each texel's noise level is measured from the data
    (takigi.fit.noise) and, where the given variance (unit variance without one) disagrees
    with it by more than a factor noise.BAND, the weights become 1 / (s^2 var + error_floor^2),
    so that the multi-start and the extra-lobe tests read the cost in units of the real
    noise; "given": trust the variance as given (docs/fit.md, "Noise level");
    force: let `out` replace a takigi output of another kind (never a user's folder or
    the capture: takigi.atomic.check_output); cluster: fit the tiles on a Dask cluster
    ("local", "local:N", a scheduler address or a distributed.Client; needs a store and
    `out`: takigi.fit.distributed, docs/cluster.md), the same material bit for bit.
    Returns the Material, with metadata["summary"] (and extra_lobes if lobes > 1)."""
    from takigi.progress import progress

    m = get_model(model)
    opts = {**m.DEFAULT_OPTIONS, **(options or {})}
    bad = set(opts) - set(m.DEFAULT_OPTIONS)
    if bad:
        raise InputError(f"model {model!r} has no options {sorted(bad)}; it has {sorted(m.DEFAULT_OPTIONS)}",
                         entry="options")
    opt_g = float(bool(opts.get("shadowing", False)))
    opt_f = float(bool(opts.get("fresnel", False)))
    L, H, W, _ = capture.shape
    hold = holdout_mask(L, holdout)
    use = ~hold
    if use.sum() < MIN_VALID:
        raise InputError(f"the store has {L} lights ({use.sum()} used for the fit); the {model!r} model "
                         f"has {N_PARAMS} parameters per texel and the fit needs at least {MIN_VALID} lights. "
                         "Capture more light directions", path=source, entry="light_dirs")
    if tile < 1:
        raise InputError(f"must be >= 1, got {tile}", entry="tile")
    if not 1 <= int(lobes) <= extra_lobes.MAX_LOBES or int(lobes) != lobes:
        raise InputError(f"must be an integer in 1..{extra_lobes.MAX_LOBES}, got {lobes}", entry="lobes")
    lobes = int(lobes)
    J = lobes - 1
    error_floor = ERROR_FLOOR if error_floor is None else error_floor
    if not (np.isfinite(error_floor) and error_floor >= 0):
        raise InputError(f"must be a finite number >= 0 (reflectance factor), got {error_floor}", entry="error_floor")
    error_floor = float(error_floor)
    if noise not in NOISE_MODES:
        raise InputError(f"must be one of {', '.join(NOISE_MODES)}, got {noise!r}", entry="noise")
    ld = np.asarray(capture.light_dirs, dtype=np.float64)
    vd = np.asarray(capture.view_dirs, dtype=np.float64)
    config = {"format": "takigi-fit-partial-1", "model": model, "options": opts, "tile": tile,
              "holdout": holdout, "max_iter": max_iter, "lobes": lobes, "error_floor": error_floor, "noise": noise, "shape": [L, H, W],
              "directions": _digest(ld, vd), "takigi": __version__,
              # the data's digest only where a resume can need it (hashing in-memory arrays costs time)
              "capture": _capture_identity(capture) if out is not None else None}
    lights = fitlights.cached(config["directions"], ld, vd, use, m.NAME)
    # a store's chunks read once each, not once per fit tile they hold (takigi.capture.blocks)
    reader, block = tile_reader(capture, tile)
    tiles = list(iter_tiles_by_block(H, W, tile, block))
    part = None
    if out is not None:
        check_output(out, MATERIAL, inputs=[getattr(capture, "path", None)], force=force)
        part = partial_dir(out)
        cfg_path = part / "fit_config.json"
        if cfg_path.is_file():
            try:
                old = json.loads(cfg_path.read_text())
            except (OSError, ValueError) as exc:
                raise InputError(f"the interrupted fit's record is unreadable ({exc}); delete {part} to start "
                                 "over", path=cfg_path) from None
            new = json.loads(json.dumps(config))
            if not isinstance(old, dict):
                old = {}
            if old.get("capture") != new["capture"]:
                raise InputError("an interrupted fit of another capture is there (the observations differ: "
                                 "another store, or this one merged again since); its tiles cannot be "
                                 f"mixed with this capture's: delete {part} to start over, or fit into "
                                 "another output", path=part)
            if old != new:
                diff = sorted(k for k in config if old.get(k) != new.get(k))
                raise InputError(f"an interrupted fit with different settings ({', '.join(diff)}) is there; "
                                 "rerun with the same settings to resume, or delete it to start over",
                                 path=part)
        (part / "tiles").mkdir(parents=True, exist_ok=True)
        write_text_atomic(cfg_path, json.dumps(config, indent=2, sort_keys=True) + "\n")

    maps = {"theta": np.full((H, W, 5), np.nan), "rho": np.full((H, W, 6), np.nan),
            "cost": np.full((H, W), np.nan), "iterations": np.zeros((H, W), np.uint32),
            "status": np.zeros((H, W), np.uint8), "flags": np.zeros((H, W), np.uint16),
            "residual": np.full((H, W), np.nan), "chi2": np.full((H, W), np.nan),
            "n_obs": np.zeros((H, W), np.uint32), "theta_x": np.zeros((H, W, J, 5)),
            "rho_x": np.zeros((H, W, J, 3)), "lobes": np.ones((H, W), np.uint8),
            "noise_scale": np.full((H, W), np.nan)}
    hold_sums = np.zeros(3)
    t0 = time.perf_counter()
    fitted_now = 0
    resumed = 0
    on_cluster = None
    if cluster is not None:      # the workers write the tiles; the loop below loads them
        from takigi.fit.distributed import fit_on_cluster
        on_cluster = fit_on_cluster(cluster, capture, part, tiles, block, tile, lights, m.NAME,
                                    {"opt_g": opt_g, "opt_f": opt_f, "max_iter": max_iter, "lobes": lobes,
                                     "error_floor": error_floor, "noise": noise}, quiet=quiet,
                                    description=f"fitting {model} on the cluster")
    with progress(f"fitting {model}", total=len(tiles), quiet=quiet or on_cluster is not None) as advance:
        for (y0, y1, x0, x1) in tiles:
            tpath = None if part is None else part / "tiles" / f"{y0}_{x0}.npz"
            if tpath is not None and tpath.is_file():
                with np.load(tpath) as z:
                    res = {k: z[k] for k in z.files}
                resumed += 1
            else:
                obs, var = reader.read_tile(y0, y1, x0, x1)
                res = fit_tile(obs, var, lights, m, opt_g, opt_f, max_iter, lobes, error_floor, noise)
                fitted_now += 1
                if tpath is not None:
                    with atomic_file(tpath) as tmp:
                        with open(tmp, "wb") as fh:
                            np.savez(fh, **res)
            h, w = y1 - y0, x1 - x0
            for k in maps:
                maps[k][y0:y1, x0:x1] = res[k].reshape((h, w) + maps[k].shape[2:])
            hold_sums += res["hold"]
            advance()
            if _stop_after_tiles is not None and fitted_now >= _stop_after_tiles:
                raise KeyboardInterrupt("stopped by _stop_after_tiles (test hook)")
    if block:
        reader.release()
    if on_cluster is not None:   # tiles the workers fitted now were loaded above as if resumed
        fitted_now, resumed = fitted_now + on_cluster["fitted"], resumed - on_cluster["fitted"]
    elapsed = time.perf_counter() - t0

    th = maps["theta"]
    normal = geo.normal_from_slopes(th[..., 0], th[..., 1])
    mat = Material(rho_d=maps["rho"][..., :3].astype(np.float32), rho_s=maps["rho"][..., 3:].astype(np.float32),
                   normal=normal.astype(np.float32), psi=np.mod(th[..., 2], np.pi).astype(np.float32),
                   sigma_x=np.exp(th[..., 3]).astype(np.float32), sigma_y=np.exp(th[..., 4]).astype(np.float32),
                   model=model, residual=maps["residual"].astype(np.float32),
                   converged=(maps["status"] == kernel.STATUS_CONVERGED).astype(np.uint8),
                   flags=maps["flags"], metadata={"options": opts},
                   extra_lobes=_extra_lobes(maps, J) if J else None)
    mat.metadata["_maps"] = {"chi2": maps["chi2"], "iterations": maps["iterations"], "n_obs": maps["n_obs"],
                             "cost": maps["cost"], "noise_scale": maps["noise_scale"]}
    summary = _summary(maps, hold_sums, config, elapsed, fitted_now, resumed, source, hold)
    # lobes no measured light constrains (rho_s ~1e14 on reduced protocols) are not exported
    mat, dropped = drop_nonphysical(mat)
    summary["nonphysical_lobes_dropped"] = int(dropped.sum())
    if on_cluster is not None:
        summary["cluster"] = on_cluster["report"]
    mat.metadata["summary"] = summary
    if part is not None:
        from takigi.material_io import write_material_files
        write_material_files(part, mat, summary)
        for f in (part / "tiles").glob("*.npz"):
            f.unlink()
        (part / "tiles").rmdir()
        (part / "fit_config.json").unlink()
        commit_dir(out, MATERIAL, force=force)
    return mat


def _extra_lobes(maps, J):
    """takigi.material.ExtraLobes from the fit's extra-lobe maps; unfilled slots as ExtraLobes.empty."""
    H, W = maps["lobes"].shape
    e = ExtraLobes.empty(J, (H, W))
    for j in range(J):
        on = maps["lobes"] > j + 1
        t = maps["theta_x"][:, :, j]
        e.rho_s[j][on] = maps["rho_x"][:, :, j][on]
        e.normal[j][on] = geo.normal_from_slopes(t[..., 0], t[..., 1])[on]
        e.psi[j][on] = np.mod(t[..., 2], np.pi)[on]
        e.sigma_x[j][on] = np.exp(t[..., 3])[on]
        e.sigma_y[j][on] = np.exp(t[..., 4])[on]
    return e


def _summary(maps, hold_sums, config, elapsed, fitted_now, resumed, source, hold):
    flags = maps["flags"]
    ok = (flags & (FLAG_TOO_FEW | FLAG_DARK)) == 0
    names = {"too_few_lights": FLAG_TOO_FEW, "dark": FLAG_DARK, "nan_observations": FLAG_NAN,
             "negative_observations": FLAG_NEGATIVE, "not_converged": FLAG_NOT_CONVERGED,
             "no_lobe_found": FLAG_NO_LOBE}
    # medians over the fitted texels, NaN ignored (np.nanmedian's values, without its
    # masked copies), None where nothing is finite
    med = [float(np.median(v[~np.isnan(v)])) if np.isfinite(v).any() else None
           for v in (maps["cost"][ok], maps["residual"][ok], maps["chi2"][ok], maps["iterations"][ok].astype(float))]
    s = {"source": source, "settings": config, "texels": int(flags.size), "fitted_texels": int(ok.sum()),
         "flag_counts": {k: int(((flags & v) != 0).sum()) for k, v in names.items()},
         "converged_fraction": float((maps["status"][ok] == kernel.STATUS_CONVERGED).mean()) if ok.any() else None,
         "median_cost": med[0],
         "median_relative_rmse": med[1],
         "median_chi2": med[2],
         "median_iterations": med[3],
         "seconds_this_run": elapsed, "tiles_fitted_this_run": fitted_now, "tiles_resumed": resumed,
         "lobe_counts": {str(k): int(((maps["lobes"] == k) & ok).sum()) for k in range(1, config["lobes"] + 1)}}
    ns = maps["noise_scale"][ok]
    ns = ns[np.isfinite(ns)]
    if ns.size:
        # the data's noise against the weights' variance (takigi.fit.noise): median s^2 and
        # the share of texels whose weights were recalibrated (s^2 outside the band or no variance)
        s["noise"] = {"mode": config.get("noise", "given"), "median_scale": float(np.median(ns)),
                      "recalibrated_fraction": float(np.mean(ns != 1.0))}
    if hold.any():
        s["holdout"] = {"lights": int(hold.sum()), "selection": f"light index % {int(round(len(hold) / hold.sum()))} "
                        f"== {int(round(len(hold) / hold.sum())) - 1}",
                        "relative_rmse": float(np.sqrt(hold_sums[0] / hold_sums[1])) if hold_sums[1] > 0 else None,
                        "observations": int(hold_sums[2])}
    return s


def to_planar(a):
    """(P, L, 3) per-texel arrays as the fit's planar (P, 3, L) layout (C order): what
    _prepare_tile_rows writes and initialise_fast, kernel.lm_tile and
    extra_lobes.lm_tile_k read."""
    return np.ascontiguousarray(np.swapaxes(np.asarray(a), 1, 2))


def prepare_tile(obs, var, error_floor=ERROR_FLOOR):
    """A tile as fit_tile prepares it for the kernels, all lights fitted: obs, var (L, h, w, 3)
    -> y, w (P, 3, L) float32 planar, valid (P, L) and stats (P, 5) (`_prepare_tile_rows`)."""
    L, h, wd, _ = obs.shape
    P = h * wd
    out = prepared_tile(P, L, 0)
    _prepare_tile_rows(obs, var, np.arange(L), np.arange(0), _is_unweighted(var), out, float(error_floor) ** 2)
    return out.y, out.w, out.valid, out.stats


def prepared_tile(P, nu, nh):
    """A bundles.PreparedTile to be filled for P texels, nu fitted and nh held-out lights
    (y, w on a 64-byte line, for the preparation's streaming stores)."""
    return PreparedTile(aligned_empty((P, 3, nu), np.float32), aligned_empty((P, 3, nu), np.float32),
                        np.empty((P, nh, 3), np.float32), np.empty((P, nh, 3), np.float32),
                        np.empty((P, nu), np.bool_), np.empty(P, np.uint16), np.empty((P, 5)))


def prepare_weights(obs, var, floor2=0.0):
    """Weights 1/(var + floor2) for usable observations and per-texel flags (P,) for NaN /
    negative ones (floor2: the squared error floor, `fit`'s error_floor; 0 in the unweighted mode).

    obs, var (P, L, 3). Unusable: var inf / NaN / <= 0, obs NaN / inf, or obs < -5 sigma
    (with unit variance everywhere, the unweighted mode, any obs < 0)."""
    finite_o = np.isfinite(obs)
    good_var = np.isfinite(var) & (var > 0)
    unweighted = bool(np.all(var[good_var] == 1.0)) if good_var.any() else False
    with np.errstate(invalid="ignore", divide="ignore"):
        sig = np.sqrt(np.where(good_var, var, 1.0))
        neg = finite_o & good_var & ((obs < 0) if unweighted else (obs < -NEG_SIGMAS * sig))
        f2 = 0.0 if unweighted else floor2
        # float64 1 / (var + f2) rounded to float32, as the compiled preparation computes it
        w = np.where(good_var & finite_o & ~neg, 1.0 / (np.where(good_var, var, 1.0).astype(np.float64) + f2),
                     0.0).astype(np.float32)
    flags = np.zeros(obs.shape[0], np.uint16)
    flags |= np.where((~finite_o & good_var).any(axis=(1, 2)), FLAG_NAN, 0).astype(np.uint16)
    flags |= np.where(neg.any(axis=(1, 2)), FLAG_NEGATIVE, 0).astype(np.uint16)
    y = np.where(w > 0, obs, 0.0).astype(np.float32)
    return y, w, flags, unweighted


@njit(cache=True)
def _unit_var_scan(flat):
    """0: a usable variance other than 1 in flat; 1: only unit ones; 2: none usable."""
    seen = False
    for i in range(flat.shape[0]):
        x = flat[i]
        if np.isfinite(x) and x > 0.0:
            if x != 1.0:
                return 0
            seen = True
    return 1 if seen else 2


def _is_unweighted(var):
    """True if every usable variance (finite, > 0) is exactly 1 (from_arrays without variance).
    Stops at the first other variance; a window of a wider capture is scanned one light
    plane at a time, not copied whole (a copy of a windowed tile costs as much as a third of
    the preparation)."""
    var = np.asarray(var)
    planes = (var.reshape(-1),) if var.flags.c_contiguous or var.ndim < 2 else var
    seen = False
    for plane in planes:
        r = _unit_var_scan(np.ascontiguousarray(plane).reshape(-1))
        if r == 0:
            return False
        seen |= r == 1
    return seen


def prepare_tile_reference(obs, var, use_idx, hold_idx, floor2=0.0):
    """The numpy reference of the tile preparation (`_prepare_tile_rows`): obs, var
    (L, h, w, 3) -> y, w (P, Lu, 3) for the fitted lights use_idx, yh, wh (P, Lh, 3) for the
    held-out ones, flags (P,) and per texel stats = (lights with all channels usable,
    usable observations, sum y^2, sum w y^2, max y) over the fitted lights; sum w y^2 with
    the measurement's own 1 / var (no floor: it decides `dark`). The rules are
    `prepare_weights`'."""
    L, h, wd, _ = obs.shape
    P = h * wd
    o = np.moveaxis(np.asarray(obs), 0, 2).reshape(P, L, 3)
    v = np.moveaxis(np.asarray(var), 0, 2).reshape(P, L, 3)
    y, w, flags, unweighted = prepare_weights(o, v, floor2)
    ok = w > 0
    yu, wu, oku = y[:, use_idx], w[:, use_idx], ok[:, use_idx]
    vu = np.where(oku, v[:, use_idx], 1.0).astype(np.float64)
    y64 = yu.astype(np.float64)
    stats = np.stack([oku.all(axis=2).sum(axis=1), oku.sum(axis=(1, 2)), (y64 ** 2).sum(axis=(1, 2)),
                      np.where(oku, y64 ** 2 / vu, 0.0).sum(axis=(1, 2)),
                      np.where(oku, y64, 0.0).max(axis=(1, 2), initial=0.0)], axis=1)
    return yu, wu, y[:, hold_idx], w[:, hold_idx], flags, stats


PREP_VALUES = 49152    # scratch per array and light block, in values (192 KiB float32): a block holds
#                        PREP_VALUES // (3 w) lights, 512 for a 32-wide tile (longer runs of each
#                        texel's y / w rows are written faster)
PREP_PAD = 16          # scratch row padding (values): rows 7 cache lines apart, so the transpose's
#                        column reads spread over all L1 sets (384 B rows would share 1 set in 8)
PREP_AHEAD = 4         # lights prefetched ahead (each light's run is 12 w bytes, one light plane apart)


class _WeightRules(NamedTuple):
    """prepare_weights' rules as the compiled preparation reads them."""

    unweighted: bool     # unit variances throughout: weight 1, any obs < 0 unusable
    neg2: float          # NEG_SIGMAS^2: obs < -NEG_SIGMAS sigma  <=>  obs^2 > neg2 var (obs < 0)
    f2: float            # the squared error floor added to each variance (0 when unweighted)


class _RowScratch(NamedTuple):
    """One tile row's scratch in the compiled preparation (n = 3 w values per light):
    a light block's values tv and weights tw (lights, >= n) float32, and per-value
    accumulators (n,): sso sum y^2, chi sum y^2 / var, cnt usable count (int64), vmax max y
    (float32), bad FLAG_NAN | FLAG_NEGATIVE (int32)."""

    tv: np.ndarray
    tw: np.ndarray
    sso: np.ndarray
    chi: np.ndarray
    cnt: np.ndarray
    vmax: np.ndarray
    bad: np.ndarray


@njit(cache=True, error_model="numpy")
def _prep_block(obs, var, idx, j0, nj, r, rules, scratch, with_stats):
    """Values and weights of lights idx[j0:j0+nj] on tile row r (each light's row one
    contiguous run of n = 3 w values, taken as a view) into scratch.tv, scratch.tw, with the
    rules of prepare_weights (rules: a _WeightRules). The accumulators of scratch (a
    _RowScratch) take sso, chi, vmax and cnt over the fitted lights (with_stats only), bad
    over all lights. Returns the number of "plain" lights, whose every value is usable and
    counted there instead of in cnt.

    A light's run is plain when every var is in [2^-126, 2^125) and every obs finite and >= +0
    (one vectorised test on the bit patterns; 82 % of the runs of a synthetic 32 x 32 OGM
    tile): then no value is excluded or flagged, and the loop is only the copy, the weight
    and the sums. Other runs take the elementwise rules (selects, no branches). The weight
    is float64 1 / (var + f2) rounded to float32 in both paths, as in prepare_weights
    (bit-identical)."""
    unweighted, neg2, f2 = rules
    tv, tw, a_sso, a_chi, a_cnt, a_max, a_bad = scratch
    m = idx.shape[0]
    n = obs.shape[2] * obs.shape[3]
    one = np.float32(1.0)
    nplain = 0
    for j in range(nj):
        if j0 + j + PREP_AHEAD < m:      # the hardware prefetchers do not follow a light-plane stride
            on = row(obs, idx[j0 + j + PREP_AHEAD], r)
            vn = row(var, idx[j0 + j + PREP_AHEAD], r)
            for k in range(0, n + 15, 16):
                prefetch(on, min(k, n - 1))
                prefetch(vn, min(k, n - 1))
        li = idx[j0 + j]
        ol = row(obs, li, r)
        vl = row(var, li, r)
        tvj = tv[j]
        twj = tw[j]
        # plain: every obs in [+0, FLT_MAX] and var in [2^-126, 2^125) (1 / var a normal float32,
        # for the sum's quotient below), tested on the bit patterns (unsigned max reductions;
        # NaN, inf, negatives, -0.0 and subnormal or huge variances fail: they go the
        # elementwise way, where -0.0 is usable and kept as -0.0)
        ou = ol.view(np.uint32)
        vu = vl.view(np.uint32)
        mo = np.uint32(0)
        mv = np.uint32(0)
        for e in range(n):
            mo = max(mo, ou[e])
            mv = max(mv, np.uint32(vu[e] - np.uint32(0x00800000)))
        if (mo < np.uint32(0x7F800000)) & (mv < np.uint32(0x7D800000)):
            nplain += 1
            if with_stats:
                for e in range(n):
                    o = ol[e]
                    v32 = vl[e]
                    v = np.float64(v32)
                    tvj[e] = o
                    twj[e] = 1.0 / (v + f2)
                    o64 = np.float64(o)
                    a_sso[e] += o64 * o64
                    # 1 / var for the sum: float32 quotient (rel. error <= 2^-24) and one Newton
                    # step in float64 (error ~2^-48 + rounding): the sum to ~1e-14, not bit-exact
                    rv = np.float64(one / v32)
                    rv = rv * (2.0 - v * rv)
                    a_chi[e] += o64 * o64 * rv
                    a_max[e] = max(a_max[e], o)
            else:
                for e in range(n):
                    tvj[e] = ol[e]
                    twj[e] = 1.0 / (np.float64(vl[e]) + f2)
            continue
        for e in range(n):
            o = np.float64(ol[e])
            v = np.float64(vl[e])
            good_var = (v > 0.0) & (v < np.inf)               # finite and positive (NaN fails)
            fin = abs(o) < np.inf                             # finite (NaN fails)
            # o < -5 sigma  <=>  o^2 > 25 var for negative o (no square root; both sides exact in float64)
            neg = fin & good_var & (o < 0.0) & (unweighted | (o * o > neg2 * v))
            ok = good_var & fin & ~neg
            vv = v if ok else 1.0
            val = o if ok else 0.0
            tvj[e] = val
            twj[e] = 1.0 / (vv + f2) if ok else 0.0
            a_bad[e] |= (FLAG_NAN if good_var & ~fin else 0) | (FLAG_NEGATIVE if neg else 0)
            if with_stats:
                a_cnt[e] += 1 if ok else 0
                a_sso[e] += val * val
                a_chi[e] += val * val / vv
                a_max[e] = max(a_max[e], np.float32(val))
    return nplain


@njit(cache=True, error_model="numpy")
def _write_transposed(t, nj, n, out, row0, L, j0, stream):
    """out[(row0 + k) L + j0 + j] = t[j, k] for j < nj, k < n (out flat): one block of
    _prepare_tile_rows' scratch, light-major, into the planar tile's rows. 16 x 16 blocks
    by register transposes (takigi.fit.transpose), with streaming stores if stream (every
    16-value run of out then starts a 64-byte line: the caller checks), column block by
    column block, so that the stores run along 16 rows at a time; the edges element by element."""
    tf = t.reshape(-1)
    ld = t.shape[1]
    nj16 = nj - nj % 16
    n16 = n - n % 16
    for kb in range(0, n16, 16):
        for jb in range(0, nj16, 16):
            if stream:
                transpose16_stream(tf, jb * ld + kb, ld, out, (row0 + kb) * L + j0 + jb, L)
            else:
                transpose16(tf, jb * ld + kb, ld, out, (row0 + kb) * L + j0 + jb, L)
    for k in range(n16, n):
        o = out[(row0 + k) * L + j0:(row0 + k) * L + j0 + nj]
        for j in range(nj):
            o[j] = t[j, k]
    for k in range(n16):
        o = out[(row0 + k) * L + j0 + nj16:(row0 + k) * L + j0 + nj]
        for j in range(nj - nj16):
            o[j] = t[nj16 + j, k]


@njit(cache=True, error_model="numpy")
def _valid_bytes(tw, nj, nt, tb, nvalid):
    """tb[j, q] = 1 where all three weights tw[j, 3 q:3 q + 3] > 0 (light j of a block,
    texel q of its tile row), 0 elsewhere, for j < nj; nvalid[q] += the count."""
    for j in range(nj):
        t = tw[j]
        b = tb[j]
        for q in range(nt):
            vb = (t[3 * q] > 0) & (t[3 * q + 1] > 0) & (t[3 * q + 2] > 0)
            b[q] = vb
            nvalid[q] += vb


def _prepare_tile_rows(obs, var, use_idx, hold_idx, unweighted, out, floor2=0.0):
    """`_prepare_tile_rows_compiled` (the tile preparation) with its arguments in the forms a
    fit passes: the tile C order or a window of a C array with both arrays alike (other
    layouts copied to C order here), the light indices read-only int64 (as FitLights holds
    them), floor2 a float. numba compiles a function anew for each combination of argument
    types (layout and read-only-ness included): seven forms of this one cost ~40 s."""
    obs, var = _tile_layout(obs), _tile_layout(var)
    if obs.flags.c_contiguous != var.flags.c_contiguous:
        obs, var = np.ascontiguousarray(obs), np.ascontiguousarray(var)
    return _prepare_tile_rows_compiled(obs, var, _readonly_index(use_idx), _readonly_index(hold_idx),
                                       bool(unweighted), out, float(floor2))


def _tile_layout(a):
    """a (L, h, w, 3) as the compiled preparation reads it in place: C order, or a window whose
    texels are packed (a texel's three channels, a row's texels adjacent); else a C copy."""
    isz = a.itemsize
    if a.flags.c_contiguous or (a.strides[3] == isz and a.strides[2] == 3 * isz):
        return a
    return np.ascontiguousarray(a)


def _readonly_index(idx):
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    if idx.flags.writeable:
        idx = idx.view()
        idx.setflags(write=False)
    return idx


@njit(parallel=True, cache=True, error_model="numpy")
def _prepare_tile_rows_compiled(obs, var, use_idx, hold_idx, unweighted, out, floor2):
    """The tile preparation: `prepare_tile_reference`'s values and rules (tests hold them
    together) into out (bundles.PreparedTile): the fitted lights' y, w planar, (P, 3, L) C
    order (the held-out yh, wh stay (P, Lh, 3)), plus valid (P, L) C order = all three
    channels usable, blocked for the memory system. The tile is light-major (L, h, w, 3), C
    order or a window of a C array (read in place; other layouts are copied once); a work
    item is one tile row (`_prepare_row`, which makes every store into out), each light's
    share one contiguous run of 12 w bytes. Per block of lights (PREP_VALUES values per
    array, a multiple of 16 lights) `_prep_block` computes values and weights into scratch
    (reading the runs with a software prefetch PREP_AHEAD lights ahead), light-major. Where
    y and w start on a 64-byte line and L is a multiple of 16 (then so does every 16-light
    run: _tile_buffers allocates so, and the OGM's 2,160 lights, or 1,728 with a 0.2
    hold-out, are), the block is transposed into y, w in 16 x 16 register blocks with
    streaming stores (`_write_transposed`: whole 64-byte lines, not read for ownership
    first), and valid read off the weights' scratch light by light and transposed likewise
    (`_valid_bytes`); otherwise the block is written texel by texel (each texel's block one
    contiguous run of its rows, valid alongside). Timings of each choice:
    bench/results/fit_speed_log.md. valid is w > 0 on all channels, the same as "usable" (a
    usable weight is >= 1 / (FLT_MAX + f2) > 0 in float32), and stats[:, 0] counts it.
    Per-value sums are combined per texel at the end (their order differs from the
    reference's in rounding only). Returns whether y, w were streamed."""
    L, ht, wd, _ = obs.shape
    isz = obs.itemsize
    if not (obs.strides[3] == isz and obs.strides[2] == 3 * isz):
        obs = np.ascontiguousarray(obs)
    if not (var.strides[3] == isz and var.strides[2] == 3 * isz):
        var = np.ascontiguousarray(var)
    rules = _WeightRules(unweighted, NEG_SIGMAS * NEG_SIGMAS, 0.0 if unweighted else floor2)
    nb = max(16, PREP_VALUES // (wd * 3))       # lights per block, a multiple of 16
    nb -= nb % 16
    y, w = out.y, out.w
    stream = (y.ctypes.data % 64 == 0) & (w.ctypes.data % 64 == 0) & (use_idx.shape[0] % 16 == 0)
    for r in prange(ht):
        _prepare_row(obs, var, use_idx, hold_idx, rules, out, r, nb, stream)
    return stream


@njit(cache=True, error_model="numpy")
def _prepare_row(obs, var, use_idx, hold_idx, rules, out, r, nb, stream):
    """Tile row r of `_prepare_tile_rows` into out (bundles.PreparedTile): its lights in
    blocks of nb, streamed into y, w if stream."""
    y, w, yh, wh, valid, flags, stats = out
    wd = obs.shape[2]
    nu = use_idx.shape[0]
    nh = hold_idx.shape[0]
    yf, wf, vf = y.reshape(-1), w.reshape(-1), valid.reshape(-1).view(np.uint8)
    nt = wd                      # texels of this work item (tile row r), from p0
    n = 3 * nt
    p0 = r * wd
    a_sso = np.zeros(n)
    a_chi = np.zeros(n)
    a_cnt = np.zeros(n, np.int64)
    nvalid = np.zeros(nt, np.int64)
    a_max = np.zeros(n, np.float32)
    a_bad = np.zeros(n, np.int32)
    nplain = 0
    tv = np.empty((nb, n + PREP_PAD), np.float32)
    tw = np.empty((nb, n + PREP_PAD), np.float32)
    tb = np.empty((nb if stream else 0, nt), np.uint8)     # validity bytes of a block (streamed path)
    scratch = _RowScratch(tv, tw, a_sso, a_chi, a_cnt, a_max, a_bad)
    for part in range(2):
        idx = use_idx if part == 0 else hold_idx
        m = nu if part == 0 else nh
        for j0 in range(0, m, nb):
            nj = min(nb, m - j0)
            npl = _prep_block(obs, var, idx, j0, nj, r, rules, scratch, part == 0)
            if part == 0:
                nplain += npl
                # the fitted lights planar: y[p, c, j] (the LM and init read each
                # channel as one contiguous run)
                if stream:
                    _write_transposed(tv, nj, n, yf, 3 * p0, nu, j0, True)
                    _write_transposed(tw, nj, n, wf, 3 * p0, nu, j0, True)
                    _valid_bytes(tw, nj, nt, tb, nvalid)
                    _write_transposed(tb, nj, nt, vf, p0, nu, j0, False)
                else:
                    for q in range(nt):
                        # slices, so every index below is a non-negative loop counter (no wraparound code)
                        tq = tv[:nj, 3 * q:3 * q + 3]
                        wq = tw[:nj, 3 * q:3 * q + 3]
                        y0, y1, y2 = y[p0 + q, 0, j0:j0 + nj], y[p0 + q, 1, j0:j0 + nj], y[p0 + q, 2, j0:j0 + nj]
                        w0, w1, w2 = w[p0 + q, 0, j0:j0 + nj], w[p0 + q, 1, j0:j0 + nj], w[p0 + q, 2, j0:j0 + nj]
                        vs = valid[p0 + q, j0:j0 + nj]
                        cnt = 0
                        for j in range(nj):
                            y0[j] = tq[j, 0]
                            y1[j] = tq[j, 1]
                            y2[j] = tq[j, 2]
                            a = wq[j, 0]
                            b = wq[j, 1]
                            c = wq[j, 2]
                            w0[j] = a
                            w1[j] = b
                            w2[j] = c
                            vb = (a > 0) & (b > 0) & (c > 0)
                            vs[j] = vb
                            cnt += vb
                        nvalid[q] += cnt
            else:
                for q in range(nt):
                    tq = tv[:nj, 3 * q:3 * q + 3]
                    wq = tw[:nj, 3 * q:3 * q + 3]
                    ys = yh[p0 + q, j0:j0 + nj]
                    ws = wh[p0 + q, j0:j0 + nj]
                    for j in range(nj):
                        for c in range(3):
                            ys[j, c] = tq[j, c]
                            ws[j, c] = wq[j, c]
    if stream:
        store_fence()            # the streaming stores visible before the next parallel region reads them
    for q in range(nt):
        p = p0 + q
        flags[p] = a_bad[3 * q] | a_bad[3 * q + 1] | a_bad[3 * q + 2]
        stats[p, 0] = nvalid[q]
        stats[p, 1] = a_cnt[3 * q] + a_cnt[3 * q + 1] + a_cnt[3 * q + 2] + 3 * nplain
        stats[p, 2] = a_sso[3 * q] + a_sso[3 * q + 1] + a_sso[3 * q + 2]
        stats[p, 3] = a_chi[3 * q] + a_chi[3 * q + 1] + a_chi[3 * q + 2]
        stats[p, 4] = max(a_max[3 * q], max(a_max[3 * q + 1], a_max[3 * q + 2]))


def retry_texels(cost, nobs, active):
    """Indices of the texels `_multistart` refits: active, with reduced chi^2 > CHI2_RETRY
    after the first LM (cost 1/2 sum w r^2; nobs: usable observations per texel)."""
    chi2 = 2.0 * cost / np.maximum(nobs - N_PARAMS, 1)
    return np.flatnonzero(active & (chi2 > CHI2_RETRY))


def retry_starts(y, valid, h):
    """`_multistart`'s three other starting geometries, a list of (n, 5) theta (slopes a, b,
    psi, log sigma_x, log sigma_y) for texels y (n, 3, L) with valid (n, L); h (L, 3) the
    half vectors: a narrow (sigma 0.05) and a broad (0.2) isotropic lobe on the brightest
    valid observation's half vector, and a narrow one on the flat normal. From the data
    alone (not the first fit), so another solver can be given the same (bench/bench_fit.py)."""
    Y = np.where(valid, y.mean(axis=1), -np.inf)
    peak = np.argmax(Y, axis=1)
    sa, sb = h[peak, 0] / h[peak, 2], h[peak, 1] / h[peak, 2]
    starts = []
    for a, b, sig in ((sa, sb, 0.05), (sa, sb, 0.2), (0.0, 0.0, 0.05)):
        t = np.empty((len(y), 5))
        t[:, 0], t[:, 1] = a, b
        t[:, 2] = 0.0
        t[:, 3] = t[:, 4] = np.log(sig)
        starts.append(t)
    return starts


def _multistart(obs, valid, setup, active, fits, nobs=None):
    """Refit poorly fitted texels (`retry_texels`) from three other starting points
    (`retry_starts`) and keep, per texel, the lowest cost among the converged refits (so the
    result never gets worse; a refit that runs out of iterations is creeping along a
    degenerate valley, e.g. a lobe narrower than the light spacing, and is not taken).
    obs: the tile's bundles.Observations (planar); setup: its bundles.LMSetup; fits: its
    bundles.TexelFits, updated in place; nobs (P,): usable observations per texel (counted
    from the weights if not given).

    The moment-based initialisation puts a texel whose sub-facets form two or more lobes
    between them; these starts put the lobe on the brightest observation's half vector
    (narrow and broad) or on the flat normal, where a single lobe may explain more of the
    data. Deterministic, so resume is unaffected."""
    if nobs is None:
        nobs = (obs.w > 0).sum(axis=(1, 2))
    idx = retry_texels(fits.cost, nobs, active)
    if idx.size == 0:
        return
    sub = Observations(np.ascontiguousarray(obs.y[idx]), np.ascontiguousarray(obs.w[idx]))
    n = len(idx)
    for t in retry_starts(sub.y, valid[idx], setup.h):
        refit = TexelFits.zeros(n, t)
        with numba.parallel_chunksize(1):
            kernel.lm_tile(sub, setup.lights, setup.config, setup.max_iter, np.ones(n, bool), refit)
        better = (refit.cost < fits.cost[idx]) & (refit.status == kernel.STATUS_CONVERGED)
        fits.replace(idx[better], t[better], refit.rho[better], refit.cost[better], refit.status[better],
                     refit.diag[better], refit.iterations[better])


@njit(cache=True)
def _texel_classes(stats, unweighted, flags):
    """(too_few, dark, active) (P,) bool from the preparation's stats, with FLAG_TOO_FEW and
    FLAG_DARK set in flags: too few lights with all channels usable (< MIN_VALID); dark, of
    the others: unweighted, the largest value below DARK_ABS, else consistent with zero
    reflectance under the noise model (chi^2 of R = 0 within 5 sd of its n_obs mean);
    active: neither. One compiled pass (as numpy, eight array operations after the
    preparation's kernel cost ~0.3 ms of a 32 x 32 tile)."""
    P = stats.shape[0]
    too_few = np.empty(P, np.bool_)
    dark = np.empty(P, np.bool_)
    active = np.empty(P, np.bool_)
    for p in range(P):
        tf = stats[p, 0] < MIN_VALID
        n = stats[p, 1]
        if unweighted:
            dk = stats[p, 4] < DARK_ABS
        else:
            dk = stats[p, 3] <= n + 5.0 * np.sqrt(2.0 * max(n, 1.0))
        dk = dk and not tf
        too_few[p] = tf
        dark[p] = dk
        active[p] = not (tf or dk)
        flags[p] |= (FLAG_TOO_FEW if tf else 0) | (FLAG_DARK if dk else 0)
    return too_few, dark, active


def _weights_in_float32_range(stats, error_floor):
    """(P,) bool: texels whose weights w = 1 / (var + f^2) and |w y| are bounded by the error
    floor f > 0 below kernel.MIXED_W_MAX, so that the mixed LM needs no pass to check: w <= 1/f^2
    (w = 1 in the unweighted mode), w y <= max y x that (stats[:, 4]: the largest usable y),
    and for a kept negative y >= -5 sqrt(var), |w y| <= 5 sqrt(var) / (var + f^2) <= 2.5 / f."""
    f = float(error_floor)
    if not f > 0.0:
        return np.zeros(stats.shape[0], np.bool_)
    lim = kernel.MIXED_W_MAX
    wmax = max(1.0, 1.0 / f ** 2)        # unweighted captures (unit variance, no floor): w = 1
    with np.errstate(invalid="ignore", over="ignore"):
        return (wmax <= lim) & (2.5 / f <= lim) & (stats[:, 4] * wmax <= lim)


_WORKSPACE = threading.local()


def aligned_empty(shape, dtype, align=64):
    """np.empty(shape, dtype) whose data start on an `align`-byte boundary (numpy aligns
    large arrays to 16 bytes only): a view into a slightly larger buffer."""
    dtype = np.dtype(dtype)
    n = int(np.prod(shape))
    raw = np.empty(n * dtype.itemsize + align, np.uint8)
    off = -raw.ctypes.data % align
    return raw[off:off + n * dtype.itemsize].view(dtype).reshape(shape)


def _tile_buffers(P, nu, nh):
    """One tile's prepared observations, a bundles.PreparedTile (flags and stats fresh): y, w
    (P, 3, nu), yh, wh (P, nh, 3) float32 and valid (P, nu) are views of buffers kept per
    thread and reused by its next tile (and next fit) with the same light counts: fresh 2 x 26 MB arrays per 32 x 32 tile of 2,160 lights
    would cost about a third of the preparation in first-touch page faults. The preparation
    overwrites every element, so
    nothing carries over; per thread (a threaded Dask worker's tiles do not share); the
    memory stays with the thread until `free_tile_buffers`. y and w start on a 64-byte line
    (aligned_empty), for the preparation's streaming stores."""
    buf = getattr(_WORKSPACE, "buffers", None)
    if buf is None or buf[0] != (nu, nh) or buf[1].shape[0] < P:
        buf = ((nu, nh), aligned_empty((P, 3, nu), np.float32), aligned_empty((P, 3, nu), np.float32),
               np.empty((P, nh, 3), np.float32), np.empty((P, nh, 3), np.float32), np.empty((P, nu), np.bool_))
        _WORKSPACE.buffers = buf
    y, w, yh, wh, valid = (b[:P] for b in buf[1:])
    return PreparedTile(y, w, yh, wh, valid, np.empty(P, np.uint16), np.empty((P, 5)))


def free_tile_buffers():
    """Release this thread's tile scratch (`_tile_buffers`; ~85 MB for 32 x 32 tiles of 2,160 lights)."""
    _WORKSPACE.buffers = None


def fit_tile(obs, var, lights, m, opt_g, opt_f, max_iter, lobes=1, error_floor=ERROR_FLOOR, noise="given"):
    """Fit one tile. obs, var (L, h, w, 3) as read_tile returns them; lights: the fit's
    takigi.fit.fitlights.FitLights (its lights, fitted / held-out split and their constants);
    m: the model module; weights 1 / (var + error_floor^2) (`fit`), recalibrated to the data's
    noise where `noise` is "estimate" (takigi.fit.noise; "given": as given). Returns a dict of
    per-texel arrays (P = h*w, row-major) and hold = (sse, sum obs^2, n) on held-out lights.
    A pure function of its arguments (resume and a distributed fit rely on it)."""
    # dynamic scheduling (one work item per grab) for every kernel below: per-texel cost
    # varies, and on a shared machine a statically split parallel region waits for its
    # slowest thread (one context for the whole tile: each costs ~50 us to enter)
    with numba.parallel_chunksize(1):
        return _fit_tile(obs, var, lights, m, opt_g, opt_f, max_iter, lobes, error_floor, noise)


def _fit_tile(obs, var, lights, m, opt_g, opt_f, max_iter, lobes, error_floor, noise="given"):
    L, h, w, _ = obs.shape
    P = h * w
    setup = LMSetup.of(lights.l, lights.v, lights.h, m, opt_g, opt_f, lights.const_view, max_iter)
    # planar: (texel, channel, light); reused scratch, every element written below
    prep = _tile_buffers(P, len(lights.use_idx), len(lights.hold_idx))
    unweighted = _is_unweighted(var)
    _prepare_tile_rows(obs, var, lights.use_idx, lights.hold_idx, unweighted, prep, float(error_floor) ** 2)
    y, wt, yh, wh, valid, flags, stats = prep
    nobs = stats[:, 1]
    too_few, dark, active = _texel_classes(stats, unweighted, flags)
    # the data's own noise level; weights recalibrated where the variance disagrees with it
    f2_prep = 0.0 if unweighted else float(error_floor) ** 2
    noise_scale = np.full(P, np.nan)
    if noise == "estimate":
        noise_scale = noise_mod.calibrate_tile(y, wt, active, lights.l, f2_prep, float(error_floor) ** 2, unweighted)
    if active.all():    # no copy of the tile's observations in the common case
        theta, has_lobe, theta_alt = initialise_with(y, valid, lights.init, alt=True)
        flags[~has_lobe] |= FLAG_NO_LOBE
    else:
        theta = np.zeros((P, 5))
        theta_alt = np.full((P, 5), np.nan)
        if active.any():
            th0, has_lobe, th_alt = initialise_with(y[active], valid[active], lights.init, alt=True)
            theta[active] = th0
            theta_alt[active] = th_alt
            flags[np.flatnonzero(active)[~has_lobe]] |= FLAG_NO_LOBE
    fits = TexelFits.zeros(P, theta)
    _, rho, cost, iters, status, diag = fits
    obs_tile = prep.fitted
    # where no lobe stood out but the residual still peaks, the lobe's moments are a second
    # start: the LM starts from whichever fits better (init.ALT_NOISE, docs/fit.md step 3)
    took = np.empty(P, np.bool_)
    theta_start = theta.copy()
    kernel.lm_tile(obs_tile, setup.lights, setup.config, max_iter, active, fits, True,
                   _weights_in_float32_range(stats, error_floor), theta_alt, took)
    theta_start[took] = theta_alt[took]
    _multistart(obs_tile, valid, setup, active, fits, nobs)
    # lobes that shrank between the lights: refit within the light set's resolution (docs/fit.md step 5)
    extra_lobes.widen_needles(obs_tile, setup, active, theta_start, fits, lights.log_sigma_floor)
    theta_x, rho_x, n_lobes = extra_lobes.add_lobes(obs_tile, valid, setup, active, nobs, fits, lobes,
                                                    log_floor=lights.log_sigma_floor)
    flags |= np.where(active & (status == kernel.STATUS_MAXITER), FLAG_NOT_CONVERGED, 0).astype(np.uint16)
    # dark texels: black, flat, nominal lobe; too-few: NaN (documented in docs/fit.md)
    theta[dark] = [0.0, 0.0, 0.0, np.log(SIGMA_DEFAULT), np.log(SIGMA_DEFAULT)]
    rho[dark] = 0.0
    theta[too_few] = np.nan
    rho[too_few] = np.nan
    cost[~active] = np.nan
    # residual maps on the fitted lights (the LM kernel returns its final sums; the
    # predictions of the inactive texels are 0, so sse = sso there)
    sso = stats[:, 2]
    sse = np.where(active, diag[:, 0], sso)
    with np.errstate(invalid="ignore", divide="ignore"):
        residual = np.where(too_few, np.nan, np.sqrt(sse / sso))
        chi2 = np.where(too_few, np.nan, 2.0 * cost / np.maximum(nobs - extra_lobes.n_params(n_lobes), 1))
    hold_sums = np.zeros(3)
    if len(lights.hold_idx):
        ph = np.zeros((P, len(lights.hold_idx), 3))
        held_out = Lights(lights.l_hold, lights.v_hold, lights.h_hold)
        kernel.model_tile(held_out, setup.config, np.nan_to_num(theta), np.nan_to_num(rho), ph)
        ph += extra_lobes.extra_prediction(held_out, setup.config, theta_x, rho_x, n_lobes)
        mh = (wh > 0) & ~too_few[:, None, None]
        hold_sums[:] = (np.sum(np.where(mh, (ph - yh) ** 2, 0.0)), np.sum(np.where(mh, yh.astype(np.float64) ** 2, 0.0)),
                        mh.sum())
    return {"theta": theta, "rho": rho, "cost": cost, "iterations": iters.astype(np.uint32),
            "status": status.astype(np.uint8), "flags": flags, "residual": residual, "chi2": chi2,
            "n_obs": nobs.astype(np.uint32), "hold": hold_sums, "theta_x": theta_x, "rho_x": rho_x,
            "lobes": n_lobes, "noise_scale": noise_scale}
