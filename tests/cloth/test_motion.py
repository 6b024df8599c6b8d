"""The default costume over the scripted arm swing and walk (issue 20's stand-in for the
kata; bench/bench_cloth_long.py runs 10 minutes of it): what holds on every step."""

from __future__ import annotations

import numpy as np
import pytest

from takigi.cloth import drive, measure
from takigi.cloth import garment as gm
from takigi.cloth.session import Run, default_setup


@pytest.fixture(scope="module")
def swing_walk():
    """Measurements every 5th step over 1 s of settling, 1 s of lead-in and 2 s of motion."""
    setup = default_setup()
    run = Run(setup, drive.swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
    g = setup.garment
    rec = {"strain_max": [], "strain_p99": [], "depth": [], "pins": [], "finite": True, "moved": 0.0}
    start = run.solver.x.copy()
    while run.time < 2.0 - 1e-9:
        run.step()
        if run.k % 5:
            continue
        x = run.solver.x
        pins, caps = run.tracks(run.k)
        rec["finite"] &= bool(np.all(np.isfinite(x)))
        s = measure.thread_strain(x, g)
        rec["strain_max"].append(s.max())
        rec["strain_p99"].append(np.percentile(s, 99))
        rec["depth"].append(measure.capsule_depth(x, g.group, caps, setup.masks).max())
        rec["pins"].append(measure.pin_error(x, run.solver.pin_idx, pins))
        rec["moved"] = max(rec["moved"], float(np.linalg.norm(x - start, axis=1).max()))
    return rec


def test_no_vertex_inside_a_capsule_by_more_than_2_mm(swing_walk):
    assert swing_walk["finite"]
    assert swing_walk["moved"] > 0.2                     # the sleeves swing: a real motion
    assert max(swing_walk["depth"]) <= 0.002


def test_pinned_vertices_stay_within_0_1_mm_of_their_bones(swing_walk):
    assert max(swing_walk["pins"]) <= 1e-4


def test_threads_stretch_little_almost_everywhere(swing_walk):
    # 99 % of the warp and weft edges within 6 % of their fabric length on every measured step
    # (measured: 3.0 % at most with the bending at 0.1 m/N, 2.3-2.6 % at 5 m/N; the 3 % target for
    # every edge is the xfail below)
    p99 = max(swing_walk["strain_p99"])
    print(f"thread stretch: p99 {100 * p99:.2f} %, max {100 * max(swing_walk['strain_max']):.2f} %")
    assert p99 <= 0.06


@pytest.fixture(scope="module")
def kata_first_second():
    """The default kata's first second after the lead-in, every frame (30 a second): the
    99th percentile and the worst of the warp and weft edges' strain on each."""
    from takigi.motion.performance import performance
    setup = default_setup()
    run = Run(setup, performance(None), settle_s=2.0, lead_in_s=1.0)
    p99, worst = [], []
    while run.time < 1.0 - 1e-9:
        run.step()
        if run.time >= -1e-9 and run.k % 2 == 0:
            s = measure.thread_strain(run.solver.x, setup.garment)
            p99.append(np.percentile(s, 99))
            worst.append(s.max())
    return {"p99": p99, "max": worst}


def test_threads_within_3_percent_at_the_99th_percentile_over_the_default_kata(kata_first_second):
    """Issue 20's stretch target, as docs/cloth.md states it: on every frame (30 a second)
    of the default kata, 99 % of the warp and weft edges within 3 % of their fabric length.
    The first second after the lead-in was the worst of the kata's first 20 s (measured on
    2,440 vertices: 1.62 % in the first second, 1.6 % at most over the first 3 s;
    bench/results/cloth.txt)."""
    worst = kata_first_second["p99"]
    assert len(worst) == 31                 # 0, 1/30, ..., 1 s
    print(f"default kata, first second: thread stretch p99 {100 * max(worst):.2f} % at most")
    assert max(worst) <= 0.03


@pytest.mark.xfail(strict=True, reason="not met: every single edge within 3 % over the default kata (measured: the "
                                       "worst edge 4.60 % over its first 20 s with the bending at 0.1 m/N, 5.28 % at "
                                       "5 m/N, beside the sleeves' shoulder pins; docs/cloth.md, 'Seams first'; over-"
                                       "relaxing the threads, stable only to omega ~1.1, does not reach it: "
                                       "'Over-relaxing the threads'; nor do the threads solved as lines, 4.14 %: "
                                       "'The threads as lines')")
def test_every_thread_within_3_percent_over_the_default_kata(kata_first_second):
    print(f"default kata, first second: worst thread edge {100 * max(kata_first_second['max']):.2f} %")
    assert max(kata_first_second["max"]) <= 0.03


def test_the_swing_and_walk_keeps_the_chest_and_waist_pins_within_3_percent_of_their_fabric():
    """Whether the paper's pins themselves bound the stretch of the scripted swing and walk: a
    chest pin (Spine1, row 19 of a body panel's centre-front column) and a waist pin (Hips,
    row 13 of the same column) are 6 warp edges (20.6 cm of fabric) apart, and the walk bends
    Spine1 against Hips. If their targets drew more than 3 % farther apart than that fabric,
    the warp edges between them would average more than 3 % whatever the solver does. With the
    drape relaxed at the bending of 5 m/N they did (3.2 % at t = 0.5 s, where the swing's worst
    edge, 19.5 %, was); relaxed at 0.1 m/N (the default) the pinned drape is different and the
    targets stay within 1.3 % of their fabric, so the pins leave room for the 3 % target and
    the swing's worst edge is the solver's (docs/cloth.md, 'Seams first')."""
    setup = default_setup()
    g = setup.garment
    pins = {p.name: p for p in g.pins}
    order = np.concatenate([p.vertices for p in g.pins])
    run = Run(setup, drive.swing_walk_clip(), loop=True, settle_s=1.0, lead_in_s=1.0)
    worst, pairs = -1.0, 0
    per_panel = gm.BODY_GRID[0] * gm.BODY_GRID[1]       # the body panels are the first two grids
    for a in pins["chest"].vertices:
        for b in pins["waist"].vertices:
            du, dv = np.abs(g.fabric_uv_m[a] - g.fabric_uv_m[b])
            if du > 1e-9 or dv > 0.3 or a // per_panel != b // per_panel:
                continue                              # one warp thread (a column) of one body panel
            pairs += 1
            ia, ib = int(np.flatnonzero(order == a)[0]), int(np.flatnonzero(order == b)[0])
            for k in range(0, int(round(4.0 / run.dt)) + 1, 5):
                t = run.tracks(k)[0]
                worst = max(worst, np.linalg.norm(t[ia] - t[ib]) / dv - 1.0)
    print(f"chest to waist pins on one warp thread ({pairs} pairs): {100 * worst:.2f} % beyond the fabric at most")
    assert pairs >= 2
    assert worst <= 0.03


@pytest.mark.xfail(strict=True, reason="not met: every single edge within 3 % over the scripted swing and walk "
                                       "(measured: the worst edge 11.7 % over its first 2 s, 19.7 % with the bending "
                                       "at 5 m/N; docs/cloth.md, 'Seams first')")
def test_every_thread_within_3_percent(swing_walk):
    assert max(swing_walk["strain_max"]) <= 0.03


def test_a_garment_at_rest_stays_at_rest():
    """Issue 20: standing still in kamae after the settling (2 s hanging, then 2 s more), every
    vertex slower than 1 mm/s, both as the solver's velocity (the last substep's) and as
    the displacement over the last step (measured: 0.01 and 0.01 mm/s with the drag on the
    velocity only; 0.80 and 0.80 mm/s with the drag on gravity's impulse too, whose rest shape moved
    with every change of drag, docs/cloth.md, 'The drag and gravity's impulse'; 0.72 at
    5 m/N; before the relaxation hung the drape in equilibrium, 130 mm/s: the sleeves were
    still falling onto the arms, 'At rest')."""
    run = Run(default_setup(), drive.swing_walk_clip(stride=0.0, travel_m=0.0), settle_s=2.0, lead_in_s=0.0)
    run.advance_to(2.0 - run.dt)
    before = run.solver.x.copy()
    run.step()
    assert abs(run.time - 2.0) < 1e-9
    v = np.linalg.norm(run.solver.v, axis=1).max()
    moved = np.linalg.norm(run.solver.x - before, axis=1).max() / run.dt
    print(f"at rest 2 s after settling: fastest vertex {1000 * v:.2f} mm/s (velocity), {1000 * moved:.2f} mm/s (step)")
    assert v < 1e-3
    assert moved < 1e-3
