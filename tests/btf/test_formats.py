"""The zarr store, the web export (the loader test) and the material set: round trips and
clear errors for corrupt or truncated files; the CLI end to end."""

import json
from pathlib import Path

import numpy as np
import pytest

from takigi.btf import build_pyramid, evaluate_level
from takigi.btf.materialset import make_entry, read_material_set, write_material_set
from takigi.btf.pyramid import BTFLevel
from takigi.btf.store import read_btf, write_btf
from takigi.btf.web import export_web, read_web
from takigi.errors import InputError


@pytest.fixture
def btf(random_mat):
    return build_pyramid(random_mat(16, 8), lobes=2)


def test_store_round_trip_is_exact(btf, tmp_path):
    p = write_btf(btf, tmp_path / "a.btf.zarr")
    assert not (tmp_path / "a.btf.zarr.partial").exists()
    back = read_btf(p)
    assert back.model == btf.model and back.lobes == 2 and back.sizes == btf.sizes
    assert back.model_options == btf.model_options
    for a, b in zip(btf.levels, back.levels):
        for name in BTFLevel.ARRAYS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def _chunk_files(store: Path, level: int, name: str):
    return sorted(p for p in (store / "levels" / str(level) / name).rglob("*") if p.is_file() and p.name != "zarr.json")


def test_store_corruption_and_truncation_name_the_array(btf, tmp_path):
    p = write_btf(btf, tmp_path / "a.btf.zarr")
    chunk = _chunk_files(p, 1, "rho_s")[0]
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    with pytest.raises(InputError, match="levels/1/rho_s"):
        read_btf(p)
    p = write_btf(btf, tmp_path / "b.btf.zarr")
    _chunk_files(p, 2, "sigma")[0].unlink()         # truncated: zarr would read fill values
    with pytest.raises(InputError, match="levels/2/sigma.*corrupt"):
        read_btf(p)
    p = write_btf(btf, tmp_path / "c.btf.zarr")
    import shutil
    shutil.rmtree(p / "levels" / "3")
    with pytest.raises(InputError, match="levels/3"):
        read_btf(p)
    with pytest.raises(InputError, match="no such BTF store"):
        read_btf(tmp_path / "missing.btf.zarr")
    (tmp_path / "junk").mkdir()
    with pytest.raises(InputError, match="junk"):
        read_btf(tmp_path / "junk")


def test_web_export_decodes_to_the_same_parameters(btf, tmp_path):
    d = export_web(btf, tmp_path / "web")
    desc = json.loads((d / "btf.json").read_text())
    assert desc["format"] == "takigi-btf-web" and desc["lobes"] == 2 and len(desc["levels"]) == len(btf.levels)
    lv0 = desc["levels"][0]
    assert (lv0["width"], lv0["height"]) == (8, 16)
    raw = np.frombuffer((d / lv0["textures"]["lobe0_geom"]["file"]).read_bytes(), "<f2").reshape(16, 8, 4)
    np.testing.assert_allclose(raw[..., 2], btf.levels[0].sigma[..., 0, 0], rtol=1e-3)   # B = sigma_x
    back = read_web(d)
    for a, b in zip(btf.levels, back.levels):
        for name in BTFLevel.ARRAYS:
            x, y = getattr(a, name), getattr(b, name)
            np.testing.assert_allclose(y, x, rtol=1e-3, atol=1e-4, err_msg=name)
    L = np.array([[0.2, 0.1, 0.97], [0.0, 0.0, 1.0]])
    L /= np.linalg.norm(L, axis=-1, keepdims=True)
    for level in (0, 2):
        np.testing.assert_allclose(evaluate_level(back, level, L), evaluate_level(btf, level, L), rtol=2e-2, atol=2e-3)


