"""The simulation mesh: the thread grid from the fabric layout, its constraints and pins,
and the errors for garments the solver cannot take."""

from __future__ import annotations

import numpy as np
import pytest

from takigi.cloth import garment as gm
from takigi.cloth.solver import Settings, Solver
from takigi.errors import InputError
from takigi.scene import performer as pf



@pytest.fixture(scope="module")
def maiginu():
    return gm.default_garment()


def test_default_garment_is_fine_and_on_the_fabric_layout(maiginu):
    g = maiginu
    assert g.n_vertices >= 2000                      # thousands, not hundreds
    # every vertex inside its panel's rectangle of the layout
    lo = g.fabric_uv_m.min(axis=0)
    hi = g.fabric_uv_m.max(axis=0)
    assert lo.min() >= 0.0 and hi[0] <= pf.LAYOUT_M[0] and hi[1] <= pf.LAYOUT_M[1]
    for name in ("body_left", "body_right", "sleeve_left", "sleeve_right"):
        u0, v0, w, h, _ = pf.PANELS[name]
        inside = ((g.fabric_uv_m[:, 0] >= u0 - 1e-9) & (g.fabric_uv_m[:, 0] <= u0 + w + 1e-9)
                  & (g.fabric_uv_m[:, 1] >= v0 - 1e-9) & (g.fabric_uv_m[:, 1] <= v0 + h + 1e-9))
        assert inside.sum() >= 500
    c = g.constraints
    # warp edges run along v only, weft edges along u only, at the grid's spacing
    for kind, axis in (("warp", 1), ("weft", 0)):
        sel = c.kind == c.KINDS.index(kind)
        d = g.fabric_uv_m[c.pairs[sel, 1]] - g.fabric_uv_m[c.pairs[sel, 0]]
        assert np.all(np.abs(d[:, 1 - axis]) < 1e-9) and np.all(d[:, axis] > 0.015)
        assert np.allclose(c.rest[sel], d[:, axis])
    # two shear diagonals per grid cell: as many as triangles
    assert c.count("shear") == len(g.faces)
    assert {p.name for p in g.pins} >= {"collar", "chest", "waist"}
    assert {p.bone for p in g.pins} >= {"Spine2", "Spine1", "Hips"}
    # each vertex hangs from a bone: body panels from the torso, sleeves from their arm
    names = np.array(g.bone_names)[g.region]
    assert set(names[g.group == gm.SLEEVE_LEFT]) <= {"Spine2", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand"}
    assert "LeftForeArm" in set(names[g.group == gm.SLEEVE_LEFT])
    # tethers: every free vertex reaches a pin through the fabric, no shorter than the straight line
    t = g.tethers
    assert len(t.vertex) == g.n_vertices - g.pinned.sum()
    assert np.all(t.length >= np.linalg.norm(g.fabric_uv_m[t.vertex] - g.fabric_uv_m[t.anchor], axis=1) - 1e-9)


def test_pin_on_an_unknown_bone_is_an_input_error(small_patch):
    with pytest.raises(InputError, match="pin 'hem'.*bone 'Tail'.*Hips"):
        small_patch.add_pin("hem", "Tail", [0, 1])


def test_uvs_not_along_the_threads_are_an_input_error(make_patch):
    g = make_patch(pinned_top=False)
    a = np.radians(30.0)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    g.fabric_uv_m = g.fabric_uv_m @ rot.T            # the grid on the bias: no edge along a thread
    with pytest.raises(InputError, match="fabric_uv_m.*along the threads"):
        gm.build_constraints(g)


@pytest.mark.parametrize("settings, match", [
    (Settings(dt=0.1), "time step 0.1 s is out of range"),
    (Settings(dt=0.0), "time step 0.0 s is out of range"),
    (Settings(dt=float("nan")), "time step nan s is out of range"),
    (Settings(substeps=0), "substeps 0"),
    (Settings(compliance={"warp": -1.0, "weft": 0, "shear": 0, "bend": 0, "seam": 0}), "compliance of 'warp'"),
])
def test_bad_settings_are_input_errors(small_patch, settings, match):
    with pytest.raises(InputError, match=match):
        Solver(small_patch, np.zeros(0, np.int32), settings)
