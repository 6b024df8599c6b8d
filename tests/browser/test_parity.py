"""Parity (issue 7, "must show"): the viewer's BTF GLSL, rendered into a float target in
headless chromium (SwiftShader WebGL2), matches the Python reference to 1e-3 relative
error for both models, several pyramid levels and K = 2:
- level 0 against takigi.relight of the material the level holds (float16-rounded);
- every level against takigi.btf.evaluate_level (the pyramid's level evaluation).
Also: the level the shader picks from screen-space uv derivatives is log2(footprint).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import takigi
from takigi.btf import build_pyramid, evaluate_level
from takigi.btf.web import export_web, read_web
from takigi.material import Material
from takigi.view.browser import console_errors, run_job
from takigi.view.server import ViewerServer
from tests.browser.conftest import WAIT_PARITY

pytestmark = [pytest.mark.browser]
REL_TOL = 1e-3
LEVELS = (0, 1, 2, 3)


def _material(model: str, seed: int, size: int = 16) -> Material:
    rng = np.random.default_rng(seed)
    n = np.concatenate([rng.normal(0, 0.2, (size, size, 2)), np.ones((size, size, 1))], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    f = lambda lo, hi, shape: rng.uniform(lo, hi, shape).astype(np.float32)  # noqa: E731
    return Material(rho_d=f(0.05, 0.6, (size, size, 3)), rho_s=f(0.05, 0.8, (size, size, 3)),
                    normal=n.astype(np.float32), psi=f(0, np.pi, (size, size)),
                    sigma_x=f(0.06, 0.4, (size, size)), sigma_y=f(0.06, 0.4, (size, size)), model=model)


def _lights(seed: int, n: int = 6):
    rng = np.random.default_rng(seed)
    th = rng.uniform(0.0, 1.25, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    return d, rng.uniform(0.3, 3.0, (n, 3))


VIEWS = [np.array([0.0, 0.0, 1.0]), np.array([0.35, -0.25, 0.9])]


@pytest.fixture(scope="module")
def parity(tmp_path_factory):
    """GPU radiance per (model, view, level) from one browser session."""
    root = tmp_path_factory.mktemp("parity")
    btfs, jobs = {}, []
    for i, model in enumerate(("paper", "beckmann")):
        export_web(build_pyramid(_material(model, seed=10 + i), lobes=2), root / model)
        btfs[model] = read_web(root / model)          # the float16 values the GPU sees
    dirs, E = _lights(3)
    lights = [{"dir": d.tolist(), "E": e.tolist()} for d, e in zip(dirs, E)]
    steps = []
    with ViewerServer(root, require_bundle=False) as srv:
        for model in btfs:
            steps.append({"goto": f"{srv.url}parity.html?btf=bundle/{model}/btf.json", "wait": WAIT_PARITY})
            steps.append({"expr": "window.takigiParity.info"})
            for vi, v in enumerate(VIEWS):
                for L in LEVELS:
                    steps.append({"expr": f"window.takigiParity.run({json.dumps({'level': L, 'view': v.tolist(), 'lights': lights})})"})
            steps.append({"expr": "[0.25, 1, 4, 6].map(s => window.takigiParity.lod([s / 16, 0.5 * s / 16]))"})
        out = run_job({"url": srv.url + "parity.html?btf=bundle/paper/btf.json", "wait": WAIT_PARITY, "steps": steps},
                      timeout_s=300)
    assert not console_errors(out), console_errors(out)
    res = iter(out["results"])
    gpu = {}
    for model in btfs:
        nav = next(res)
        assert not nav["wait_error"], nav
        info = next(res)
        assert info["float_target"] and info["lobes"] == 2 and info["model"] == model
        for vi in range(len(VIEWS)):
            for L in LEVELS:
                gpu[model, vi, L] = np.asarray(next(res), dtype=np.float64)
        gpu[model, "lod"] = next(res)
    return btfs, gpu, dirs, E


def _rel(gpu, ref):
    return float(np.max(np.abs(gpu - ref) / np.abs(ref)))


@pytest.mark.parametrize("model", ["paper", "beckmann"])
@pytest.mark.parametrize("view", range(len(VIEWS)))
def test_level0_matches_relight(parity, model, view):
    btfs, gpu, dirs, E = parity
    lv = btfs[model].levels[0]
    assert np.all(lv.weight[..., 1] == 0) and np.all(lv.diffuse_length == 1)
    mat = Material(rho_d=lv.rho_d, rho_s=lv.rho_s[..., 0, :], normal=lv.lobe_normals()[:, :, 0], psi=lv.psi[..., 0],
                   sigma_x=lv.sigma[..., 0, 0], sigma_y=lv.sigma[..., 0, 1], model=model,
                   metadata={"options": dict(btfs[model].model_options)})
    R = takigi.relight(mat, dirs, VIEWS[view]).astype(np.float64)        # (n, H, W, 3)
    ref = np.einsum("nhwc,nc->hwc", R, E) / np.pi
    assert ref.min() > 0
    err = _rel(gpu[model, view, 0].reshape(ref.shape), ref)
    print(f"{model} view {view} level 0 vs takigi.relight: max relative error {err:.2e}")
    assert err < REL_TOL


@pytest.mark.parametrize("model", ["paper", "beckmann"])
@pytest.mark.parametrize("view", range(len(VIEWS)))
@pytest.mark.parametrize("level", LEVELS)
def test_levels_match_evaluate_level(parity, model, view, level):
    btfs, gpu, dirs, E = parity
    lv = btfs[model].levels[level]
    if level > 0:   # coarse levels really use both lobe slots
        assert np.mean(lv.weight[..., 1] > 0) > 0.25
    R = evaluate_level(btfs[model], level, dirs, VIEWS[view])             # (H, W, n, 3)
    ref = np.einsum("hwnc,nc->hwc", R, E) / np.pi
    err = _rel(gpu[model, view, level].reshape(ref.shape), ref)
    print(f"{model} view {view} level {level} vs evaluate_level: max relative error {err:.2e}")
    assert err < REL_TOL


@pytest.mark.parametrize("model", ["paper", "beckmann"])
def test_lod_from_uv_derivatives(parity, model):
    """uv advancing s/16 per pixel on a 16-texel level 0 is a footprint of s texels."""
    _, gpu, _, _ = parity
    got = np.asarray(gpu[model, "lod"])
    np.testing.assert_allclose(got, np.log2([0.25, 1, 4, 6]), atol=1e-4)
