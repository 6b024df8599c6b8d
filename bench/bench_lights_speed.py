"""Speed of light-set sampling and of the bonfire sequence (issue 5, "must show").

Builds a 2k (2048 x 1024) panorama from the real venice_sunset 1k (each pixel repeated 2x2,
so the sun stays a sharp peak), writes it as Radiance .hdr and ZIP .exr in a temporary
folder, and times (best of --repeat runs, wall clock):
- reading the panorama (.hdr, .exr): the named baseline each sampling time is compared to;
- median cut (Debevec 2005) and lloyd_sh into 20 lights;
- the 20-frame bonfire sequence (4 fires, 20 lights per frame) and the flicker signals.
Targets: 2k -> 20 lights < 1 s; 20-frame fire sequence < 5 s.

    python bench/bench_lights_speed.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from timing import best

from takigi.lighting.fire import build_fire
from takigi.lighting.panorama import read_panorama, write_exr, write_rgbe
from takigi.lighting.sampling import lloyd_sh, median_cut

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "polyhaven-hdri-1k" / "venice_sunset_1k.hdr"))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    src = read_panorama(a.data).rgb
    big = np.repeat(np.repeat(src, 2, axis=0), 2, axis=1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        hdr, exr = Path(tmp) / "p2k.hdr", Path(tmp) / "p2k.exr"
        write_rgbe(hdr, big)
        write_exr(exr, big)
        # warm-up: numba kernels are compiled (or loaded from cache) on first use
        p = read_panorama(hdr)
        lloyd_sh(p.rgb[::8, ::8].copy(), 4)
        build_fire(n_frames=2)
        t_hdr, p = best(lambda: read_panorama(hdr), a.repeat)
        t_exr, _ = best(lambda: read_panorama(exr), a.repeat)
        t_mc, _ = best(lambda: median_cut(p.rgb, 20), a.repeat)
        t_ll, _ = best(lambda: lloyd_sh(p.rgb, 20), a.repeat)
        t_fire, _ = best(lambda: build_fire(n_frames=20, n_lights=20), a.repeat)
    rows = [("read 2k .hdr (RGBE, flat)", t_hdr, "baseline", ""),
            ("read 2k .exr (ZIP)", t_exr, f"{t_exr / t_hdr:.2f}x read .hdr", ""),
            ("median_cut 2k -> 20 lights", t_mc, f"{t_mc / t_hdr:.2f}x read .hdr", "< 1 s" + (" MET" if t_mc < 1 else " NOT MET")),
            ("lloyd_sh 2k -> 20 lights", t_ll, f"{t_ll / t_hdr:.2f}x read .hdr; {t_ll / t_mc:.2f}x median_cut",
             "< 1 s" + (" MET" if t_ll < 1 else " NOT MET")),
            ("fire: 4 fires, 20 frames x 20 lights", t_fire, f"{t_fire / t_hdr:.2f}x read .hdr",
             "< 5 s" + (" MET" if t_fire < 5 else " NOT MET"))]
    print(f"# lighting speed, 2048x1024 panorama from {Path(a.data).name}, best of {a.repeat}\n")
    print("| step | seconds | ratio | target |")
    print("|---|---|---|---|")
    for name, t, ratio, target in rows:
        print(f"| {name} | {t:.3f} | {ratio} | {target} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
