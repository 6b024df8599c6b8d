import numpy as np
import pytest


@pytest.fixture(scope="session")
def tiny_capture(tmp_path_factory):
    """A small simulated kinran capture (24 x 24 texels, 18 lights x 6 exposures, 8-bit)."""
    from takigi.capture.protocol import ogm_protocol
    from takigi.sim import simulate_swatch
    from takigi.sim.capture import simulate_capture

    out = tmp_path_factory.mktemp("cap") / "kinran"
    sw = simulate_swatch("kinran", 24, seed=3)
    simulate_capture(out, swatch=sw, protocol=ogm_protocol(30, 60), response="recover", quiet=True)
    return out, sw


def _write_png(path, arr):
    from PIL import Image
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(arr, np.uint8)).save(path)


@pytest.fixture
def hand_capture(tmp_path):
    """A hand-made 2-direction, 2-exposure 8-bit capture and its manifest dict (sRGB response)."""
    rng = np.random.default_rng(0)
    images = []
    for d, (t, p) in enumerate([(0, 0), (30, 90)]):
        for k, ex in enumerate([0.01, 0.1]):
            name = f"images/d{d}_x{k}.png"
            _write_png(tmp_path / name, rng.integers(20, 200, (8, 10, 3)))
            images.append({"file": name, "light": {"theta_deg": t, "phi_deg": p}, "exposure_s": ex,
                           "white": {"file": f"white/d{d}.png", "exposure_s": 0.01}})
        _write_png(tmp_path / f"white/d{d}.png", np.full((8, 10, 3), 180))
    doc = {"format": "takigi.capture", "version": 1, "camera": {"bit_depth": 8, "response": "srgb"},
           "sample": {}, "images": images}
    return tmp_path, doc


@pytest.fixture
def write_png():
    return _write_png
