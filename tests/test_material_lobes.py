"""Extra specular lobes (Material.extra_lobes) through material_io, relight and the material
plot: exact round trips, old single-lobe files unchanged, clear errors on broken files, and
R = the primary lobe with rho_d + the specular-only term of every filled extra slot."""

import numpy as np
import OpenEXR
import pytest

import takigi
from takigi.errors import InputError
from takigi.material import ExtraLobes, Material
from takigi.material_io import lobe_channels, read_material, write_material_files
from tests.btf.conftest import multi_lobe_material

LIGHTS = np.array([[0.0, 0.0, 1.0], [0.4, -0.2, 0.9], [-0.6, 0.3, 0.75], [0.1, 0.7, 0.7], [0.9, 0.0, 0.2]])
VIEWS = [(0.0, 0.0, 1.0), (0.35, -0.25, 0.9)]


def _single(mat, lobe):
    """A single-lobe Material whose primary lobe is `lobe` (rho_s, normal, psi, sigma_x, sigma_y)."""
    rs, n, psi, sx, sy = lobe
    return Material(rho_d=mat.rho_d, rho_s=rs, normal=n, psi=psi, sigma_x=sx, sigma_y=sy, model=mat.model,
                    metadata=dict(mat.metadata))


# ------------------------------------------------------------------------------ material_io
def test_extra_lobes_round_trip_exactly(tmp_path):
    mat = multi_lobe_material(6, 7, slots=2, fill=0.5)
    mat.residual = np.random.default_rng(0).uniform(size=mat.shape).astype(np.float32)
    write_material_files(tmp_path / "m", mat)
    back = read_material(tmp_path / "m")
    assert back.extra_lobes is not None and back.extra_lobes.slots == 2
    for k in ("rho_s", "normal", "sigma_x", "sigma_y"):
        np.testing.assert_array_equal(getattr(back.extra_lobes, k), getattr(mat.extra_lobes, k).astype(np.float32))
    np.testing.assert_allclose(back.extra_lobes.psi, mat.extra_lobes.psi, atol=1e-6)
    np.testing.assert_array_equal(back.lobe_count(), mat.lobe_count())
    assert back.lobe_count().max() == 3 and back.lobe_count().min() == 1
    np.testing.assert_array_equal(back.metadata["_maps"]["lobes"], mat.lobe_count())
    header = OpenEXR.File(str(tmp_path / "m" / "material.exr")).header()
    assert header["takigi_extra_lobes"] == 2
    ch = OpenEXR.File(str(tmp_path / "m" / "material.exr"), separate_channels=True).channels()
    assert set(lobe_channels(2) + lobe_channels(3)) <= set(ch) and "lobe4.psi_deg" not in ch
    for v in VIEWS:
        np.testing.assert_allclose(takigi.relight(back, LIGHTS, v), takigi.relight(mat, LIGHTS, v), rtol=1e-5, atol=1e-7)


def test_single_lobe_files_read_as_before(tmp_path):
    mat = multi_lobe_material(5, 5)
    mat.extra_lobes = None
    write_material_files(tmp_path / "m", mat)
    f = OpenEXR.File(str(tmp_path / "m" / "material.exr"), separate_channels=True)
    assert not any(k.startswith("lobe") for k in f.channels()) and "takigi_extra_lobes" not in f.header()
    assert not (tmp_path / "m" / "diagnostics.exr").exists()        # nothing to diagnose: as before
    back = read_material(tmp_path / "m")
    assert back.extra_lobes is None
    np.testing.assert_array_equal(back.lobe_count(), np.ones((5, 5)))


def test_nan_texels_count_zero_lobes(tmp_path):
    mat = multi_lobe_material(4, 4, slots=1, fill=1.0)
    for a in (mat.rho_d, mat.rho_s, mat.normal, mat.extra_lobes.rho_s[0]):
        a[1, 2] = np.nan
    mat.psi[1, 2] = np.nan
    write_material_files(tmp_path / "m", mat)
    back = read_material(tmp_path / "m")
    lobes = back.metadata["_maps"]["lobes"]
    assert lobes[1, 2] == 0 and np.all(np.delete(lobes.ravel(), 6) == 2)
    assert np.isnan(back.extra_lobes.rho_s[0, 1, 2]).all()


def _rewrite(path, drop=None, header_drop=None):
    f = OpenEXR.File(str(path), separate_channels=True)
    ch = {k: v.pixels for k, v in f.channels().items() if k != drop}
    header = {k: v for k, v in f.header().items() if k != header_drop}
    OpenEXR.File(header, ch).write(str(path))


def test_broken_lobe_layers_name_the_file_and_channel(tmp_path):
    mat = multi_lobe_material(4, 4, slots=2)
    write_material_files(tmp_path / "m", mat)
    exr = tmp_path / "m" / "material.exr"
    _rewrite(exr, drop="lobe3.sigma_y")
    with pytest.raises(InputError) as e:
        read_material(tmp_path / "m")
    assert "material.exr" in str(e.value) and "lobe3.sigma_y" in str(e.value)
    write_material_files(tmp_path / "m", mat)
    _rewrite(exr, header_drop="takigi_extra_lobes")
    with pytest.raises(InputError, match="takigi_extra_lobes"):
        read_material(tmp_path / "m")


