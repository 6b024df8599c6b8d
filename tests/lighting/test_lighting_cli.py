import json

import numpy as np
import pytest

from takigi.cli import main
from takigi.lighting.lightset import read_json

from lighting_data import hdri


def test_light_cli(tmp_path):
    out = tmp_path / "lights.json"
    assert main(["light", str(hdri("venice_sunset")), "-n", "20", "-o", str(out)]) == 0
    ls = read_json(out)
    assert len(ls) == 20 and ls.method == "lloyd_sh" and ls.sh9 is not None
    out2 = tmp_path / "mc.json"
    assert main(["light", str(hdri("venice_sunset")), "-n", "16", "--method", "median_cut", "--stops", "1",
                 "-o", str(out2)]) == 0
    mc = read_json(out2)
    np.testing.assert_allclose(mc.irradiance.sum(0), 2 * ls.irradiance.sum(0), rtol=1e-6)


def test_light_cli_dwab_exr(tmp_path):
    from lighting_data import EXR
    src = EXR / "night.exr"
    if not src.exists():
        pytest.skip("shared data missing")
    out = tmp_path / "night.json"
    assert main(["light", str(src), "-n", "20", "--rotate-deg", "90", "-o", str(out)]) == 0
    assert read_json(out).source["rotate_deg"] == 90.0


def test_light_cli_errors(tmp_path, capsys):
    assert main(["light", str(tmp_path / "missing.hdr"), "-o", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("takigi: error: ") and "missing.hdr" in err
    assert not (tmp_path / "x.json").exists()
    assert main(["light", str(hdri("forest_slope")), "-n", "0", "-o", str(tmp_path / "x.json")]) == 2


def test_sky_cli(tmp_path):
    exr, js = tmp_path / "sky.exr", tmp_path / "sky.json"
    assert main(["sky", "--date", "2026-08-15", "--time", "19:10", "--lat", "34.99", "--lon", "135.75",
                 "-o", str(exr), "--lights", str(js), "--until", "19:30", "--step-min", "10", "--height", "32",
                 "--panoramas", str(tmp_path / "frames")]) == 0
    assert len(list((tmp_path / "frames").glob("frame_*.exr"))) == 3
    from takigi.lighting.panorama import read_panorama
    p = read_panorama(exr)
    assert p.rgb.shape == (32, 64, 3) and p.rgb.max() > 0
    doc = json.loads(js.read_text())
    assert [f["time_local"][11:16] for f in doc["frames"]] == ["19:10", "19:20", "19:30"]


@pytest.mark.parametrize("args,what", [(["--date", "2026-02-30"], "--date"), (["--lat", "95"], "--lat"),
                                       (["--time", "24:30"], "--time")])
def test_sky_cli_errors(tmp_path, capsys, args, what):
    base = {"--date": "2026-08-15", "--time": "19:10", "--lat": "34.99", "--lon": "135.75"}
    base.update(dict(zip(args[::2], args[1::2])))
    argv = ["sky"] + [x for kv in base.items() for x in kv] + ["-o", str(tmp_path / "s.exr")]
    assert main(argv) == 2
    assert what in capsys.readouterr().err


def test_fire_cli_and_plots(tmp_path):
    fj = tmp_path / "fire.json"
    assert main(["fire", "-o", str(fj), "--seed", "11", "--frames", "8", "--panoramas", str(tmp_path / "pf")]) == 0
    assert sorted(p.name for p in (tmp_path / "pf").iterdir())[-1] == "frame_007.exr"
    doc = json.loads(fj.read_text())
    assert doc["format"] == "takigi.fire" and doc["seed"] == 11
    assert len(doc["panorama_frames"]["irradiance"]) == 8
    assert not any(k.startswith("_") for k in doc["panorama_frames"])
    png = tmp_path / "flicker.png"
    assert main(["plot", "flicker", str(fj), "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    png2 = tmp_path / "lights.png"
    assert main(["plot", "lights", str(hdri("kiara_1_dawn")), "-n", "8", "-o", str(png2)]) == 0
    assert png2.stat().st_size > 10000