def test_web_export_errors(btf, tmp_path):
    d = export_web(btf, tmp_path / "web")
    f = d / "L1_lobe1_color.bin"
    f.write_bytes(f.read_bytes()[:-10])
    with pytest.raises(InputError, match="L1_lobe1_color.bin.*truncated"):
        read_web(d)
    d = export_web(btf, tmp_path / "web2")
    f = d / "L0_diffuse.bin"
    b = bytearray(f.read_bytes())
    b[5] ^= 0x55
    f.write_bytes(bytes(b))
    with pytest.raises(InputError, match="corrupt"):
        read_web(d)
    d = export_web(btf, tmp_path / "web3")
    (d / "btf.json").write_text("{ not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_web(d)
    with pytest.raises(InputError, match="btf.json"):
        read_web(tmp_path / "nothing")


def test_material_set_round_trip_and_errors(btf, tmp_path):
    for name in ("kinran", "shusu"):
        export_web(btf, tmp_path / name)
    entries = [make_entry("kinran", "kinran/btf.json", 24, (32, 32)),
               make_entry("shusu", "shusu/btf.json", (60, 40), (40, 40))]
    p = write_material_set(entries, tmp_path / "materials.json")
    back = read_material_set(p)
    assert [e.name for e in back] == ["kinran", "shusu"]
    assert back[1].tile_size_m == pytest.approx((40 / 60 / 100, 40 / 40 / 100))
    with pytest.raises(InputError, match="threads_per_cm"):
        make_entry("kikko", "k/btf.json", -1, 10)
    with pytest.raises(InputError, match="cotton"):
        write_material_set([make_entry("cotton", "cotton/btf.json", 10, 10)], tmp_path / "m2.json")


def test_cli_build_info_export_and_material_set(random_mat, tmp_path, capsys):
    from takigi.cli import main
    from takigi.material_io import write_material_files
    write_material_files(tmp_path / "mat", random_mat(8, 8))
    assert main(["btf", "build", str(tmp_path / "mat"), "-o", str(tmp_path / "m.btf.zarr"), "--lobes", "3"]) == 0
    assert main(["btf", "info", str(tmp_path / "m.btf.zarr")]) == 0
    info = json.loads(capsys.readouterr().out.split("\n", 1)[1])
    assert info["lobes"] == 3 and len(info["levels"]) == 4
    assert main(["btf", "export-web", str(tmp_path / "m.btf.zarr"), "-o", str(tmp_path / "web" / "kinran")]) == 0
    assert read_web(tmp_path / "web" / "kinran").lobes == 3
    assert main(["btf", "material-set", "-o", str(tmp_path / "web" / "materials.json"),
                 "--add", "kinran", "kinran", "24", "32x32"]) == 0
    assert read_material_set(tmp_path / "web" / "materials.json")[0].btf == "kinran/btf.json"
    assert main(["btf", "build", str(tmp_path / "mat"), "-o", str(tmp_path / "x.zarr"), "--lobes", "7"]) == 2
    assert "lobes" in capsys.readouterr().err
    assert main(["btf", "info", str(tmp_path / "nope.zarr")]) == 2


def test_non_physical_lobes_fail_export_clearly_and_clamp(random_mat, tmp_path):
    mat = random_mat(8, 8)
    mat.rho_s[2, 3] = 1e9
    btf = build_pyramid(mat)
    with pytest.raises(InputError, match="max-mass"):
        export_web(btf, tmp_path / "w")
    assert not (tmp_path / "w").exists() and not (tmp_path / "w.partial").exists()
    btf = build_pyramid(mat, max_mass=2.0)
    assert btf.source["clamped_texels"] == 1
    assert float(btf.levels[0].rho_s[2, 3, 0] @ [0.2126, 0.7152, 0.0722]) == pytest.approx(2.0, rel=1e-5)
    read_web(export_web(btf, tmp_path / "w"))


def test_build_material_set_writes_every_weave(random_mat, tmp_path):
    from takigi.btf import build_material_set
    p = build_material_set({"kinran": (random_mat(8, 8), 24, 32), "cotton": (random_mat(4, 4), (10, 12), 8)},
                           tmp_path / "set")
    entries = read_material_set(p)
    assert [e.name for e in entries] == ["kinran", "cotton"]
    assert read_web(tmp_path / "set" / "cotton").sizes[0] == (4, 4)
    assert entries[1].tile_size_m == pytest.approx((8 / 10 / 100, 8 / 12 / 100))
