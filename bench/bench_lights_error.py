"""Light-set error against the exact sum over panorama pixels (issue 5, "Error, the proof").

For each real panorama (shared/data/polyhaven-hdri-1k), each method and N in {8, 16, 20, 32, 64}:
relative RMS error of the diffuse term (irradiance over 2048 normals on the sphere) and of
specular lobes (normalised anisotropic Beckmann, sigma 0.05..0.4 incl. anisotropic, over
(normal, tangent, view) triples), see takigi.lighting.error. Baseline: median cut
(Debevec 2005), measured in the same run; the ratio lloyd_sh / median_cut is printed.
At N = 20 two ablations separate the parts of lloyd_sh: median cut + spread + SH, and
Lloyd cells as point lights without SH.

    python bench/bench_lights_error.py [--data DIR] [--specular 2048] [--plot docs/img/lights_error.png]
                                       [--check-reference] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from takigi.lighting.error import (DEFAULT_LOBES, exact_diffuse, exact_specular, lights_diffuse, lights_specular,
                                   make_samples, relative_rms)
from takigi.lighting.panorama import read_panorama
from takigi.lighting.sampling import lloyd_sh, median_cut

ROOT = Path(__file__).resolve().parents[1]
NAMES = ["venice_sunset", "dikhololo_night", "kiara_1_dawn", "forest_slope"]
NS = [8, 16, 20, 32, 64]


def score(ls, samples, ed, es, use_sh=True, use_spread=True):
    d = float(relative_rms(lights_diffuse(ls, samples, use_sh=use_sh), ed))
    s = relative_rms(lights_specular(ls, samples, DEFAULT_LOBES, use_spread=use_spread), es)
    return d, s


def fire_section(samples, n_frames: int = 20) -> None:
    """The bonfires' paper form: what temporal coherence costs. Fixed cells (takigi.fire: one
    Lloyd partition of the time-mean panorama, per-frame powers) against sampling each frame
    afresh (lloyd_sh per frame, lights jump) and median cut per frame, on the 20 frame panoramas."""
    from takigi.lighting.fire import build_fire
    from takigi.lighting.lightset import LightSet
    from takigi.lighting.panorama import Panorama

    doc = build_fire(n_frames=n_frames, n_lights=20)
    seq = doc["panorama_frames"]
    fixed = seq["_lights"]
    irr = np.array(seq["irradiance"])
    rows = {"fixed cells (coherent, takigi.fire)": [], "lloyd_sh per frame (lights jump)": [],
            "median_cut per frame": []}
    jump = []
    prev = None
    for k, rgb in enumerate(seq["_panoramas"]):
        pano = Panorama(rgb)
        ed = exact_diffuse(pano, samples)
        es = exact_specular(pano, samples)
        ls_fixed = LightSet(fixed.directions, irr[k], fixed.solid_angle, fixed.spread)
        ls_free = lloyd_sh(rgb, 20, with_sh=False)
        for name, ls in zip(rows, (ls_fixed, ls_free, median_cut(rgb, 20))):
            rows[name].append(score(ls, samples, ed, es))
        if prev is not None:   # how far the free sampler's lights move between frames (matched greedily)
            c = np.clip(ls_free.directions @ prev.T, -1, 1)
            jump.append(np.degrees(np.arccos(c.max(axis=1))).max())
        prev = ls_free.directions
    print(f"## bonfires: {n_frames} frames of the lighting panorama seen from the stage, 20 lights\n")
    print("| sampling | diffuse (mean over frames) | spec mean (mean over frames) | spec 0.05 | spec 0.4 |")
    print("|---|---|---|---|---|")
    for name, v in rows.items():
        d = np.mean([x[0] for x in v])
        sp = np.mean([x[1] for x in v], axis=0)
        print(f"| {name} | {d:.4f} | {sp.mean():.3f} | {sp[0]:.3f} | {sp[3]:.3f} |")
    print(f"\nlloyd_sh per frame: the largest frame-to-frame move of a light is {max(jump):.2f} degrees "
          "(fixed cells: 0 by construction)\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "polyhaven-hdri-1k"))
    ap.add_argument("--diffuse", type=int, default=2048, help="normals for the diffuse term")
    ap.add_argument("--specular", type=int, default=2048, help="(normal, tangent, view) triples")
    ap.add_argument("--plot", help="write the error-vs-N plot here (PNG)")
    ap.add_argument("--check-reference", action="store_true",
                    help="also measure the reference's own error against the all-pixel sum (slow)")
    ap.add_argument("--quick", action="store_true", help="N = 20 only, fewer samples")
    a = ap.parse_args(argv)
    ns = [20] if a.quick else NS
    if a.quick:
        a.diffuse, a.specular = 512, 512
    samples = make_samples(a.diffuse, a.specular, seed=1)
    lobe_names = [f"{sx:g}" if sx == sy else f"{sx:g}x{sy:g}" for sx, sy in DEFAULT_LOBES]
    results = {}
    print(f"# light-set error (relative RMS), {a.diffuse} normals, {a.specular} specular triples; "
          f"baseline median_cut (Debevec 2005)\n")
    worst_ratio = [0.0, 0.0]
    for name in NAMES:
        path = Path(a.data) / f"{name}_1k.hdr"
        if not path.exists():
            print(f"missing {path}", file=sys.stderr)
            return 1
        pano = read_panorama(path)
        t0 = time.perf_counter()
        ed = exact_diffuse(pano, samples)
        es = exact_specular(pano, samples)
        t_ref = time.perf_counter() - t0
        if a.check_reference:
            sub = make_samples(64, 256, seed=4)
            es_full = exact_specular(pano, sub, factor=1)
            es_auto = exact_specular(pano, sub)
            print(f"{name}: reference (bright pixels full-res + downsampled rest) vs every pixel, per lobe: "
                  + " ".join(f"{x:.2e}" for x in relative_rms(es_auto, es_full)))
        rows = []
        for n in ns:
            for method, fn in (("median_cut", lambda n: median_cut(pano.rgb, n)), ("lloyd_sh", lambda n: lloyd_sh(pano.rgb, n))):
                d, s = score(fn(n), samples, ed, es)
                results[(name, method, n)] = (d, s)
                rows.append((n, method, d, s))
            if n == 20:
                d, s = score(median_cut(pano.rgb, 20, annotate=True), samples, ed, es)
                rows.append((20, "median_cut+spread+SH (ablation)", d, s))
                d, s = score(lloyd_sh(pano.rgb, 20), samples, ed, es, use_sh=False, use_spread=False)
                rows.append((20, "lloyd points, no SH (ablation)", d, s))
        print(f"## {name}  (exact reference: {t_ref:.1f} s)\n")
        print("| N | method | diffuse | " + " | ".join(f"spec {l}" for l in lobe_names) + " | spec mean |")
        print("|---|---|---|" + "---|" * (len(lobe_names) + 1))
        for n, m, d, s in rows:
            print(f"| {n} | {m} | {d:.4f} | " + " | ".join(f"{x:.3f}" for x in s) + f" | {s.mean():.3f} |")
        md, ms = results[(name, "median_cut", 20)]
        ld, ls_ = results[(name, "lloyd_sh", 20)]
        rd, rs = ld / md, ls_ / ms
        per_lobe = ls_ / ms
        worst_ratio = [max(worst_ratio[0], rd), max(worst_ratio[1], float(per_lobe.max()))]
        ok = "MET" if rd <= 0.5 and per_lobe.max() <= 0.5 else "NOT MET"
        print(f"\nN = 20 ratio lloyd_sh / median_cut: diffuse {rd:.3f}, specular per lobe "
              + " ".join(f"{x:.3f}" for x in per_lobe) + f" (mean-error ratio {ls_.mean() / ms.mean():.3f}); "
              f"target <= 0.5: {ok}\n")
    print(f"worst N = 20 ratio over the four panoramas: diffuse {worst_ratio[0]:.3f}, "
          f"specular (worst lobe) {worst_ratio[1]:.3f}\n")
    fire_section(samples)
    if a.plot and not a.quick:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from takigi.atomic import atomic_file
        fig, axes = plt.subplots(2, len(NAMES), figsize=(4 * len(NAMES), 7), constrained_layout=True)
        for j, name in enumerate(NAMES):
            for method, style in (("median_cut", "o--"), ("lloyd_sh", "s-")):
                axes[0, j].loglog(ns, [results[(name, method, n)][0] for n in ns], style, label=method)
                axes[1, j].loglog(ns, [results[(name, method, n)][1].mean() for n in ns], style, label=method)
            axes[0, j].set_title(f"{name}\ndiffuse")
            axes[1, j].set_title("specular (mean over 6 lobes)")
            for ax in axes[:, j]:
                ax.set_xlabel("N lights")
                ax.set_xticks(ns, [str(n) for n in ns])
                ax.minorticks_off()
                ax.axvline(20, color="k", lw=0.5, ls=":")
                ax.grid(True, which="both", lw=0.3)
        axes[0, 0].set_ylabel("relative RMS error")
        axes[1, 0].set_ylabel("relative RMS error")
        axes[0, 0].legend()
        with atomic_file(a.plot) as tmp:
            fig.savefig(tmp, dpi=80, format="png")
        print(f"plot: {a.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
