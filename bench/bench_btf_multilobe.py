"""What extra specular lobes (Material.extra_lobes) cost the pyramid build, against the
baseline of the same material with its primary lobe only, measured in the same run.

Level 0: a random material (every texel a different lobe, as bench_btf_speed) whose extra
slots are filled in a share `--fill` of the texels with their own random lobes. Rows:
- baseline: build_pyramid(single-lobe material, K = 2) and its level 0 alone;
- 2 lobes, K = 2: every texel's lobes fit (level 0 is placement only);
- 3 lobes, K = 2: texels with 3 lobes are reduced to 2 at level 0 by the pyramid's EM
  (takigi.btf.reduce.reduce_texel_lobes); the coarser levels start from 2 slots as ever;
- 3 lobes, K = 3: placement only, 3 slots all the way.
Also the level-0 reflectance error of the K = 2 build of the 3-lobe material against
takigi.relight (the price of the reduction) on a few lights, and the pyramid quality on
two-facet gold texels (primary + one extra lobe tilted +-20 degrees, which is which
alternating in 2 x 2 blocks): relative L2 error per level against the footprint mean of
the exact level 0 (takigi.btf.quality.truth_btf), naive mipmap as the baseline. Best of
--repeat runs.

Last, the real chain (`--fit N`, default 24; 0 skips): the simulator's kinran N x N under
a reduced OGM protocol (theta step 6, phi step 10), 1 % + 1e-3 Gaussian noise with that
variance, `takigi.fit.fit(lobes=3)` written to disk and read back, then takigi.relight
with and without the extra lobes against the simulator's noise-free reflectance (what
dropping the extra lobes would cost), and level 0 of K = 2 and K = 3 builds (store and
float16 web export) against relight.

    python bench/bench_btf_multilobe.py [--size 512] [--fill 0.5] [--repeat 3] [--fit 24]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from timing import best

sys.path.insert(0, str(Path(__file__).resolve().parent))


def multi_lobe(size: int, slots: int, fill: float, seed: int = 0):
    from bench_btf_speed import random_material

    from takigi.material import ExtraLobes
    mat = random_material(size, seed)
    if slots == 0:
        return mat
    rng = np.random.default_rng(seed + 1)
    e = ExtraLobes.empty(slots, (size, size))
    for j in range(slots):
        on = rng.uniform(size=(size, size)) < fill
        k = int(on.sum())
        n = rng.normal(size=(k, 3)) * [0.3, 0.3, 1.0]
        n[:, 2] = np.abs(n[:, 2]) + 0.5
        e.normal[j][on] = n / np.linalg.norm(n, axis=-1, keepdims=True)
        e.rho_s[j][on] = rng.uniform(0.01, 1, (k, 3))
        e.psi[j][on] = rng.uniform(0, np.pi, k)
        e.sigma_x[j][on] = rng.uniform(0.03, 0.4, k)
        e.sigma_y[j][on] = rng.uniform(0.03, 0.4, k)
    mat.extra_lobes = e
    return mat


def two_facet(size: int, tilt_deg: float = 20.0, seed: int = 4):
    """Gold texels with two facets tilted +-tilt about y (primary + one extra lobe)."""
    from takigi.material import ExtraLobes, Material
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size]
    sgn = np.where((x // 2 + y // 2) % 2 == 0, 1.0, -1.0)
    a = np.tan(np.deg2rad(tilt_deg))
    n = np.stack([sgn * a + 0.02 * rng.normal(size=(size, size)), 0.02 * rng.normal(size=(size, size)),
                  np.ones((size, size))], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    f = np.float32
    rho_s = np.broadcast_to(np.array([0.95, 0.72, 0.30], f), (size, size, 3)).copy()
    full = lambda v: np.full((size, size), v, f)  # noqa: E731
    mat = Material(rho_d=np.broadcast_to(np.array([0.10, 0.075, 0.03], f), (size, size, 3)).copy(), rho_s=rho_s,
                   normal=n.astype(f), psi=full(0.3), sigma_x=full(0.07), sigma_y=full(0.11), model="beckmann")
    mat.extra_lobes = ExtraLobes(rho_s=rho_s[None].copy(), normal=(n * [-1.0, 1.0, 1.0]).astype(f)[None],
                                 psi=full(0.3)[None], sigma_x=full(0.07)[None], sigma_y=full(0.11)[None])
    return mat


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--fill", type=float, default=0.5, help="share of texels whose extra slot is filled")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fit", type=int, default=24, metavar="N", help="real-chain section size (0: skip)")
    args = ap.parse_args(argv)
    import takigi
    from takigi.btf import build_pyramid, evaluate_level
    from takigi.btf.pyramid import level0_from_material

    mats = {"1 lobe": multi_lobe(args.size, 0, args.fill), "2 lobes": multi_lobe(args.size, 1, args.fill),
            "3 lobes": multi_lobe(args.size, 2, args.fill)}
    build_pyramid(multi_lobe(8, 2, 1.0), lobes=2)          # compile the numba kernels outside the timings
    rows = [("1 lobe", 2, "baseline"), ("2 lobes", 2, ""), ("3 lobes", 2, "level 0 reduced where 3 > K"),
            ("3 lobes", 3, "")]
    res = []
    for name, K, note in rows:
        m = mats[name]
        t0, _ = best(lambda: level0_from_material(m, K), args.repeat)
        tt, btf = best(lambda: build_pyramid(m, lobes=K), args.repeat)
        res.append((name, K, note, t0, tt, btf))
    base_l0, base_total = res[0][3], res[0][4]
    print(f"level 0: {args.size} x {args.size}, extra slots filled in {100 * args.fill:.0f}% of texels; "
          f"best of {args.repeat}")
    print("| material | K | texels with > K lobes | level 0 (s) | ratio | whole pyramid (s) | ratio | note |")
    print("|---|---|---|---|---|---|---|---|")
    for name, K, note, t0, tt, btf in res:
        over = float(np.mean(mats[name].lobe_count() > K))
        print(f"| {name} | {K} | {100 * over:.1f}% | {t0:.3f} | {t0 / base_l0:.2f} | {tt:.2f} | {tt / base_total:.2f} "
              f"| {note} |")
    # what the level-0 reduction costs in reflectance (K = 2 of the 3-lobe material) vs K = 3 (exact)
    m = mats["3 lobes"]
    crop = m.select((slice(0, 64), slice(0, 64)))
    lights = np.array([[0.0, 0.0, 1.0], [0.5, 0.2, 0.84], [-0.3, 0.6, 0.74], [0.7, -0.4, 0.59]])
    view = (0.2, -0.1, 0.97)
    ref = np.moveaxis(takigi.relight(crop, lights, view).astype(np.float64), 0, 2)
    print()
    print("level-0 reflectance vs takigi.relight, 64 x 64 crop, 4 lights: relative L2 error")
    for K in (2, 3):
        got = evaluate_level(build_pyramid(crop, lobes=K, levels=1), 0, lights, view)
        e = np.sqrt(np.sum((got - ref) ** 2) / np.sum(ref ** 2))
        print(f"  3 lobes, K = {K}: {e:.2e}")
    from takigi.btf import naive_pyramid
    from takigi.btf.quality import format_table, relative_errors, truth_btf
    tf = two_facet(64)
    methods = {"naive": naive_pyramid(tf), "K=1 LEAN": build_pyramid(tf, lobes=1), "K=2": build_pyramid(tf, lobes=2)}
    print()
    print("two-facet gold texels 64 x 64 (2 lobes each): relative L2 error per level, 256 lights x 7 views")
    print(format_table(relative_errors(truth_btf(tf), methods, [0, 1, 2, 3, 4], n_lights=256), baseline="naive"))
    if args.fit:
        fitted_chain(args.fit)
    return 0


def fitted_chain(size: int) -> None:
    """The real chain: simulate -> fit(lobes=3) -> material_io -> relight / build / web (docstring)."""
    import inspect
    import tempfile

    import takigi
    from takigi.btf import build_pyramid, evaluate_level, export_web, read_web
    from takigi.capture import from_arrays
    from takigi.fit import fit
    from takigi.frames import dir_from_angles_deg
    from takigi.material_io import read_material
    from takigi.sim import noise_free, simulate_swatch
    print()
    if "lobes" not in inspect.signature(fit).parameters:
        print("real chain: this takigi.fit has no `lobes` (multi-lobe fit); skipped")
        return
    th, ph = np.meshgrid(np.arange(0.0, 88.0, 6.0), np.arange(0.0, 360.0, 10.0), indexing="ij")
    keep = (th > 0) | (ph == 0)                       # one direction at the zenith
    lights = dir_from_angles_deg(th[keep], ph[keep])
    R = np.asarray(noise_free(simulate_swatch("kinran", size=size, seed=0), lights), np.float64)
    var = (0.01 * R) ** 2 + 1e-3 ** 2
    obs = R + np.random.default_rng(0).normal(size=R.shape) * np.sqrt(var)
    cap = from_arrays(obs.astype(np.float32), lights, variance=var.astype(np.float32))
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        fit(cap, model="beckmann", quiet=True, lobes=3, out=Path(tmp) / "mat")
        tf = time.perf_counter() - t
        m = read_material(Path(tmp) / "mat")
        counts = np.bincount(m.lobe_count().ravel(), minlength=4)[1:4]
        print(f"real chain: simulated kinran {size} x {size}, {len(lights)} lights, fit(lobes=3) {tf:.1f} s; "
              f"texels with 1 / 2 / 3 lobes: {' / '.join(str(int(c)) for c in counts)}")
        single = read_material(Path(tmp) / "mat")
        single.extra_lobes = None
        Rm = takigi.relight(m, lights)
        print("| relight of the fitted material | relative L2 vs noise-free R |")
        print("|---|---|")
        for name, r in (("all lobes", Rm), ("primary lobe only (extra lobes dropped)", takigi.relight(single, lights))):
            print(f"| {name} | {np.sqrt(np.sum((r - R) ** 2) / np.sum(R ** 2)):.4f} |")
        ref = np.moveaxis(Rm.astype(np.float64), 0, 2)
        print()
        print("| K | level-0 texels merged (> K lobes) | level 0 vs relight, store | web float16 |")
        print("|---|---|---|---|")
        for K in (2, 3):
            btf = build_pyramid(m, lobes=K)
            export_web(btf, Path(tmp) / f"web{K}")
            errs = []
            for b in (btf, read_web(Path(tmp) / f"web{K}")):
                ev = evaluate_level(b, 0, lights, (0.0, 0.0, 1.0))
                errs.append(np.sqrt(np.sum((ev - ref) ** 2) / np.sum(ref ** 2)))
            print(f"| {K} | {btf.source['level0_merged_texels']} | {errs[0]:.2e} | {errs[1]:.2e} |")


if __name__ == "__main__":
    sys.exit(main())
