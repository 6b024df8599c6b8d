"""Parity beyond point lights (issue 21, item 7): the viewer's BTF GLSL, rendered texel by
texel into a float target through the parity page, against the independent reference
takigi.lighting.spread_reference (written from docs/formats/lights.md, no takigi.models):

- lights with spread (sky-like, 0.05-0.35 rad) plus the SH correction;
- near-field fire lights (E = I / d^2, spread asin(a/d) / 2), some below the surface;
- the clamp of the *total* diffuse irradiance (lights + SH) at 0: an SH term negative enough
  to drive the total below 0 in some texels (the old shader clamped the SH term alone: the
  test shows the difference is far above the tolerance there);
- the viewer's specular cull (docs/viewer.md "Shader cost") with a light inside its fade band.

Both models, levels 0 and 2 of a K = 2 pyramid, two views.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from takigi.btf import build_pyramid
from takigi.btf.web import export_web, read_web
from takigi.lighting.spread_reference import Light, level_radiance, sh_irradiance, sphere_light
from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_PARITY
from tests.browser.test_parity import _material

pytestmark = [pytest.mark.browser]
TOL = 1e-3
LEVELS = (0, 2)
VIEWS = [np.array([0.0, 0.0, 1.0]), np.array([0.35, -0.25, 0.9])]


def _dirs(rng, n, th_max=1.25):
    th = rng.uniform(0.0, th_max, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)


def _configs():
    rng = np.random.default_rng(21)
    sky = [{"dir": d.tolist(), "E": rng.uniform(0.3, 2.0, 3).tolist(), "spread": float(s)}
           for d, s in zip(_dirs(rng, 6), rng.uniform(0.05, 0.35, 6))]
    sh = (rng.normal(0, 0.05, (9, 3)) + np.array([[0.3, 0.3, 0.3]] + [[0, 0, 0]] * 8)).tolist()
    # fires 1.5-5 m away, radius 0.25 m; the last one below the surface (z < 0)
    fdir = np.concatenate([_dirs(rng, 4, 1.2), [[0.3, 0.2, -0.93]]])
    fdist = [1.5, 2.5, 3.5, 5.0, 2.0]
    fires = [{"pos": (np.asarray(d) / np.linalg.norm(d) * r).tolist(), "I": [3.0, 0.7, 0.05], "radius": 0.25}
             for d, r in zip(fdir, fdist)]
    key = [{"dir": [0.2, 0.3, 0.93], "E": [0.4, 0.5, 0.6], "spread": 0.004}]
    # an SH term whose irradiance is about minus the key light's, varying with n.x: the
    # total (grey) clamps at 0 in about half the texels
    neg = np.zeros((9, 3))
    neg[0] = 0.05
    neg[2] = -0.5
    neg[3] = -0.5
    grey = [{"dir": [0.2, 0.3, 0.93], "E": [0.5, 0.5, 0.5], "spread": 0.004}]
    # cull: fires + a weak light whose luminance share sits inside the fade band (2-4 %)
    weak = [{"dir": [-0.3, 0.1, 0.95], "E": [0.04, 0.04, 0.04], "spread": 0.1}]
    return {
        "spread+sh": {"lights": sky, "sh": sh},
        "fires": {"lights": key, "fires": fires},
        "clamp": {"lights": grey, "sh": neg.tolist()},
        "cull": {"lights": key + weak, "fires": fires[:3], "cull": 0.02},
    }


def _reference_lights(cfg):
    lights = [Light(np.asarray(l["dir"]) / np.linalg.norm(l["dir"]), np.asarray(l["E"]), l.get("spread", 0.0))
              for l in cfg["lights"]]
    lights += [sphere_light(f["pos"], f["I"], f["radius"]) for f in cfg.get("fires", [])]
    return lights


@pytest.fixture(scope="module")
def parity(tmp_path_factory):
    root = tmp_path_factory.mktemp("parity_spread")
    btfs = {}
    for i, model in enumerate(("paper", "beckmann")):
        export_web(build_pyramid(_material(model, seed=30 + i), lobes=2), root / model)
        btfs[model] = read_web(root / model)
    cfgs = _configs()
    steps, keys = [], []
    with ViewerServer(root, require_bundle=False) as srv:
        for model in btfs:
            steps.append({"goto": f"{srv.url}parity.html?btf=bundle/{model}/btf.json", "wait": WAIT_PARITY})
            keys.append(None)
            for name, cfg in cfgs.items():
                for vi, v in enumerate(VIEWS):
                    for L in LEVELS:
                        steps.append({"expr": f"window.takigiParity.run({json.dumps(dict(cfg, level=L, view=v.tolist()))})"})
                        keys.append((model, name, vi, L))
        out = run_job({"url": srv.url + "parity.html?btf=bundle/paper/btf.json", "wait": WAIT_PARITY, "steps": steps},
                      timeout_s=300)
    assert not console_errors(out), console_errors(out)
    gpu = {}
    for key, res in zip(keys, out["results"]):
        if key is None:
            assert not res["wait_error"], res
        else:
            gpu[key] = np.asarray(res, dtype=np.float64)
    return btfs, cfgs, gpu


def _err(gpu, ref):
    """Largest |gpu - ref| relative to the texel's radiance, floored at 1e-3 of the image's
    largest value (where the clamp drives the diffuse to 0 a pure ratio means nothing)."""
    return float(np.max(np.abs(gpu - ref) / (np.abs(ref) + 1e-3 * np.abs(ref).max())))


@pytest.mark.parametrize("model", ["paper", "beckmann"])
@pytest.mark.parametrize("name", ["spread+sh", "fires", "clamp", "cull"])
@pytest.mark.parametrize("view", range(len(VIEWS)))
@pytest.mark.parametrize("level", LEVELS)
def test_viewer_matches_independent_reference(parity, model, name, view, level):
    btfs, cfgs, gpu = parity
    cfg = cfgs[name]
    lv = btfs[model].levels[level]
    ref = level_radiance(lv, model, VIEWS[view], _reference_lights(cfg), sh9=cfg.get("sh"),
                         options=btfs[model].model_options, cull=cfg.get("cull", 0.0))
    got = gpu[model, name, view, level].reshape(ref.shape)
    err = _err(got, ref)
    print(f"{model} {name} view {view} level {level}: max relative error {err:.2e}")
    assert ref.max() > 0
    assert err < TOL


@pytest.mark.parametrize("model", ["paper", "beckmann"])
def test_total_diffuse_is_clamped_not_the_sh_term(parity, model):
    """Where lights + SH < 0 the diffuse is 0; clamping the SH term alone (the old shader)
    would leave the lights' diffuse there, far outside the tolerance."""
    btfs, cfgs, gpu = parity
    cfg = cfgs["clamp"]
    lv = btfs[model].levels[0]
    nd = lv.diffuse_normal.astype(np.float64)
    nd /= np.linalg.norm(nd, axis=-1, keepdims=True)
    lights = _reference_lights(cfg)
    e_lights = sum(np.asarray(l.irradiance) * np.maximum(nd @ l.direction, 0)[..., None] for l in lights)
    e_sh = sh_irradiance(cfg["sh"], nd)
    clamped = np.all(e_lights + e_sh < 0, axis=-1)
    assert clamped.mean() > 0.05                      # the case is really exercised
    old = level_radiance(lv, model, VIEWS[0], lights, sh9=None, options=btfs[model].model_options) \
        + np.where((nd @ VIEWS[0] > 0)[..., None], lv.rho_d * lv.diffuse_length[..., None] * np.maximum(e_sh, 0), 0) / np.pi
    got = gpu[model, "clamp", 0, 0].reshape(old.shape)
    assert _err(got[clamped], old[clamped]) > 50 * TOL


def test_cull_case_has_a_light_in_the_fade_band(parity):
    """The cull case is not trivial: one light's specular weight is strictly between 0 and 1."""
    from takigi.lighting.spread_reference import cull_weights
    _, cfgs, _ = parity
    w = cull_weights(_reference_lights(cfgs["cull"]), 0.02)
    assert np.any((w > 0.05) & (w < 0.95)), w
