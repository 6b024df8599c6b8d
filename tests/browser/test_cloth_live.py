"""The maiginu as live cloth in the viewer (issue 20, "Where it runs" and "Browser test"):

- two frames 0.5 s apart differ in the costume region (ID pass);
- the costume stays attached to the figure: the drawn mesh's pinned vertices, in world
  coordinates, within 0.1 mm of their bones' targets computed here from the clip by
  takigi.motion.fk (R_j (x - B_j) + p_j, plus the performer node's offset);
- the browser's cloth after N steps from a checkpoint equals Python's reference
  (takigi.cloth.session.Run stepped from the start) to 1e-4 m;
- determinism: the same T twice gives identical cloth bits and identical PNG bytes, in
  any order; T reached from the start (checkpoints ignored) agrees with T from its checkpoint;
- ?cloth=off keeps the skinned robe; no console errors.
- the interactive viewer steps in a Web Worker (cloth/worker.ts): its drawn cloth is the
  reference's (the float32 of Python's bits) at the clock's step, the figure is posed at the
  drawn step's time while the worker is behind (the pins stay on their bones), two frames
  0.5 s apart differ in the costume, and the main thread's share of a frame is not a step.

The bundle: the small fixture bundle (tests/browser/fixture_bundle.py) with the performer
carrying a 1 s test walk (tests/browser/walk_clip.py) and its live garment written by
takigi.cloth.bundle_io (checkpoints every 0.5 s). Small canvas, few steps: SwiftShader is slow.
"""

from __future__ import annotations

import numpy as np
import pytest

from takigi.cloth.bundle_io import read_cloth
from takigi.cloth.session import Run, default_setup
from takigi.motion import fk, quat
from takigi.scene import skeleton as sk
from takigi.view.browser import console_errors, run_job
from takigi.view.options import capabilities, check_options
from takigi.view.render import viewer_query
from takigi.view.server import ViewerServer
from takigi.errors import InputError
from tests.browser.cloth_bundle import build_cloth_bundle
from tests.browser.conftest import WAIT_READY, png_array
from tests.browser.fixture_bundle import build_fixture_bundle

pytestmark = [pytest.mark.browser]

W, H = 160, 120
T_A, T_B = 0.25, 0.75          # 15 steps after the checkpoints at 0 and 0.5 s
T_C = 0.9
EVERY_S = 0.5


@pytest.fixture(scope="module")
def cloth_case(tmp_path_factory):
    bundle, clip, pos = build_cloth_bundle(tmp_path_factory.mktemp("cloth") / "bundle", 1.0, EVERY_S)
    return bundle, clip, np.asarray(pos, np.float64)


def _job(bundle, query: str, steps: list) -> dict:
    with ViewerServer(bundle) as srv:
        return run_job({"url": f"{srv.url}index.html?{query}", "width": W, "height": H, "wait": WAIT_READY,
                        "steps": steps}, timeout_s=600)


X = "Array.from(window.takigi.app.cloth.solver.x)"


