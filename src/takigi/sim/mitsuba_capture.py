"""A capture folder from the path-traced gonioreflectometer (docs/capture.md, "The
path-traced gonioreflectometer"): `takigi capture simulate --renderer mitsuba`.

Same folder format and camera model as takigi.sim.capture (OGM layout, white references,
manifest written by takigi.capture.ogm.import_ogm), so `takigi capture merge` and
`takigi fit` run on it unchanged; the reflectance factors under each protocol light come
from takigi.sim.mitsuba_render instead of the model's own lobes:

    <out>/manifest.json, images/, white/    as takigi.sim.capture
    <out>/heldout.npz                       the evaluation truth (below)
    <out>/simulation.json                   renderer, swatch, protocol, camera, spp

heldout.npz: the path-traced reflectance factors **before the camera** (no noise, no
quantisation) under `n_heldout` lights that are not in the protocol (theta and phi half a
protocol step off its grid; `heldout_lights`), at `heldout_spp` samples per texel, the
mean of two independent renders of half the samples each (their difference estimates the
truth's own Monte Carlo noise: `mc_rel` = sqrt(sum (a - b)^2 / 4 / sum R^2)); plus the
region map (takigi.sim.mitsuba_render.SwatchRenderer.region_map) and the feature fraction.

Written as <out>.partial and renamed when complete (takigi.atomic); rerunning an
interrupted simulation renders again (the renders, not the PNG writing, are the cost, and
a render is deterministic for its seed, so the result is the same).
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from takigi.atomic import SIMULATION, atomic_file, check_output, commit_dir, partial_dir, write_text_atomic
from takigi.capture.protocol import Protocol, ogm_protocol
from takigi.errors import InputError
from takigi.frames import dir_from_angles_deg
from takigi.progress import progress
from takigi.sim.camera import Camera

TEXEL_M = 50e-6       # physical texel size (the camera model's lamp fall-off across the sample)
HELDOUT_FORMAT = "takigi.heldout"


def heldout_lights(protocol: Protocol, n: int = 24) -> np.ndarray:
    """(n, 3) light directions off the protocol's grid: theta and phi half a step off the
    protocol's (theta in (0, theta_max]), every k-th of that offset grid so that n remain
    spread over all elevations and azimuths (k coprime to the azimuth count)."""
    th = np.unique(np.round(protocol.theta_deg, 6))
    ph = np.unique(np.round(protocol.phi_deg, 6))
    dt = float(np.diff(th).min()) if len(th) > 1 else 10.0
    dp = float(np.diff(ph).min()) if len(ph) > 1 else 30.0
    t_off = th + dt / 2
    t_off = t_off[t_off <= th.max() + 1e-9] if len(th) > 1 else t_off
    t, p = np.meshgrid(t_off, ph + dp / 2, indexing="ij")
    t, p = t.ravel(), p.ravel()
    if n >= len(t):
        return dir_from_angles_deg(t, p)
    k = max(1, len(t) // n)
    while np.gcd(k, len(ph)) != 1 and k > 1:
        k -= 1
    idx = (np.arange(n) * k) % len(t)
    return dir_from_angles_deg(t[idx], p[idx])


def render_heldout(renderer, light_dirs, spp: int, seed: int) -> dict:
    """The truth under light_dirs (module docstring): mean of two half-sample renders."""
    half = max(1, int(np.ceil(np.sqrt(spp / 2))) ** 2)
    a = np.stack([renderer.render(l, _truth_seed(seed, i, 0), spp=half) for i, l in enumerate(light_dirs)])
    b = np.stack([renderer.render(l, _truth_seed(seed, i, 1), spp=half) for i, l in enumerate(light_dirs)])
    r = 0.5 * (a + b)
    mc = float(np.sqrt(np.sum((a - b) ** 2) / 4 / max(np.sum(r.astype(np.float64) ** 2), 1e-30)))
    return {"reflectance": r.astype(np.float32), "light_dirs": np.asarray(light_dirs, np.float64),
            "spp": 2 * half, "mc_rel": mc}


def _truth_seed(seed, i, half):
    return int((int(seed) * 2_000_003 + 104_729 * (i + 1) + 13 * half + 7) % (2 ** 31 - 1))


def save_heldout(path, truth: dict, region, frac, regions, kind) -> None:
    with atomic_file(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, format=np.array(HELDOUT_FORMAT), version=np.array(1), kind=np.array(kind),
                                reflectance=truth["reflectance"], light_dirs=truth["light_dirs"],
                                view_dir=np.array([0.0, 0.0, 1.0]), spp=np.array(truth["spp"]),
                                mc_rel=np.array(truth["mc_rel"]), region=region.astype(np.int16),
                                feature_fraction=frac.astype(np.float32), regions=np.array(regions))


def load_heldout(path) -> dict:
    """heldout.npz as a dict (module docstring); an InputError naming the file otherwise."""
    try:
        z = np.load(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the held-out truth ({exc}); expected heldout.npz written by "
                         "`takigi capture simulate --renderer mitsuba`", path=path) from None
    with z:
        if str(z.get("format", "")) != HELDOUT_FORMAT:
            raise InputError(f"not a held-out truth file (format != {HELDOUT_FORMAT!r})", path=path)
        d = {k: z[k] for k in z.files}
    d["regions"] = tuple(str(r) for r in d["regions"])
    return d


def simulate_mitsuba_capture(out: str | os.PathLike, kind: str = "kinran", size: int = 16, seed: int = 0,
                             protocol: Protocol | None = None, camera: Camera | None = None, spp: int = 256,
                             max_depth: int = 6, n_heldout: int = 24, heldout_spp: int | None = None,
                             response: str = "recover", white_reflectance: float = 0.99,
                             white_smoothing_px: float = 3.0, quiet: bool = False, png_level: int = 1,
                             workers: int = 2, force: bool = False, weave=None) -> Path:
    """Path-trace a `kind` swatch (takigi.sim.weave_geometry.KINDS) under every protocol
    light and write a capture folder (module docstring). spp: samples per texel of the
    capture's renders; heldout_spp: of the truth (default 4 spp); weave: a ready
    WeaveScene instead of `kind`, `size`, `seed` (e.g. mitsuba_render.lambert_plane, the
    energy check). Returns the folder."""
    from takigi.capture.ogm import import_ogm
    from takigi.sim.capture import _write_png, image_name
    from takigi.sim.mitsuba_render import SwatchRenderer
    from takigi.sim.weave_geometry import build

    out = Path(out)
    check_output(out, SIMULATION, force=force)
    protocol = protocol or ogm_protocol()
    camera = camera or Camera()
    if camera.bit_depth not in (8, 12, 14):
        raise InputError(f"bit depth must be 8, 12 or 14, got {camera.bit_depth}", entry="bit_depth")
    if int(n_heldout) != n_heldout or n_heldout < 1:
        raise InputError(f"must be a whole number >= 1, got {n_heldout}", entry="n_heldout")
    heldout_spp = 4 * spp if heldout_spp is None else heldout_spp
    weave = weave if weave is not None else build(kind, size, seed)
    kind = weave.kind
    renderer = SwatchRenderer(weave, spp=spp, max_depth=max_depth)
    h = w = weave.size
    size_m = (w * TEXEL_M, h * TEXEL_M)
    part = partial_dir(out)
    if part.exists():
        import shutil
        shutil.rmtree(part)
    (part / "images").mkdir(parents=True)
    (part / "white").mkdir(parents=True)
    params = {"format": "takigi.simulation", "version": 1, "renderer": "mitsuba", "kind": kind,
              "size": [h, w], "seed": seed, "texel_m": TEXEL_M, "spp": renderer.spp, "max_depth": max_depth,
              "triangles": weave.triangle_count, "camera": camera.manifest_camera(response),
              "exposures_s": list(protocol.exposures_s), "n_lights": len(protocol),
              "white_reflectance": white_reflectance, "regions": list(weave.regions)}
    region, frac = renderer.region_map()
    truth = render_heldout(renderer, heldout_lights(protocol, n_heldout), heldout_spp, seed)
    params["heldout"] = {"n": int(n_heldout), "spp": truth["spp"], "mc_rel": truth["mc_rel"]}
    write_text_atomic(part / "simulation.json", json.dumps(params, indent=1))
    save_heldout(part / "heldout.npz", truth, region, frac, weave.regions, kind)

    # the lights as the manifest will name them (whole degrees): render what the merge reads
    theta = np.round(protocol.theta_deg)
    phi = np.round(protocol.phi_deg)
    light_dirs = dir_from_angles_deg(theta, phi)
    exposures = np.asarray(protocol.exposures_s)
    k = camera.white_rate_e_per_s

    def shoot(li, r_light):
        """White reference and every exposure of light li (as takigi.sim.capture, own RNG)."""
        t, p = theta[li], phi[li]
        rng = np.random.default_rng([seed, li])
        fall = camera.falloff(light_dirs[li], h, w, size_m)[..., None]
        wrate = white_reflectance * light_dirs[li][2] * fall * k * np.ones((1, 1, 3))
        ok = np.flatnonzero(float(wrate.max()) * exposures <= 0.75 * camera.full_well_e)
        jw = int(ok[-1]) if ok.size else 0
        _write_png(part / "white" / image_name(t, p, jw), camera.expose(wrate, exposures[jw], rng), png_level)
        rate = np.maximum(r_light, 0.0) * fall * k
        for j, ex in enumerate(exposures):
            _write_png(part / "images" / image_name(t, p, j), camera.expose(rate, ex, rng), png_level)

    with progress("path tracing", total=len(light_dirs), quiet=quiet) as advance, \
            ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        jobs = []
        for li, r in renderer.render_many(light_dirs, seed=seed):
            jobs.append(pool.submit(shoot, li, r))
            if len(jobs) >= 2 * max(1, workers):
                jobs.pop(0).result()
            advance()
        for j in jobs:
            j.result()
    import_ogm(part, exposures_s=protocol.exposures_s, camera=camera.manifest_camera(response),
               sample={"name": f"path-traced {kind}", "width_m": size_m[0], "height_m": size_m[1],
                       "width_px": w, "height_px": h},
               white_reference={"reflectance": white_reflectance, "smoothing_px": white_smoothing_px})
    return commit_dir(out, SIMULATION, force=force)
