"""`takigi capture ...` and `takigi plot capture` end to end (small protocol)."""

import json

import numpy as np

from takigi.cli import main


def test_protocol_full_ogm(tmp_path, capsys):
    assert main(["capture", "protocol", "--out", str(tmp_path / "p.json")]) == 0
    doc = json.loads((tmp_path / "p.json").read_text())
    assert len(doc["lights"]) == 2160 and len(doc["exposures_s"]) == 6
    th = sorted({l["theta_deg"] for l in doc["lights"]})
    ph = sorted({l["phi_deg"] for l in doc["lights"]})
    assert th[0] == 0 and th[-1] == 87 and len(th) == 30 and ph[-1] == 355 and len(ph) == 72
    assert doc["exposures_s"] == [1 / 4000, 1 / 640, 1 / 125, 1 / 20, 1 / 4, 1.0]
    assert "12960 images" in capsys.readouterr().out


def test_simulate_merge_info_plot(tmp_path, capsys):
    cap, store = tmp_path / "cap", tmp_path / "obs.zarr"
    assert main(["capture", "simulate", str(cap), "--kind", "kikko", "--size", "16", "--theta-step-deg", "30",
                 "--phi-step-deg", "90", "--quiet"]) == 0
    assert (cap / "truth.npz").exists() and (cap / "manifest.json").exists()
    assert len(list((cap / "images").glob("*.png"))) == 12 * 6
    assert main(["capture", "info", str(cap)]) == 0
    assert "12 light directions, 72 images" in capsys.readouterr().out
    assert main(["capture", "merge", str(cap), str(store), "--quiet"]) == 0
    assert main(["capture", "info", str(store)]) == 0
    assert "12 lights x 16 x 16" in capsys.readouterr().out
    assert main(["plot", "capture", str(store), "--out", str(tmp_path / "plots")]) == 0
    for name in ("lights.png", "regions.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 5000
    assert main(["plot", "capture", str(store), "--out", str(tmp_path / "p2"), "--region", "corner=0:4,0:4"]) == 0
    assert main(["plot", "capture", str(store), "--out", str(tmp_path / "p3"), "--region", "bad=0:40,0:4"]) == 2


def test_region_means_match_direct_average(tiny_capture, tmp_path):
    from takigi.capture.merge import merge_capture
    from takigi.capture.store import open_store
    from takigi.plots.capture import LUMA, region_means
    cap, _ = tiny_capture
    merge_capture(cap, tmp_path / "o.zarr", quiet=True)
    o = open_store(tmp_path / "o.zarr")
    mask = np.zeros((24, 24), bool)
    mask[3:10, 5:20] = True
    obs, var = o.read_tile(0, 24, 0, 24)
    ok = np.isfinite(var).all(-1) & mask[None]
    expect = np.array([(obs[i] @ LUMA)[ok[i]].mean() for i in range(len(obs))])
    got = region_means(o, {"r": mask}, tile=8)["r"]
    assert np.allclose(got, expect, rtol=1e-5)
