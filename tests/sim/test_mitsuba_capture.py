"""The path-traced gonioreflectometer (takigi.sim.mitsuba_*, docs/capture.md "The
path-traced gonioreflectometer"): deterministic renders, energy against E cos / pi, image
orientation, a capture that merges, and the default fit's held-out error on it against
issue 23's target (docs/fit.md, "Accuracy on data that is not the model")."""

import json

import numpy as np
import pytest

pytest.importorskip("mitsuba")

from takigi.capture.protocol import ogm_protocol  # noqa: E402
from takigi.frames import dir_from_angles_deg  # noqa: E402
from takigi.sim import weave_geometry as wg  # noqa: E402
from takigi.sim.mitsuba_render import SwatchRenderer, lambert_plane  # noqa: E402

TARGET = 0.06          # issue 23: held-out relative RMSE with default options


@pytest.fixture(scope="module")
def kinran_capture(tmp_path_factory):
    """kinran 12 x 12 texels, theta step 9 deg, phi step 15 deg (240 lights x 6 exposures),
    64 samples per texel; 16 held-out lights at 256; merged into a store."""
    from takigi.capture.merge import merge_capture
    from takigi.sim.mitsuba_capture import simulate_mitsuba_capture
    root = tmp_path_factory.mktemp("mitsuba")
    cap = simulate_mitsuba_capture(root / "kinran", kind="kinran", size=12, seed=0, protocol=ogm_protocol(9, 15),
                                   spp=64, n_heldout=16, heldout_spp=256, quiet=True)
    store = merge_capture(cap, root / "kinran.zarr", quiet=True)
    return cap, store


def test_render_is_deterministic_per_seed():
    r = SwatchRenderer(wg.build("kinran", 6, seed=1), spp=16)
    l = dir_from_angles_deg(40.0, 70.0)
    a, b, c = r.render(l, seed=3), r.render(l, seed=3), r.render(l, seed=4)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()      # the seed reaches the sampler
    assert np.all(np.isfinite(a)) and a.min() >= 0


def test_white_lambertian_plane_reads_cos_theta():
    """Independent check of the energy: a white Lambertian plane under a directional light
    of irradiance E has radiance L = E cos(theta_i) / pi, so R = pi L / E = cos(theta_i)."""
    r = SwatchRenderer(lambert_plane(size=6, albedo=1.0), spp=4)
    for theta, phi in ((0.0, 0.0), (30.0, 45.0), (60.0, 200.0), (80.0, 310.0)):
        R = r.render(dir_from_angles_deg(theta, phi), seed=1)
        np.testing.assert_allclose(R, np.cos(np.deg2rad(theta)), rtol=0.02)


def test_white_plane_through_camera_and_merge(tmp_path):
    """The same check through the whole capture chain (camera model, 8-bit images, white
    references, HDR merge): the merged store of a white Lambertian plane reads cos(theta_i)."""
    from takigi.capture.merge import merge_capture
    from takigi.capture.store import open_store
    from takigi.sim.mitsuba_capture import simulate_mitsuba_capture
    cap = simulate_mitsuba_capture(tmp_path / "white", weave=lambert_plane(size=8, albedo=1.0),
                                   protocol=ogm_protocol(30, 120, theta_max_deg=60), spp=4, n_heldout=2,
                                   response="srgb", quiet=True)
    obs = open_store(merge_capture(cap, tmp_path / "white.zarr", quiet=True))
    o, v = obs.read_tile(0, 8, 0, 8)
    assert np.isfinite(v).all()
    # per light, the mean over texels and channels (camera noise, ~1 % per value, averages out)
    np.testing.assert_allclose(o.mean(axis=(1, 2, 3)), obs.light_dirs[:, 2], rtol=0.02)
    assert np.median(np.abs(o / obs.light_dirs[:, 2, None, None, None] - 1)) < 0.02


