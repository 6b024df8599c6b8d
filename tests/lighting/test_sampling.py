import json

import numpy as np
import pytest

from takigi.errors import InputError
from takigi.lighting import sh
from takigi.lighting.error import (exact_diffuse, exact_specular, fibonacci_sphere, lights_diffuse,
                                   lights_specular, make_samples, relative_rms, _specular)
from takigi.lighting.lightset import read_json, write_json
from takigi.lighting.panorama import Panorama, pixel_directions, read_panorama, row_solid_angles
from takigi.lighting.sampling import LUMA, median_cut, median_cut_regions, sample_panorama

from lighting_data import PANORAMAS, hdri


def _power(p):
    return p.power().reshape(-1, 3).sum(axis=0)


@pytest.mark.parametrize("method", ["median_cut", "lloyd_sh"])
@pytest.mark.parametrize("n", [1, 7, 20])
def test_lights_conserve_power_and_solid_angle(method, n):
    p = read_panorama(hdri("kiara_1_dawn"))
    ls = sample_panorama(p, n, method)
    assert len(ls) == n
    np.testing.assert_allclose(ls.irradiance.sum(axis=0), _power(p), rtol=1e-9)
    assert abs(ls.solid_angle.sum() - 4 * np.pi) < 1e-6
    np.testing.assert_allclose(np.linalg.norm(ls.directions, axis=1), 1.0)


def test_median_cut_regions_equalise_energy():
    p = read_panorama(hdri("forest_slope"))
    regions = median_cut_regions(p.rgb, 16)
    e = (p.rgb.astype(np.float64) @ LUMA) * row_solid_angles(p.height, p.width)[:, None]
    energies = np.array([e[r0:r1, c0:c1].sum() for r0, r1, c0, c1 in regions])
    assert len(regions) == 16
    # disjoint cover of the image
    cover = np.zeros(e.shape, int)
    for r0, r1, c0, c1 in regions:
        cover[r0:r1, c0:c1] += 1
    assert (cover == 1).all()
    # 4 rounds of median cuts of a smooth image: energies equal up to the pixel quantisation
    assert energies.max() / energies.min() < 1.5


def test_single_bright_pixel_becomes_one_light_at_its_direction():
    rgb = np.full((64, 128, 3), 1e-3, np.float32)
    rgb[20, 40] = 5e4
    p = Panorama(rgb)
    d_true = pixel_directions(64, 128)[20, 40]
    for method in ("median_cut", "lloyd_sh"):
        ls = sample_panorama(p, 8, method)
        i = np.argmax(ls.irradiance @ LUMA)
        assert np.dot(ls.directions[i], d_true) > np.cos(np.radians(2.0))


def test_sh_irradiance_exact_for_low_order_radiance():
    # radiance L(w) = 1 + 0.5 y: E(n) = pi + 0.5 * (2 pi / 3) n_y, reproduced exactly by SH9
    h, w = 256, 512
    d = pixel_directions(h, w)
    L = 1 + 0.5 * d[..., 1]
    power = (L * row_solid_angles(h, w)[:, None])[..., None]
    c = sh.project_power(d, power)
    n = fibonacci_sphere(50)
    e = sh.irradiance(c, n)[:, 0]
    np.testing.assert_allclose(e, np.pi + 0.5 * 2 * np.pi / 3 * n[:, 1], rtol=2e-3)


def test_specular_kernel_matches_shared_beckmann_model():
    models = pytest.importorskip("takigi.models")
    geo = pytest.importorskip("takigi.models.geometry")
    rng = np.random.default_rng(3)
    m = 64
    n = fibonacci_sphere(m)
    psi = rng.uniform(0, 2 * np.pi, m)
    t, b = geo.tangent_frame(n, psi)
    v = n * 0.8 + 0.6 * t
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    light = n * 0.7 - 0.5 * t + 0.3 * b
    light /= np.linalg.norm(light, axis=1, keepdims=True)
    sx, sy = 0.2, 0.35
    ref = models.get_model("beckmann").reflectance(light, v, n, psi, sx, sy, np.zeros(3), np.ones(3),
                                                   shadowing=False)[:, 1]
    out = np.empty(m)
    for k in range(m):     # one light per configuration: kernel gives (1/pi) E R with E = pi -> R
        o = np.empty(1)
        _specular(n[k:k + 1], t[k:k + 1], b[k:k + 1], v[k:k + 1], light[k:k + 1], np.array([np.pi]),
                  np.zeros(1), sx, sy, o)
        out[k] = o[0]
    np.testing.assert_allclose(out, ref, rtol=1e-6, atol=1e-12)


