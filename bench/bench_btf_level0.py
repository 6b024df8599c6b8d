"""The pyramid at its default K on a multi-lobe fit: level 0 against the material, levels 1-4
against the box average of level 0 (issue 23, item 5; docs/btf.md "Default K").

Material: a takigi.sim swatch (kinran by default) rendered on the OGM protocol through
`takigi.sim.noise_free` with the HDR noise of takigi.fit.accuracy.hdr_noise, fitted by
`takigi.fit.fit` with its defaults (up to 3 lobes per texel). Level 0 of each pyramid is
evaluated from its stored lobes by bench/bench_btf_levels.texel_reflectance (the model's
numpy `reflectance` per stored slot, the diffuse term as docs/formats/btf.md states it;
nothing of takigi.btf's evaluator) and compared with the material's own reference
(takigi.fit.extra_lobes.reference_reflectance) on bench_btf_levels' pair set (Fibonacci
lights x 7 views plus the mirror pairs of level 0's lobes). Levels 1-4: bench_btf_levels.errors
against the box average of the default pyramid's level 0 (= the material).

    python bench/bench_btf_level0.py --size 32
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_btf_levels import errors, level0_normals, pair_set  # noqa: E402


def level0_error(btf, material, L, V):
    """Relative RMSE of level 0's stored lobes against the material, over pairs (L, V) (n, 3):
    both evaluated with the model's numpy `reflectance`, vectorised over pairs and texels --
    level 0 as bench_btf_levels.texel_reflectance does per texel (each filled slot's lobe
    from its stored slope, sigma, psi, rho_s; the diffuse term t rho_d max(l.n_hat, 0) where
    v.n_hat > 0), the material as extra_lobes.reference_reflectance does (its lobes, the
    diffuse term with lobe 1)."""
    from takigi.models import get_model
    model = get_model(btf.model)
    opts = dict(btf.model_options)
    l = np.asarray(L, np.float64)[:, None, None, :]
    v = np.asarray(V, np.float64)[:, None, None, :]
    lv = btf.levels[0]
    nh = lv.diffuse_normal.astype(np.float64)
    nh = nh / np.linalg.norm(nh, axis=-1, keepdims=True)
    ci, co = np.sum(l * nh, -1), np.sum(v * nh, -1)
    got = lv.diffuse_length.astype(np.float64)[None, ..., None] * lv.rho_d.astype(np.float64)[None] * \
        np.where((ci > 0) & (co > 0), ci, 0.0)[..., None]
    for k in range(lv.weight.shape[2]):
        m = lv.slope_mean[..., k, :].astype(np.float64)
        n = np.concatenate([m, np.ones(m.shape[:-1] + (1,))], -1)
        n = n / np.linalg.norm(n, axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            r = model.reflectance(l, v, n[None], lv.psi[..., k].astype(np.float64)[None],
                                  lv.sigma[..., k, 0].astype(np.float64)[None],
                                  lv.sigma[..., k, 1].astype(np.float64)[None], np.zeros(3),
                                  lv.rho_s[..., k, :].astype(np.float64)[None], **opts)
        got = got + np.where((lv.weight[..., k] > 0)[None, ..., None], np.nan_to_num(r), 0.0)
    want = 0.0
    mopts = dict(material.metadata.get("options", {}))
    zero = np.zeros(material.shape + (3,))
    for k, (rs, n, psi, sx, sy) in enumerate(material.lobes()):
        rd = material.rho_d if k == 0 else zero
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            r = model.reflectance(l, v, np.asarray(n, np.float64)[None], np.asarray(psi, np.float64)[None],
                                  np.asarray(sx, np.float64)[None], np.asarray(sy, np.float64)[None],
                                  np.asarray(rd, np.float64)[None], np.asarray(rs, np.float64)[None], **mopts)
        if k > 0:
            r = np.where(np.any(np.asarray(rs) != 0, axis=-1)[None, ..., None], r, 0.0)
        want = want + np.nan_to_num(r)
    return float(np.sqrt(np.sum((got - want) ** 2) / np.sum(want ** 2)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kind", default="kinran")
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--levels", default="1,2,3,4")
    a = ap.parse_args(argv)
    from takigi.btf import build_pyramid, naive_pyramid
    from takigi.btf.pyramid import default_lobes
    from takigi.capture import from_arrays
    from takigi.fit import fit
    from takigi.fit.accuracy import hdr_noise
    from takigi.fit.synthetic import ogm_light_dirs
    from takigi.sim import noise_free, simulate_swatch
    t0 = time.perf_counter()
    ld = ogm_light_dirs()
    sw = simulate_swatch(a.kind, a.size, 0)
    R = noise_free(sw, ld)
    obs, var = hdr_noise(R, np.random.default_rng(0))
    mat = fit(from_arrays(obs, ld, variance=var), quiet=True)
    counts = np.bincount(mat.lobe_count().ravel(), minlength=4)[1:]
    t1 = time.perf_counter()
    K = default_lobes(mat)
    btfs = {f"default K = {K}": build_pyramid(mat)}
    if K != 2:
        btfs["K = 2"] = build_pyramid(mat, lobes=2)
    btfs[f"default K = {K}, refined"] = build_pyramid(mat, refine=True)
    L, V = pair_set(level0_normals(btfs[f"default K = {K}"].levels[0]))
    print(f"{a.kind} {a.size} x {a.size}, fit {t1 - t0:.0f} s, lobes per texel 1 / 2 / 3: "
          f"{' / '.join(map(str, counts))}; {len(L)} light/view pairs\n")
    print("| pyramid | level 0 vs material |")
    print("|---|---|")
    for name, b in btfs.items():
        print(f"| {name} | {level0_error(b, mat, L, V):.2e} |")
    levels = [int(s) for s in a.levels.split(",")]
    methods = {"naive": naive_pyramid(mat), **btfs}
    err = errors(btfs[f"default K = {K}"], methods, levels, L, V)
    print("\nlevels 1-4 against the box average of level 0 (relative RMSE):\n")
    print("| level | " + " | ".join(methods) + " | " + " | ".join(f"{n} / naive" for n in btfs) + " |")
    print("|---|" + "---|" * (len(methods) + len(btfs)))
    for l in levels:
        print(f"| {l} | " + " | ".join(f"{err[n][l]:.4f}" for n in methods) + " | "
              + " | ".join(f"{err[n][l] / err['naive'][l]:.3f}" for n in btfs) + " |")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