@pytest.fixture(scope="module")
def live(cloth_case):
    bundle, clip, pos = cloth_case
    c = "window.takigi.app.cloth"
    steps = [
        {"expr": f"({c} !== null && "
                 "window.takigi.app.bundle.performer.scene.getObjectByName('garment').visible === false)"},
        {"expr": f"window.takigi.renderIdsAt({T_A})"},
        {"expr": f"window.takigi.renderIdsAt({T_B})"},
        {"expr": f"({c}.advanceTo({T_A}), {{k: {c}.k, base: {c}.base, x: {X}, "
                 f"drawn: Array.from({c}.mesh.geometry.attributes.position.array), "
                 f"world: {c}.mesh.matrixWorld.elements.slice()}})"},
        {"expr": f"({c}.advanceTo({T_B}), {{k: {c}.k, base: {c}.base, x: {X}, stepMs: {c}.stats.stepMs}})"},
        {"expr": f"window.takigi.renderAt({T_B})"},
        {"expr": f"window.takigi.renderAt({T_A})"},
        {"expr": f"window.takigi.renderAt({T_B})"},
        {"expr": f"({c}.advanceTo({T_B}), {X})"},
        # from the start: only the first checkpoint (t = 0), 45 steps to T_B
        {"expr": f"({c}.checkpointLimit = 1, {c}.advanceTo({T_B}), {{base: {c}.base, x: {X}}})"},
        {"expr": f"(() => {{ const t0 = performance.now(); {c}.writeMesh({c}.solver.x); return performance.now() - t0; }})()"},
        {"expr": f"({c}.checkpointLimit = Infinity, [181, 195, 225].map(k => {c}.trackPair(k)))"},
        # the same 15 steps on the tracks from the posed skeleton instead of the baked ones
        {"expr": f"({c}.trackSource = 'skeleton', {c}.solver = null, {c}.advanceTo({T_A}), {X})"},
        # posing the figure for the test hooks does not step the cloth; drawing a frame does
        {"expr": f"(() => {{ const n = {c}.stats.steps; window.takigi.jointWorldPositions(['Hips'], 0.6); "
                 f"const a = {c}.stats.steps - n; window.takigi.renderAt(0.6); return [a, {c}.stats.steps - n]; }})()"},
        # the interactive bound (2 steps a frame): behind by more, the cloth skips ahead and is
        # not the defined state; render mode (no bound) then restarts it from its checkpoint
        {"expr": f"(() => {{ {c}.trackSource = 'baked'; {c}.solver = null; {c}.maxSteps = 2; {c}.advanceTo(0.6); "
                 f"const s0 = {c}.stats.skipped; {c}.advanceTo({T_C}); const r = {{k: {c}.k, exact: {c}.exact, "
                 f"skipped: {c}.stats.skipped - s0}}; {c}.maxSteps = undefined; {c}.advanceTo({T_C}); "
                 f"return {{...r, k2: {c}.k, exact2: {c}.exact, x: {X}}}; }})()"},
    ]
    out = _job(bundle, viewer_query(W, H, camera="closeup", fire="off"), steps)   # the floor mirror on
    return out, out["results"]


def _costume(ids: np.ndarray) -> np.ndarray:
    g = ids.astype(int)
    return (g[..., 0] > 200) & (g[..., 2] < 60) & ~((g[..., 1] > 200))   # (1, slot * 32 / 255, 0)


def test_live_cloth_replaces_the_skinned_robe_and_reports_no_errors(live):
    out, r = live
    assert r[0] is True
    assert console_errors(out) == []


def test_two_frames_half_a_second_apart_differ_in_the_costume(live):
    _, r = live
    a, b = _costume(png_array(r[1])), _costume(png_array(r[2]))
    assert a.sum() > 300 and b.sum() > 300                # the costume is in view in both
    changed = (a != b).sum()
    print(f"costume pixels {a.sum()} / {b.sum()}, changed {changed}")
    assert changed > 0.05 * a.sum()


def _bones_at(clip, data, t: float):
    """World positions and rotations of the clip's joints at performance time t (takigi.motion.fk)."""
    rot, root = clip.sample(clip.times[0] + t)
    return fk.compose(clip.parents, clip.offsets, rot, root)


