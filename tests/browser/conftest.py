"""Fixtures of the browser tests: the default scene bundle (built once per session) and
helpers to read the frames headless chromium returns."""

from __future__ import annotations

import io
import shutil

import numpy as np
import pytest



@pytest.fixture(scope="session")
def bundle_dir(tmp_path_factory):
    """The default scene bundle, as `takigi scene build` writes it (its BTF materials come
    from the shared cache $TAKIGI_CACHE after the first build; a fresh machine fits them)."""
    from takigi.scene.bundle import BundleOptions, build_bundle
    return build_bundle(tmp_path_factory.mktemp("bundle") / "bundle", BundleOptions(quiet=True))


@pytest.fixture()
def bundle_copy(bundle_dir, tmp_path):
    """A private copy of the fixture bundle a test may break."""
    dst = tmp_path / "bundle"
    shutil.copytree(bundle_dir, dst)
    return dst


def png_array(data: bytes | str) -> np.ndarray:
    """(H, W, 3) uint8 of PNG bytes, a data URL or a path."""
    import base64
    from pathlib import Path

    from PIL import Image
    if isinstance(data, str) and data.startswith("data:image/png;base64,"):
        data = base64.b64decode(data.split(",", 1)[1])
    elif isinstance(data, (str, Path)):
        data = Path(data).read_bytes()
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def srgb_to_linear(u8: np.ndarray) -> np.ndarray:
    c = u8.astype(np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def luminance(lin: np.ndarray) -> np.ndarray:
    return lin @ np.array([0.2126, 0.7152, 0.0722])


WAIT_READY = "window.takigi.ready"
WAIT_PARITY = ("new Promise((res, rej) => { const f = () => window.takigiParityReady ? res() : "
               "(window.takigiParityError ? rej(new Error(window.takigiParityError)) : setTimeout(f, 50)); f(); })")
