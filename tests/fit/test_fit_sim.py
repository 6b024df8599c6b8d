"""End to end on the virtual gonioreflectometer: takigi.sim -> noisy HDR values -> zarr
observation store (takigi.capture.store) -> `takigi fit STORE --holdout 0.2` -> compare with
the simulator's single-lobe ground truth. A reduced protocol (540 lights) and a 32 x 32
swatch keep it short; bench/bench_fit_accuracy.py runs the issue's full size."""

import json

import numpy as np
import pytest

from takigi.capture.store import StoreWriter
from takigi.cli import main
from takigi.fit.synthetic import ogm_light_dirs
from takigi.material_io import read_material
from takigi.sim import noise_free, simulate_swatch, single_lobe_truth

from takigi.fit.accuracy import hdr_noise as noisy, parameter_errors as errors


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["kinran", "shusu"])
def test_sim_store_fit_accuracy(tmp_path, kind, capsys):
    ld = ogm_light_dirs(theta_step=6.0, phi_step=10.0)
    sw = simulate_swatch(kind, size=32, seed=1)
    truth = single_lobe_truth(sw)
    obs, var = noisy(noise_free(sw, ld), np.random.default_rng(1))
    w = StoreWriter(tmp_path / "obs.zarr", ld, np.tile([0.0, 0.0, 1.0], (len(ld), 1)), 32, 32, dtype="float16",
                    tile=16)
    for b in w.pending():
        l0, l1 = w.batch_range(b)
        w.write_batch(b, obs[l0:l1], var[l0:l1])
    w.commit()
    assert main(["fit", str(tmp_path / "obs.zarr"), "-o", str(tmp_path / "mat"), "--holdout", "0.2", "-q",
                 "--tile", "16"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    mat = read_material(tmp_path / "mat")
    e = errors(mat, truth)
    assert e["_single"] > 50
    assert e["normal_deg"] <= 2.0
    assert e["rho_d"] <= 0.05 and e["rho_s"] <= 0.05
    assert e["sigma_x"] <= 0.10 and e["sigma_y"] <= 0.10
    if e["_aniso"] >= 10:
        assert e["psi_deg"] <= 5.0
    # held-out error on the single-lobe texels is at the noise level; over all texels it is
    # reported (multi-lobe texels cannot be represented by one lobe: docs/fit.md)
    assert line["holdout_relative_rmse"] is not None and line["holdout_relative_rmse"] < 0.5