def _pin_error(cloth_case, k: int, drawn: list, world: list) -> tuple[float, float]:
    """Max distance (m) of the drawn mesh's pinned vertices (world) from their bones' targets at
    step k, R_j (x - B_j) + p_j by takigi.motion.fk, and how far those targets moved from the bind pose."""
    bundle, clip, pos = cloth_case
    data = read_cloth(bundle)
    A = data["arrays"]
    pin_idx = A["model.pinIndex"]
    bones = data["header"]["bones"]
    # the bind-pose drape of each pinned vertex: offset from its bone plus the bone's bind position
    x_bind = A["pinOffset"].reshape(-1, 3) + np.array([sk.POSITIONS[bones[b]] for b in A["pinBone"]])
    t = data["header"]["clock"]["t_start_s"] + k * data["header"]["clock"]["dt_s"]
    wpos, wrot = _bones_at(clip, data, t)
    j = np.array([clip.joints.index(bones[b]) for b in A["pinBone"]])
    R = quat.to_matrix(wrot[j])
    ref = np.einsum("kab,kb->ka", R, x_bind - np.array([sk.POSITIONS[bones[b]] for b in A["pinBone"]])) + wpos[j]
    ref_world = ref + pos                                  # the performer node's offset on the stage
    M = np.array(world).reshape(4, 4).T                   # three.js matrices are column-major
    d = np.array(drawn).reshape(-1, 3)[pin_idx]
    w = d @ M[:3, :3].T + M[:3, 3]
    return float(np.linalg.norm(w - ref_world, axis=1).max()), float(np.linalg.norm(ref - x_bind, axis=1).max())


def test_pinned_vertices_stay_on_their_bones(live, cloth_case):
    _, r = live
    err, moved = _pin_error(cloth_case, r[3]["k"], r[3]["drawn"], r[3]["world"])
    print(f"pinned vertices: max distance from their bones {err * 1000:.4f} mm (moved {moved:.3f} m)")
    assert moved > 0.01                                   # the bones moved, so the check is not trivial
    assert err <= 1e-4


@pytest.fixture(scope="module")
def python_states(cloth_case):
    _, clip, _ = cloth_case
    run = Run(default_setup(), clip)
    out = {}
    for t in (T_A, T_B, T_C):
        run.advance_to(t)
        out[t] = (run.k, run.solver.x.copy())
    return out


def test_browser_steps_equal_the_python_reference(live, python_states, cloth_case):
    _, r = live
    data = read_cloth(cloth_case[0])
    steps = data["header"]["checkpoints"]["steps"]
    for t, res in ((T_A, r[3]), (T_B, r[4])):
        k, ref = python_states[t]
        assert res["k"] == k
        n = k - steps[res["base"]]
        assert n == 15                                   # N steps taken in the browser from the checkpoint
        x = np.array(res["x"]).reshape(-1, 3)
        start = data["checkpoints"][res["base"], 0]
        d = np.abs(x - ref).max()
        print(f"t = {t}: {n} browser steps from the checkpoint, cloth moved {np.abs(ref - start).max() * 1000:.1f} mm, "
              f"max |browser - Python| {d:.3g} m; {r[4]['stepMs']:.1f} ms a step")
        assert np.abs(ref - start).max() > 1e-3           # the steps moved the cloth
        assert d <= 1e-4


def test_same_time_gives_the_same_state_and_frame(live):
    _, r = live
    assert r[8] == r[4]["x"]                              # T_B again, after T_A in between: the same bits
    assert r[5] == r[7]                                   # and the same PNG bytes
    assert r[5] != r[6]


def test_time_from_the_start_agrees_with_time_from_its_checkpoint(live):
    _, r = live
    assert r[9]["base"] == 0
    d = np.abs(np.array(r[9]["x"]) - np.array(r[4]["x"])).max()
    print(f"T = {T_B} s from the start (45 steps) vs from the 0.5 s checkpoint (15 steps): max difference {d:.3g} m; "
          f"normals and tangents of the drawn mesh {r[10]:.2f} ms")
    assert d <= 1e-4


def test_cloth_off_keeps_the_skinned_robe(cloth_case):
    bundle = cloth_case[0]
    out = _job(bundle, viewer_query(W, H, extra={"cloth": "off"}),
               [{"expr": "[window.takigi.app.cloth === null, "
                         "window.takigi.app.bundle.performer.scene.getObjectByName('garment').visible]"}])
    assert out["results"][0] == [True, True]
    assert console_errors(out) == []


