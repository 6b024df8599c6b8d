"""The BTF frames of a cloth bake against issue 20's target (docs/cloth.md, 'BTF frames').

    .venv/bin/python bench/bench_cloth_frames.py BAKE.npz [--every 10]

Per sampled frame: the fraction of triangle corners whose tangent is more than
acos(0.99) = 8.1 deg off the triangle's own dP/du, for the vertex tangents
(takigi.cloth.frames.normals_and_tangents, what the bake stores; both in the triangle's
plane) and for the BTF shader's tangent (frames.shader_tangents: dP/du per fragment,
orthogonal to the interpolated vertex normal) and the cotangent it used before
(frames.cotangent_tangents), each against dP/du in the shading plane and in full
(frames.seen_cosines); and how rough the surface is at the grid's scale: the corners whose
vertex normal is more than 25.8 deg (cos < 0.9) from the face normal, and those facing
away from it (a triangle folded over).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from takigi.cloth import frames  # noqa: E402
from takigi.cloth.bake import read_bake  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bake")
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args(argv)
    a, _ = read_bake(args.bake)
    uv = a["fabric_uv_m"].astype(np.float64)
    faces = a["faces"].astype(np.int64)
    for f in range(0, len(a["times"]), args.every):
        x = a["positions"][f].astype(np.float64)
        n, t = frames.normals_and_tangents(x, faces, uv)
        cv = frames.tangent_cosines(x, faces, uv, t)
        si, sf = frames.seen_cosines(x, faces, uv, n, frames.shader_tangents(x, faces, uv, n))
        ci, _ = frames.seen_cosines(x, faces, uv, n, frames.cotangent_tangents(x, faces, uv, n))
        _, _, fn = frames.triangle_derivatives(x, faces, uv)
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
        dev = np.stack([np.sum(fn * n[faces[:, k]], axis=1) for k in range(3)], 1)
        print(f"t {a['times'][f]:7.2f} s  corners below 0.99: vertex tangents {100 * np.mean(cv < 0.99):5.1f} %, "
              f"shader in frame {100 * np.mean(si < 0.99):5.1f} % (min {si.min():.3f}), in full "
              f"{100 * np.mean(sf < 0.99):5.1f} %, cotangent in frame {100 * np.mean(ci < 0.99):5.1f} %; vertex normal > 25.8 deg "
              f"from the face's {100 * np.mean(dev < 0.9):5.1f} %, facing away {100 * np.mean(dev < 0):4.2f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
