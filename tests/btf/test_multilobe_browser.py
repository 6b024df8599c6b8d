"""Browser parity for materials with extra lobes: the viewer's BTF GLSL (headless chromium,
SwiftShader WebGL2) renders level 0 of a 2- and 3-lobe material as takigi.relight does
(the float16 values the GPU sees, rebuilt with material_from_level0), and level 1 as
evaluate_level does, to the parity test's 1e-3 (tests/browser/test_parity.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import takigi
from takigi.btf import build_pyramid, evaluate_level
from takigi.btf.pyramid import material_from_level0
from takigi.btf.web import export_web, read_web
from tests.btf.conftest import multi_lobe_material

pytestmark = [pytest.mark.browser]
REL_TOL = 1e-3
CASES = {"paper-2": ("paper", 1, 2), "beckmann-2": ("beckmann", 1, 2), "beckmann-3": ("beckmann", 2, 3)}
VIEWS = [np.array([0.0, 0.0, 1.0]), np.array([0.35, -0.25, 0.9])]


def _lights(n=6, seed=4):
    rng = np.random.default_rng(seed)
    th, ph = rng.uniform(0.0, 1.2, n), rng.uniform(0, 2 * np.pi, n)
    return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1), rng.uniform(0.3, 3.0, (n, 3))


@pytest.fixture(scope="module")
def gpu_runs(tmp_path_factory):
    from takigi.view.browser import console_errors, run_job
    from takigi.view.server import ViewerServer
    from tests.browser.conftest import WAIT_PARITY
    root = tmp_path_factory.mktemp("multilobe")
    btfs = {}
    for i, (case, (model, slots, K)) in enumerate(CASES.items()):
        mat = multi_lobe_material(8, 8, model=model, seed=20 + i, slots=slots, fill=0.7)
        mat.rho_d = np.maximum(mat.rho_d, 0.05)          # relative errors need R > 0
        if model == "paper":
            for r in (mat.rho_s, mat.extra_lobes.rho_s):
                r *= 0.5
        btf = build_pyramid(mat, lobes=K, levels=2)
        assert (btf.levels[0].weight > 0).sum(-1).max() == slots + 1
        export_web(btf, root / case)
        btfs[case] = read_web(root / case)
    dirs, E = _lights()
    lights = [{"dir": d.tolist(), "E": e.tolist()} for d, e in zip(dirs, E)]
    steps = []
    with ViewerServer(root, require_bundle=False) as srv:
        for case in btfs:
            steps.append({"goto": f"{srv.url}parity.html?btf=bundle/{case}/btf.json", "wait": WAIT_PARITY})
            steps.append({"expr": "window.takigiParity.info"})
            for v in VIEWS:
                for level in (0, 1):
                    steps.append({"expr": "window.takigiParity.run("
                                  f"{json.dumps({'level': level, 'view': v.tolist(), 'lights': lights})})"})
        first = next(iter(btfs))
        out = run_job({"url": f"{srv.url}parity.html?btf=bundle/{first}/btf.json", "wait": WAIT_PARITY,
                       "steps": steps}, timeout_s=300)
    assert not console_errors(out), console_errors(out)
    res = iter(out["results"])
    gpu = {}
    for case, (model, _slots, K) in CASES.items():
        nav = next(res)
        assert not nav["wait_error"], nav
        info = next(res)
        assert info["float_target"] and info["lobes"] == K and info["model"] == model
        for vi in range(len(VIEWS)):
            for level in (0, 1):
                gpu[case, vi, level] = np.asarray(next(res), dtype=np.float64)
    return btfs, gpu, dirs, E


def _rel(gpu, ref):
    return float(np.max(np.abs(gpu - ref) / np.abs(ref)))


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("view", range(len(VIEWS)))
def test_multilobe_level0_matches_relight_on_the_gpu(gpu_runs, case, view):
    btfs, gpu, dirs, E = gpu_runs
    # float16 rounds each slot's slope and the diffuse normal apart, so material_from_level0
    # gives an empty primary and every slot as an extra lobe: exactly what the GPU sums
    mat = material_from_level0(btfs[case])
    assert mat.extra_lobes is not None and (btfs[case].levels[0].weight > 0).sum(-1).max() == CASES[case][1] + 1
    R = takigi.relight(mat, dirs, VIEWS[view]).astype(np.float64)
    ref = np.einsum("nhwc,nc->hwc", R, E) / np.pi
    assert ref.min() > 0
    err = _rel(gpu[case, view, 0].reshape(ref.shape), ref)
    print(f"{case} view {view} level 0 vs takigi.relight: max relative error {err:.2e}")
    assert err < REL_TOL


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("view", range(len(VIEWS)))
def test_multilobe_level1_matches_evaluate_level_on_the_gpu(gpu_runs, case, view):
    btfs, gpu, dirs, E = gpu_runs
    R = evaluate_level(btfs[case], 1, dirs, VIEWS[view])
    ref = np.einsum("hwnc,nc->hwc", R, E) / np.pi
    err = _rel(gpu[case, view, 1].reshape(ref.shape), ref)
    print(f"{case} view {view} level 1 vs evaluate_level: max relative error {err:.2e}")
    assert err < REL_TOL