def test_cloth_option_checked_against_the_bundle(cloth_case, tmp_path):
    bundle = cloth_case[0]
    assert capabilities(bundle).cloth
    plain = build_fixture_bundle(tmp_path / "plain")
    assert not capabilities(plain).cloth
    with pytest.raises(InputError, match="no live garment"):
        check_options(plain, cloth="live")
    with pytest.raises(InputError, match="live or off"):
        check_options(bundle, cloth="draped")
    with pytest.raises(InputError, match="holds still"):
        check_options(bundle, cloth="live", still=True)
    check_options(bundle, cloth="off")


def test_skeleton_tracks_agree_with_the_baked_ones(live, python_states):
    """The live path (pins' targets and capsules from the posed skeleton, R_j (x - B_j) + p_j)
    against the reference's numbers the bundle carries; and what the difference does to the
    cloth in 15 steps (contacts switch: the state is sensitive to its inputs' last bits)."""
    _, r = live
    worst = max(np.abs(np.array(p["skeleton"]) - np.array(p["baked"])).max() for p in r[11])
    d = np.abs(np.array(r[12]).reshape(-1, 3) - python_states[T_A][1]).max()
    print(f"skeleton vs baked tracks: max {worst:.3g} m; cloth after 15 steps on the skeleton's tracks vs Python: "
          f"max {d * 1000:.3f} mm")
    assert worst <= 1e-5
    assert d <= 5e-3


def test_only_drawn_frames_step_the_cloth(live):
    _, r = live
    assert r[13][0] == 0 and r[13][1] > 0


def test_interactive_bound_skips_then_render_mode_is_exact_again(live, python_states):
    _, r = live
    res = r[14]
    k = python_states[T_C][0]
    assert res["k"] == k and res["exact"] is False and res["skipped"] == (k - 216) - 2   # 0.6 s is step 216
    assert res["k2"] == k and res["exact2"] is True
    assert np.abs(np.array(res["x"]).reshape(-1, 3) - python_states[T_C][1]).max() == 0.0


# The interactive viewer (no mode=render), its clock paused (?paused=1), the step in the worker.
DRAWN = "Array.from(window.takigi.app.cloth.mesh.geometry.attributes.position.array)"
FRAMES = 12


@pytest.fixture(scope="module")
def in_worker(cloth_case):
    bundle = cloth_case[0]
    c, app = "window.takigi.app.cloth", "window.takigi.app"
    arm = f"{app}.bundle.performer.scene.getObjectByName('LeftForeArm')"
    steps = [
        {"expr": f"[{c}.inWorker, {c}.solver === null]"},
        {"expr": f"({app}.setTime({T_A}), {c}.whenDrawn({T_A}).then((k) => ({{k, drawn: {DRAWN}, "
                 f"world: {c}.mesh.matrixWorld.elements.slice(), ids: window.takigi.renderIdsAt({T_A})}})))"},
        # the clock moves on, the worker has not caught up: the figure is drawn at the drawn step's time
        {"expr": f"(() => {{ {app}.setTime({T_B}); {app}.render(); {arm}.updateWorldMatrix(true, false); "
                 f"return {{drawn: {c}.drawnStep, pose: {c}.poseTime({T_B}), arm: {arm}.matrixWorld.elements.slice(12, 15)}}; }})()"},
        {"expr": f"{c}.whenDrawn({T_B}).then((k) => ({{k, drawn: {DRAWN}, ids: window.takigi.renderIdsAt({T_B})}}))"},
        # the clock running: the main thread's time in syncCloth and in a whole frame, per frame
        {"expr": f"new Promise((resolve) => {{ const a = {app}, sync = a.syncCloth.bind(a), draw = a.render.bind(a); "
                 f"let cloth = 0, frame = 0, n = 0; a.syncCloth = () => {{ const t0 = performance.now(); sync(); cloth += performance.now() - t0; }}; "
                 f"a.render = () => {{ const t0 = performance.now(); draw(); frame += performance.now() - t0; "
                 f"if (++n === {FRAMES}) {{ window.takigi.playback.paused = true; a.syncCloth = sync; a.render = draw; "
                 f"resolve({{cloth: cloth / n, frame: frame / n, stats: {{...{c}.stats}}, drawn: {c}.drawnStep}}); }} }}; "
                 f"window.takigi.playback.paused = false; }})"},
    ]
    out = _job(bundle, viewer_query(W, H, camera="closeup", fire="off", mode="interactive",
                                    extra={"reflection": 0, "paused": 1}), steps)
    return out, out["results"]


