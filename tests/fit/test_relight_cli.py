"""Relighting against the model reference, and the CLI end to end (fit -> relight -> plot)."""

import json

import numpy as np

import takigi
from takigi.cli import main
from takigi.fit.synthetic import ogm_light_dirs, random_parameters, render
from takigi.frames import dir_from_angles_deg
from takigi.material import Material
from takigi.models import beckmann
from takigi.relighting import tone_map


def test_relight_matches_model():
    rng = np.random.default_rng(0)
    gt = random_parameters((3, 5), rng)
    mat = Material(model="beckmann", **{k: gt[k] for k in ("rho_d", "rho_s", "normal", "psi", "sigma_x", "sigma_y")})
    ls = dir_from_angles_deg([10, 40, 70], [0, 120, 250])
    v = dir_from_angles_deg(20, 45)
    R = takigi.relight(mat, ls, view_dir=v)
    assert R.shape == (3, 3, 5, 3)
    ref = beckmann.reflectance(ls[1], v, gt["normal"], gt["psi"], gt["sigma_x"], gt["sigma_y"], gt["rho_d"], gt["rho_s"])
    np.testing.assert_allclose(R[1], ref, rtol=1e-5)
    assert tone_map(np.array([[[0.0, 1.0, np.nan]]])).tolist() == [[[255, 0, 255]]]
    assert tone_map(np.array([[[0.0, 1.0, 1e9]]]))[0, 0].tolist() == [0, 188, 255]


def test_cli_fit_relight_plot(tmp_path, capsys):
    rng = np.random.default_rng(1)
    ld = ogm_light_dirs(theta_step=6.0, phi_step=10.0)
    gt = random_parameters((4, 4), rng)
    cap = render(gt, ld, rng=rng)
    store = tmp_path / "cap.npz"
    np.savez(store, observations=cap.observations, variance=cap.variance, light_dirs=ld)
    out = tmp_path / "m"
    assert main(["fit", str(store), "-o", str(out), "--holdout", "0.2", "-q"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["fitted_texels"] == 16 and line["holdout_relative_rmse"] < 0.05
    assert main(["relight", str(out), "--light", "30", "60", "-o", str(tmp_path / "r.exr")]) == 0
    assert (tmp_path / "r.exr").is_file() and (tmp_path / "r.png").is_file()
    assert main(["plot", "material", str(out), "-o", str(tmp_path / "p.png"), "--store", str(store),
                 "--texel", "1", "2"]) == 0
    assert (tmp_path / "p.png").stat().st_size > 1000 and (tmp_path / "p_curves.png").is_file()
    # user errors: one line, exit 2
    assert main(["fit", str(tmp_path / "nope"), "-o", str(out)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["relight", str(tmp_path), "--light", "30", "0"]) == 2
    assert "material.exr is missing" in capsys.readouterr().err