def test_writer_rejects_lobe_maps_of_the_wrong_shape(tmp_path):
    mat = multi_lobe_material(4, 4, slots=1)
    mat.extra_lobes.psi = mat.extra_lobes.psi[:, :3]
    with pytest.raises(InputError, match=r"material\.extra_lobes\.psi"):
        write_material_files(tmp_path / "m", mat)
    assert not (tmp_path / "m" / "material.exr").exists()


# ------------------------------------------------------------------------------ relight
@pytest.mark.parametrize("model", ["paper", "beckmann"])
@pytest.mark.parametrize("view", VIEWS)
def test_two_lobes_are_two_single_lobe_relights_minus_the_duplicated_diffuse(model, view):
    mat = multi_lobe_material(6, 6, model=model, slots=1, fill=1.0)
    primary, second = mat.lobes()
    a = takigi.relight(_single(mat, primary), LIGHTS, view).astype(np.float64)
    b = takigi.relight(_single(mat, second), LIGHTS, view).astype(np.float64)
    # the diffuse term relight(b) counted again: lobe 2 with rho_s = 0, on lobe 2's normal
    b_diffuse = takigi.relight(_single(mat, (np.zeros_like(second[0]),) + second[1:]), LIGHTS, view)
    got = takigi.relight(mat, LIGHTS, view)
    np.testing.assert_allclose(got, a + b - b_diffuse, rtol=1e-5, atol=1e-6)
    assert np.max(np.abs(got - a)) > 1e-3              # the second lobe is really there


@pytest.mark.parametrize("options", [{}, {"fresnel": True}])
def test_empty_slots_add_nothing_and_nan_texels_stay_nan(options):
    mat = multi_lobe_material(6, 6, slots=2, fill=0.0)
    mat.metadata["options"] = options
    single = Material(**{k: getattr(mat, k) for k in ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y")},
                      model=mat.model, metadata=mat.metadata)
    # with fresnel, a lobe of rho_s = 0 evaluated naively adds Schlick's (1 - l.h)^5 term
    np.testing.assert_array_equal(takigi.relight(mat, LIGHTS, VIEWS[1]), takigi.relight(single, LIGHTS, VIEWS[1]))
    mat = multi_lobe_material(6, 6, slots=2, fill=0.5)
    for a in (mat.rho_d, mat.rho_s, mat.normal):
        a[2, 3] = np.nan
    mat.psi[2, 3] = mat.sigma_x[2, 3] = mat.sigma_y[2, 3] = np.nan
    R = takigi.relight(mat, LIGHTS, VIEWS[0])
    assert np.isnan(R[:, 2, 3]).all() and np.isfinite(np.delete(R.reshape(len(LIGHTS), -1, 3), 2 * 6 + 3, 1)).all()


def test_relight_rejects_extra_lobes_of_the_wrong_shape():
    mat = multi_lobe_material(4, 4, slots=1)
    mat.extra_lobes = ExtraLobes.empty(1, (4, 5))
    with pytest.raises(InputError, match=r"material\.extra_lobes\.rho_s"):
        takigi.relight(mat, LIGHTS)


def test_select_keeps_every_lobe():
    mat = multi_lobe_material(6, 6, slots=2, fill=0.7)
    sub = mat.select((slice(1, 4), slice(2, 6)))
    assert sub.shape == (3, 4) and sub.extra_lobes.rho_s.shape == (2, 3, 4, 3)
    np.testing.assert_array_equal(takigi.relight(sub, LIGHTS), takigi.relight(mat, LIGHTS)[:, 1:4, 2:6])


# ------------------------------------------------------------------------------ plot material
def test_material_plot_shows_lobe_count_and_lobe_two(tmp_path):
    from takigi.plots.material import _crop, map_panels, plot_maps
    mat = multi_lobe_material(8, 8, slots=2, fill=0.5)
    panels = {t: img for t, img, _ in map_panels(mat)}
    count = next(img for t, img in panels.items() if t.startswith("specular lobes per texel"))
    np.testing.assert_array_equal(count, mat.lobe_count())
    share = panels["lobe 2 share of specular mass"]
    on = mat.extra_lobes.filled()[0]
    assert np.all(np.isnan(share[~on])) and np.all((share[on] > 0) & (share[on] < 1))
    assert "lobe 2 normal (xyz -> rgb; black: none)" in panels
    assert plot_maps(mat, tmp_path / "m.png").stat().st_size > 10_000
    single = multi_lobe_material(8, 8)
    single.extra_lobes = None
    titles = [t for t, _, _ in map_panels(single)]
    assert any(t.startswith("specular lobes per texel (1..1)") for t in titles) and not any("lobe 2" in t for t in titles)
    # the curves' crop keeps the extra lobes, so its relight (the fitted curve) sums them
    sub = _crop(mat, 2, 5, 1, 4)
    np.testing.assert_array_equal(takigi.relight(sub, LIGHTS), takigi.relight(mat, LIGHTS)[:, 2:5, 1:4])


def test_plot_material_cli_reads_and_draws_extra_lobes(tmp_path, capsys):
    from takigi.cli import main
    mat = multi_lobe_material(8, 8, slots=1, fill=0.5)
    write_material_files(tmp_path / "m", mat)
    assert main(["plot", "material", str(tmp_path / "m"), "-o", str(tmp_path / "maps.png")]) == 0
    from PIL import Image
    img = np.asarray(Image.open(tmp_path / "maps.png").convert("RGB"))
    assert img.shape[0] > 0.6 * img.shape[1] and img.std() > 10      # 11 panels in 3 rows, not blank