def test_worker_steps_the_interactive_cloth_to_the_reference(in_worker, python_states, cloth_case):
    out, r = in_worker
    assert console_errors(out) == []
    assert r[0] == [True, True]                           # the step runs in the worker, no solver here
    for t, res in ((T_A, r[1]), (T_B, r[3])):
        k, ref = python_states[t]
        assert res["k"] == k
        d = np.abs(np.array(res["drawn"], np.float32).reshape(-1, 3) - ref.astype(np.float32)).max()
        print(f"worker, t = {t}: drawn cloth vs float32 of Python's state at step {k}: max {d:.3g} m")
        assert d == 0.0
    moved = np.abs(np.array(r[3]["drawn"]) - np.array(r[1]["drawn"])).max()
    a, b = _costume(png_array(r[1]["ids"])), _costume(png_array(r[3]["ids"]))
    print(f"worker: the cloth moved {moved * 1000:.1f} mm from t = {T_A} to {T_B}; costume pixels {a.sum()} / "
          f"{b.sum()}, changed {(a != b).sum()}")
    assert moved > 0.01
    assert a.sum() > 300 and (a != b).sum() > 0.05 * a.sum()


def test_worker_cloth_stays_on_the_figure(in_worker, python_states, cloth_case):
    _, r = in_worker
    err, moved = _pin_error(cloth_case, r[1]["k"], r[1]["drawn"], r[1]["world"])
    print(f"worker: pinned vertices max {err * 1000:.4f} mm from their bones (moved {moved:.3f} m)")
    assert moved > 0.01 and err <= 1e-4
    # behind the clock (T_B set, the drawn step still T_A's): the figure is posed at the drawn step
    bundle, clip, pos = cloth_case
    data = read_cloth(bundle)
    kA = python_states[T_A][0]
    clock = data["header"]["clock"]
    tA = clock["t_start_s"] + kA * clock["dt_s"]
    assert r[2]["drawn"] == kA and abs(r[2]["pose"] - tA) < 1e-9
    j = clip.joints.index("LeftForeArm")
    at_a, at_b = _bones_at(clip, data, tA)[0][j] + pos, _bones_at(clip, data, T_B)[0][j] + pos
    arm = np.array(r[2]["arm"])
    print(f"worker behind: forearm {np.linalg.norm(arm - at_a) * 1000:.4f} mm from its pose at the drawn step, "
          f"{np.linalg.norm(arm - at_b) * 1000:.1f} mm from the clock's")
    assert np.linalg.norm(arm - at_a) <= 1e-4 and np.linalg.norm(at_b - at_a) > 1e-3


def test_worker_keeps_the_step_off_the_main_thread(in_worker):
    _, r = in_worker
    res = r[4]
    st = res["stats"]
    print(f"worker, clock running, {FRAMES} frames: main thread's cloth share {res['cloth']:.2f} ms a frame "
          f"(frame {res['frame']:.1f} ms), the worker's step {st['stepMs']:.1f} ms ({st['steps']} steps, "
          f"{st['skipped']} skipped)")
    assert st["worker"] is True and st["steps"] > 0
    assert res["cloth"] < 0.5 * st["stepMs"]