def test_cli_renderer_mitsuba(tmp_path, capsys):
    from takigi.cli import main
    from takigi.sim.mitsuba_capture import load_heldout
    out = tmp_path / "shusu"
    assert main(["capture", "simulate", str(out), "--renderer", "mitsuba", "--kind", "shusu", "--size", "4",
                 "--theta-step-deg", "30", "--phi-step-deg", "120", "--theta-max-deg", "60", "--spp", "4",
                 "--heldout", "3", "--quiet"]) == 0
    h = load_heldout(out / "heldout.npz")
    assert h["reflectance"].shape == (3, 4, 4, 3) and h["regions"] == ("ground", "floats", "borders")
    assert len(list((out / "images").iterdir())) == 9 * 6
    assert main(["capture", "simulate", str(tmp_path / "c"), "--renderer", "mitsuba", "--kind", "cotton",
                 "--size", "4", "--quiet"]) == 2
    assert "--kind" in capsys.readouterr().err


def test_image_rows_are_sample_y_and_columns_x():
    """A white marker at x in [0, 2], y in [0, 1] over a black plane shows at row 0,
    columns 0 and 1: the renderer's images are in the sample frame like every capture."""
    sc = lambert_plane(size=6, albedo=0.0)
    v = np.array([[0, 0, 0.1], [2, 0, 0.1], [2, 1, 0.1], [0, 1, 0.1]], np.float32)
    sc.parts.append(wg.Part("marker", v, np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
                            np.tile([0, 0, 1], (4, 1)).astype(np.float32), v[:, :2].copy(), "white", 1))
    r = SwatchRenderer(sc, spp=4)
    R = r.render((0.0, 0.0, 1.0))[..., 0]
    bright = np.argwhere(R > 0.5)
    assert sorted(map(tuple, bright)) == [(0, 0), (0, 1)]
    region, frac = r.region_map()
    assert region[0, 0] == region[0, 1] == 1 and frac.sum() == 2.0


def test_every_weave_builds_with_regions():
    for kind in wg.KINDS:
        sc = wg.build(kind, 8, seed=0)
        r = SwatchRenderer(sc, spp=4)
        region, frac = r.region_map()
        assert set(np.unique(region)) <= {0, 1, 2} and len(sc.regions) == 3
        assert 0 < frac.mean() < 1, kind                    # both yarn classes visible
        R = r.render(dir_from_angles_deg(30.0, 20.0))
        assert np.all(np.isfinite(R)) and 0.02 < R.mean() < 1.5, kind


def test_capture_merges_to_the_path_traced_reflectance(kinran_capture):
    """The capture went through the camera model and merges: at the protocol's own lights the
    merged store agrees with a fresh render (another seed) to within the camera's noise,
    the Monte Carlo noise of 64 spp and the 8-bit quantisation."""
    from takigi.capture.store import open_store
    cap, store = kinran_capture
    obs = open_store(store)
    sim = json.loads((cap / "simulation.json").read_text())
    assert sim["renderer"] == "mitsuba" and obs.shape == (240, 12, 12, 3)
    r = SwatchRenderer(wg.build("kinran", 12, seed=0), spp=256)
    o, v = obs.read_tile(0, 12, 0, 12)
    for li in (30, 130, 200):
        ref = r.render(obs.light_dirs[li], seed=99)
        ok = np.isfinite(v[li]) & (ref > 0.02)
        err = np.median(np.abs(o[li][ok] / ref[ok] - 1))
        assert err < 0.08, (li, err)


def test_default_fit_heldout_error(kinran_capture):
    """The default fit relights the held-out lights within issue 23's target; the error by
    region is printed (measured with the fit at c74aab9: 0.028 overall; ground 0.083, strips
    0.015, borders 0.031; the truth's own noise 0.013),
    and no lobe is non-physical after takigi.fit.physical.drop_nonphysical."""
    from takigi.capture.store import open_store
    from takigi.fit import fit
    from takigi.fit.physical import drop_nonphysical, nonphysical_lobes
    from takigi.sim.mitsuba_accuracy import format_errors, heldout_errors
    from takigi.sim.mitsuba_capture import load_heldout
    cap, store = kinran_capture
    mat = fit(open_store(store), quiet=True)
    truth = load_heldout(cap / "heldout.npz")
    e = heldout_errors(mat, truth)
    print(format_errors(e))
    assert e["missing"] == 0 and sum(e["texels"].values()) == 144
    assert e["truth_mc_rel"] < 0.03
    assert 0 < e["overall"] <= TARGET, format_errors(e)      # issue 23's target, default options
    clean, dropped = drop_nonphysical(mat)
    assert not nonphysical_lobes(clean).any()
