"""Spread rules for the `paper` model's unnormalised lobe (issue 21, item 7): is an N = 20
light set with spread worse than median cut's point lights at sigma 0.4?

For each panorama of shared/data/polyhaven-hdri-1k: the specular radiance of paper lobes
(rho_s = 1, R = D / (max(cos_i, 0.05) max(cos_o, 0.05)), D = exp(-(hx^2/sx^2 + hy^2/sy^2)/hz^2))
over takigi.lighting.error's (normal, tangent, view) samples, exact = the sum over panorama
pixels as point lights (error.reference_pixels), against

- median_cut N = 20 (point lights: the paper-era baseline),
- lloyd_sh N = 20 with each rule for the light's spread s:
  `lights.md`  sigma'^2 = sigma^2 + s^2/2 and D x sx sy / (sx' sy') (the binding rule),
  `widen`      sigma'^2 = sigma^2 + s^2/2 without the energy factor,
  `point`      the spread ignored.

Error = relative RMS over the samples (error.relative_rms); the ratio to median cut is printed.
The lobes are evaluated by takigi.lighting.spread_reference.lobe_specular (the rule under test
is its `spread` argument; `widen` rescales it).

    python bench/bench_viewer_spread.py [--data DIR] [--specular 512]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from takigi.lighting.error import make_samples, reference_factor, reference_pixels, relative_rms
from takigi.lighting.panorama import read_panorama
from takigi.lighting.sampling import LUMA, lloyd_sh, median_cut
from takigi.lighting.spread_reference import lobe_specular

ROOT = Path(__file__).resolve().parents[1]
NAMES = ["venice_sunset", "dikhololo_night", "kiara_1_dawn", "forest_slope"]
LOBES = ((0.1, 0.1), (0.2, 0.2), (0.4, 0.4), (0.1, 0.4))
Z = np.array([0.0, 0.0, 1.0])


def _local(samples, dirs):
    """Directions (P, 3) in each sample's (t, b, n) frame: (M, P, 3); views (M, 3)."""
    F = np.stack([samples.spec_t, samples.spec_b, samples.spec_n], axis=1)      # (M, 3, 3) rows t, b, n
    return np.einsum("mij,pj->mpi", F, dirs), np.einsum("mij,mj->mi", F, samples.spec_v)


def paper_radiance(samples, dirs, power, sigma, spread=None, rule="lights.md", chunk=2048):
    """(M,) (1/pi) sum_p power_p R_paper(l_p, v_m) for lights (P, 3) of luminance `power` (P,)."""
    M = samples.spec_n.shape[0]
    out = np.zeros(M)
    spread = np.zeros(len(dirs)) if spread is None else np.asarray(spread, dtype=np.float64)
    sig = np.asarray(sigma, dtype=np.float64)
    for a in range(0, len(dirs), chunk):
        l, v = _local(samples, dirs[a:a + chunk])                                # (M, p, 3), (M, 3)
        for j in range(l.shape[1]):
            s = float(spread[a + j])
            if rule == "point":
                s = 0.0
            r = _one(l[:, j], v, sig, s, rule)
            out += power[a + j] * r
    return out / np.pi


def _one(l, v, sig, s, rule):
    """R_paper (M,) of one light l (M, 3) per sample for views v (M, 3), local frames (N = z,
    psi = 0), lobe sigma (2,), spread s under `rule`: lights.md's rule as
    spread_reference.lobe_specular (checked by check_against_reference), vectorised over views."""
    ci, co = l[:, 2], v[:, 2]
    h = l + v
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    s2 = sig ** 2 + 0.5 * s * s
    e = (h[:, 0] ** 2 / s2[0] + h[:, 1] ** 2 / s2[1]) / np.maximum(h[:, 2], 1e-9) ** 2
    energy = sig[0] * sig[1] / np.sqrt(s2[0] * s2[1]) if rule == "lights.md" else 1.0
    val = energy * np.exp(-e) / (np.maximum(ci, 0.05) * np.maximum(co, 0.05))
    return np.where((ci > 0) & (co > 0) & (h[:, 2] > 0), val, 0.0)


def check_against_reference(samples):
    """_one is the rule of spread_reference.lobe_specular (paper): equal on a few samples."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        l = rng.normal(size=3)
        l[2] = abs(l[2]) + 0.3
        l /= np.linalg.norm(l)
        ll, vv = _local(samples, l[None])
        m = 7
        want = lobe_specular("paper", ll[m, 0], vv[m], Z[None], np.zeros(1), np.array([[0.2, 0.3]]),
                             np.ones((1, 3)), 0.1)[0, 0]
        got = _one(ll[m:m + 1, 0], vv[m:m + 1], np.array([0.2, 0.3]), 0.1, "lights.md")[0]
        assert abs(got - want) <= 1e-9 * max(abs(want), 1e-12), (got, want)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "polyhaven-hdri-1k"))
    ap.add_argument("--specular", type=int, default=512)
    ap.add_argument("--names", default=",".join(NAMES))
    a = ap.parse_args(argv)
    samples = make_samples(64, a.specular, seed=1)
    check_against_reference(samples)
    names = [n for n in a.names.split(",") if n]
    lobe_names = [f"{sx:g}" if sx == sy else f"{sx:g}x{sy:g}" for sx, sy in LOBES]
    print(f"# paper-lobe specular error (relative RMS), {a.specular} (normal, tangent, view) samples, N = 20\n")
    worst = {}
    for name in names:
        path = Path(a.data) / f"{name}_1k.hdr"
        if not path.exists():
            print(f"missing {path}", file=sys.stderr)
            return 1
        pano = read_panorama(path)
        mc = median_cut(pano.rgb, 20)
        ll = lloyd_sh(pano.rgb, 20)
        rows = {"median_cut (points)": [], "lloyd_sh, lights.md rule": [], "lloyd_sh, widen only": [],
                "lloyd_sh, point (no spread)": []}
        for sig in LOBES:
            dirs, p = reference_pixels(pano, reference_factor(pano.width, min(sig)))
            exact = paper_radiance(samples, dirs, p, sig)
            rows["median_cut (points)"].append(float(relative_rms(
                paper_radiance(samples, mc.directions, mc.irradiance @ LUMA, sig), exact)))
            for key, rule in (("lloyd_sh, lights.md rule", "lights.md"), ("lloyd_sh, widen only", "widen"),
                              ("lloyd_sh, point (no spread)", "point")):
                rows[key].append(float(relative_rms(
                    paper_radiance(samples, ll.directions, ll.irradiance @ LUMA, sig, ll.spread, rule), exact)))
        print(f"## {name}\n")
        print("| light set, spread rule | " + " | ".join(f"spec {x}" for x in lobe_names) + " |")
        print("|---|" + "---|" * len(LOBES))
        for key, v in rows.items():
            print(f"| {key} | " + " | ".join(f"{x:.3f}" for x in v) + " |")
        mcv = np.asarray(rows["median_cut (points)"])
        for key in list(rows)[1:]:
            r = np.asarray(rows[key]) / mcv
            worst[key] = np.maximum(worst.get(key, 0), r)
            print(f"\n{key} / median_cut: " + " ".join(f"{x:.2f}" for x in r), end="")
        print("\n")
    print("worst ratio to median cut over the panoramas, per lobe (" + ", ".join(lobe_names) + "):")
    for key, r in worst.items():
        print(f"  {key}: " + " ".join(f"{x:.2f}" for x in r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
