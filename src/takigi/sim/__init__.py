"""The virtual gonioreflectometer (docs/capture.md): procedural fabric swatches, a noise-free
renderer on the shared beckmann model, per-texel ground truth, and a camera model that
writes ordinary capture folders.

In-memory API (for the fit and pyramid work):

    sw = simulate_swatch("kinran", size=64, seed=0)      # sub-facet maps
    R = noise_free(sw, light_dirs, view_dirs=(0, 0, 1))  # (L, H, W, 3) reflectance factors
    truth = single_lobe_truth(sw)                        # per-texel single-lobe parameters
"""

from takigi.sim.render import iter_noise_free, noise_free  # noqa: F401
from takigi.sim.swatch import KINDS, MATERIALS, Swatch, simulate_swatch  # noqa: F401
from takigi.sim.truth import Truth, load_truth, save_truth, single_lobe_truth  # noqa: F401
from takigi.sim.demo import demo_capture  # noqa: F401,E402
from takigi.sim.capture import simulate_capture  # noqa: F401,E402