def test_spread_widening_reproduces_a_blurred_source():
    # a small uniform disk of radius r: a light with its spread must beat a point light for a narrow lobe
    h, w = 256, 512
    d = pixel_directions(h, w)
    centre = np.array([0.3, 0.8, -0.52])
    centre /= np.linalg.norm(centre)
    disk = (d @ centre) > np.cos(np.radians(6.0))
    rgb = np.repeat(np.where(disk[..., None], 100.0, 0.0), 3, axis=2).astype(np.float32)
    p = Panorama(rgb)
    s = make_samples(64, 1024, seed=2)
    ex = exact_specular(p, s, lobes=((0.05, 0.05),), factor=1)
    ls = sample_panorama(p, 1, "lloyd_sh")
    with_spread = relative_rms(lights_specular(ls, s, ((0.05, 0.05),)), ex)
    point = relative_rms(lights_specular(ls, s, ((0.05, 0.05),), use_spread=False), ex)
    assert ls.spread[0] == pytest.approx(np.radians(6.0) / 2, rel=0.1)   # per-axis RMS of a disk: r / 2
    # measured: 0.53 with the spread, 1.00 as a point (a flat disk is not a Gaussian, hence not ~0)
    assert with_spread < 0.6 * point


@pytest.mark.parametrize("name", PANORAMAS)
def test_lloyd_sh_beats_median_cut_at_20(name):
    """The N = 20 target on a reduced sample set (the full tables: bench/bench_lights_error.py)."""
    p = read_panorama(hdri(name))
    s = make_samples(512, 384, seed=5)
    ed = exact_diffuse(p, s, factor=2)
    es = exact_specular(p, s, lobes=((0.1, 0.1), (0.05, 0.2)), factor=4)
    err = {}
    for m in ("median_cut", "lloyd_sh"):
        ls = sample_panorama(p, 20, m)
        err[m] = (relative_rms(lights_diffuse(ls, s), ed),
                  relative_rms(lights_specular(ls, s, ((0.1, 0.1), (0.05, 0.2))), es).mean())
    assert err["lloyd_sh"][0] <= 0.5 * err["median_cut"][0]
    assert err["lloyd_sh"][1] <= 0.5 * err["median_cut"][1]


def test_lightset_json_round_trip(tmp_path):
    p = read_panorama(hdri("dikhololo_night"))
    ls = sample_panorama(p, 12, "lloyd_sh")
    write_json(tmp_path / "l.json", ls)
    back = read_json(tmp_path / "l.json")
    np.testing.assert_allclose(back.directions, ls.directions, atol=1e-6)
    np.testing.assert_allclose(back.irradiance, ls.irradiance, rtol=1e-6)
    np.testing.assert_allclose(back.sh9, ls.sh9, rtol=1e-6, atol=1e-9)
    doc = json.loads((tmp_path / "l.json").read_text())
    assert doc["format"] == "takigi.lightset" and doc["frame"] == "scene"
    assert doc["source"]["path"] == "dikhololo_night_1k.hdr"


def test_lightset_bad_files(tmp_path):
    (tmp_path / "t.json").write_text('{"format": "takigi.lightset", "version": 1, "lights": [')
    with pytest.raises(InputError, match="not valid JSON"):
        read_json(tmp_path / "t.json")
    (tmp_path / "v.json").write_text('{"format": "takigi.lightset", "version": 9, "lights": []}')
    with pytest.raises(InputError, match="version"):
        read_json(tmp_path / "v.json")
    (tmp_path / "d.json").write_text('{"format": "takigi.lightset", "version": 1, "lights": '
                                     '[{"direction": [0, 2, 0], "irradiance": [1, 1, 1]}]}')
    with pytest.raises(InputError, match=r"lights\[0\]\.direction"):
        read_json(tmp_path / "d.json")


def test_bad_light_count_and_method():
    p = Panorama(np.ones((16, 32, 3), np.float32))
    with pytest.raises(InputError, match="-n"):
        sample_panorama(p, 0)
    with pytest.raises(InputError, match="unknown sampling method"):
        sample_panorama(p, 4, "random")
    with pytest.raises(InputError, match="too many"):
        sample_panorama(p, 40)


def test_median_cut_is_point_lights():
    p = read_panorama(hdri("venice_sunset"))
    ls = median_cut(p.rgb, 8)
    assert np.all(ls.spread == 0) and ls.sh9 is None


@pytest.mark.parametrize("method", ["median_cut", "lloyd_sh"])
def test_rotation_rotates_the_lights(method):
    """Sampling a panorama turned by r about +Y gives the same lights turned by r (and SH)."""
    from takigi.lighting.panorama import rotation_y
    p0 = read_panorama(hdri("kiara_1_dawn"))
    p1 = read_panorama(hdri("kiara_1_dawn"), rotate_deg=37.0)
    a, b = sample_panorama(p0, 12, method), sample_panorama(p1, 12, method)
    r = rotation_y(37.0)
    np.testing.assert_allclose(b.directions, a.directions @ r.T, atol=1e-9)
    np.testing.assert_allclose(b.irradiance, a.irradiance, rtol=1e-9)
    if a.sh9 is not None:
        n = fibonacci_sphere(64)
        # 6-digit SH constants (three.js values) keep rotation invariance to ~1e-4 only
        np.testing.assert_allclose(sh.irradiance(b.sh9, n @ r.T), sh.irradiance(a.sh9, n), rtol=2e-4)
