"""16-bit PNG decoding: takigi.capture.images.read_image (OpenCV's libpng) against the numpy
reference decoder (takigi.capture.png_reference, the reader before issue 22), same files.

    python bench/bench_png16.py [--size 512] [--repeat 3]

Two files of one (size x size) 16-bit RGB image: written by OpenCV (libpng's filter choice:
Sub rows, which the reference decodes byte by byte in Python) and by takigi's write_png16
(filter None, the reference's fast path). Prints the best-of-repeat seconds per file and
the ratio reference / OpenCV; checks the two decoders agree bit for bit.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def best(f, repeat):
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        t.append(time.perf_counter() - t0)
    return min(t), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    import cv2

    from takigi.capture.images import read_image, write_png16
    from takigi.capture.png_reference import decode_png16
    rng = np.random.default_rng(0)
    n = args.size
    smooth = np.linspace(0, 60000, n)[None, :, None] * np.linspace(0.3, 1, n)[:, None, None]
    rgb = np.clip(smooth * np.array([1.0, 0.8, 0.6]) + rng.normal(0, 200, (n, n, 3)), 0, 65535).astype(np.uint16)
    d = Path(tempfile.mkdtemp(prefix="png16-"))
    files = {"opencv-written (Sub filter)": d / "cv.png", "write_png16 (filter None)": d / "own.png"}
    cv2.imwrite(str(files["opencv-written (Sub filter)"]), np.ascontiguousarray(rgb[..., ::-1]))
    write_png16(files["write_png16 (filter None)"], rgb)
    print(f"{n} x {n} 16-bit RGB, best of {args.repeat}")
    print(f"{'file':<30} {'reference s':>12} {'opencv s':>10} {'ratio':>8}")
    for name, f in files.items():
        t_ref, a = best(lambda: decode_png16(f.read_bytes()), args.repeat)
        t_cv, b = best(lambda: read_image(f), args.repeat)
        assert np.array_equal(a, b) and np.array_equal(b, rgb), name
        print(f"{name:<30} {t_ref:>12.4f} {t_cv:>10.4f} {t_ref / t_cv:>8.1f}x   (baseline: reference)")


if __name__ == "__main__":
    main()
