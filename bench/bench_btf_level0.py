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

from bench_btf_levels import errors, level0_normals, pair_set, texel_reflectance  # noqa: E402


def level0_error(btf, material, L, V):
    """Relative RMSE of level 0's stored lobes against the material, over pairs (L, V)."""
    from takigi.fit.extra_lobes import reference_reflectance
    from takigi.models import get_model
    model = get_model(btf.model)
    opts = dict(btf.model_options)
    lv = btf.levels[0]
    H, W = lv.shape
    num = den = 0.0
    views = np.unique(V, axis=0)
    for v in views:
        sel = np.all(V == v, axis=1)
        want = reference_reflectance(material, L[sel], tuple(v))            # (n, H, W, 3)
        for y in range(H):
            for x in range(W):
                got = texel_reflectance(model, opts, lv, y, x, L[sel], V[sel])
                t = np.nan_to_num(want[:, y, x])
                num += float(np.sum((got - t) ** 2))
                den += float(np.sum(t * t))
    return (num / den) ** 0.5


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
