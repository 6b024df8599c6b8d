"""A fixed set of fits whose every output map is saved, to compare two versions of the fit.

Refactoring the fit must not change its results beyond float rounding. This script fits
four fixed captures, each exercising one path of the fit, and writes every map to an
.npz; `--compare A.npz B.npz` prints, per map, the largest relative difference
|a - b| / max(|a|, |b|, tiny) and whether the two are bit-identical:

- `synthetic`: single-lobe beckmann texels with their variance (takigi.fit.synthetic),
  OGM protocol, hold-out 0.2, default options: the mixed-precision single-lobe LM;
- `kinran`: the virtual gonioreflectometer's kinran swatch (takigi.sim, 3 x 3 sub-facet
  lobes per texel) with HDR-merge noise: multi-start, needles and the K-lobe LM;
- `unweighted`: the same kinran texels without a variance (noise estimated per texel);
- `paper`: the paper model (the float64 single-lobe path).

    python bench/fit_regression.py -o before.npz          # with one version's src on PYTHONPATH
    python bench/fit_regression.py -o after.npz           # with the other's
    python bench/fit_regression.py --compare before.npz after.npz
"""

from __future__ import annotations

import argparse

import numpy as np


def captures(size):
    from takigi.capture.observations import from_arrays
    from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
    from takigi.sim import noise_free, simulate_swatch

    ld = ogm_light_dirs()
    rng = np.random.default_rng(5)
    yield "synthetic", render(random_parameters((size, size), rng), ld, rng=rng), {}
    sw = simulate_swatch("kinran", size=size, seed=3)
    R = noise_free(sw, ld)
    var = (0.01 * R) ** 2 + 2e-5 * np.abs(R) + 5e-4 ** 2
    obs = (R + np.random.default_rng(7).normal(size=R.shape) * np.sqrt(var)).astype(np.float32)
    yield "kinran", from_arrays(obs, ld, variance=var.astype(np.float32)), {}
    yield "unweighted", from_arrays(obs, ld), {}
    yield "paper", from_arrays(obs[:, : size // 2, : size // 2], ld, variance=var[:, : size // 2, : size // 2]
                               .astype(np.float32)), {"model": "paper", "lobes": 1}


def run(size):
    from takigi.fit import fit

    out = {}
    for name, cap, kw in captures(size):
        mat = fit(cap, holdout=0.2, quiet=True, **kw)
        maps = {"rho_d": mat.rho_d, "rho_s": mat.rho_s, "normal": mat.normal, "psi": mat.psi,
                "sigma_x": mat.sigma_x, "sigma_y": mat.sigma_y, "residual": mat.residual, "flags": mat.flags,
                **{k: v for k, v in mat.metadata["_maps"].items()}}
        if mat.extra_lobes is not None:
            e = mat.extra_lobes
            for f in ("rho_s", "normal", "psi", "sigma_x", "sigma_y"):
                maps["extra_" + f] = np.asarray(getattr(e, f))
        maps["holdout_rmse"] = np.array(mat.metadata["summary"]["holdout"]["relative_rmse"])
        for k, v in maps.items():
            out[f"{name}/{k}"] = np.asarray(v)
        print(name, "held-out", maps["holdout_rmse"], "lobes", mat.metadata["summary"]["lobe_counts"], flush=True)
    return out


def compare(a_path, b_path):
    a, b = np.load(a_path), np.load(b_path)
    worst = 0.0
    for k in sorted(set(a.files) | set(b.files)):
        if k not in a.files or k not in b.files:
            print(f"{k:32s} only in {'B' if k in b.files else 'A'}")
            continue
        x, y = a[k].astype(np.float64), b[k].astype(np.float64)
        same = np.array_equal(x, y, equal_nan=True)
        nan_same = np.array_equal(np.isnan(x), np.isnan(y))
        with np.errstate(invalid="ignore"):
            d = np.abs(x - y) / np.maximum(np.maximum(np.abs(x), np.abs(y)), 1e-30)
        rel = float(np.nanmax(d)) if d.size and np.isfinite(d).any() else 0.0
        worst = max(worst, rel)
        print(f"{k:32s} {'identical' if same else f'max rel diff {rel:.3g}'}{'' if nan_same else '  NaN pattern differs'}")
    print(f"worst relative difference {worst:.3g}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-o", "--out", help="write the maps here (.npz)")
    ap.add_argument("--size", type=int, default=16, help="texels per side of each capture")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"))
    args = ap.parse_args()
    if args.compare:
        compare(*args.compare)
        return
    np.savez(args.out, **run(args.size))


if __name__ == "__main__":
    main()
