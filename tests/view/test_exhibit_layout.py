"""The N-screen layout's checks (takigi.view.exhibit_layout; docs/exhibit.md "Layout file"):
each bad layout is an InputError naming the screen, a good one loads, and the exhibit
server's clock maps server time to one performance time for every page."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from takigi.errors import InputError
from takigi.view.exhibit import ExhibitClock, Reports, exhibit_routes
from takigi.view.exhibit_layout import load_layout, overlap_area, parse_layout, wall_layout


def _doc(**changes):
    doc = wall_layout(pixels=(96, 54)).to_json()
    for k, v in changes.items():
        name, field = k.split("__")
        scr = next(s for s in doc["screens"] if s["name"] == name)
        scr[field] = v
    return doc


def test_default_wall_is_valid_and_tiles_the_wall():
    lay = parse_layout(wall_layout().to_json())
    assert [s.name for s in lay.screens] == ["r0c0", "r0c1", "r0c2", "r1c0", "r1c1", "r1c2"]
    # neighbours share an edge exactly: r0c0's right edge is r0c1's left edge
    a, b = lay.screen("r0c0"), lay.screen("r0c1")
    assert np.allclose(a.bottom_right, b.bottom_left)
    assert overlap_area(a, b, lay.eye) == pytest.approx(0.0, abs=1e-12)


def test_malformed_corner_names_the_screen():
    doc = _doc(r0c1__bottom_right=[1, 2])
    with pytest.raises(InputError, match=r"screen 'r0c1': bottom_right: must be \[x, y, z\]"):
        parse_layout(doc)


def test_degenerate_screen():
    doc = _doc()
    s = doc["screens"][2]
    s["bottom_right"] = list(s["bottom_left"])
    with pytest.raises(InputError, match=r"screen 'r0c2': degenerate rectangle"):
        parse_layout(doc)
    doc = _doc()
    s = doc["screens"][2]
    bl = np.array(s["bottom_left"])
    s["top_left"] = (bl + 0.5 * (np.array(s["bottom_right"]) - bl)).tolist()   # collinear corners
    with pytest.raises(InputError, match=r"screen 'r0c2': degenerate rectangle: .* parallel"):
        parse_layout(doc)


def test_non_rectangular_screen():
    doc = _doc()
    s = doc["screens"][4]
    s["top_left"][0] += 0.05          # a parallelogram: the corner is ~85.8 degrees
    with pytest.raises(InputError, match=r"screen 'r1c1': not a rectangle: the corner at bottom_left is 85\.\d+ degrees"):
        parse_layout(doc)


def test_non_square_pixels():
    doc = _doc(r1c2__pixels=[96, 72])
    with pytest.raises(InputError, match=r"screen 'r1c2': pixels 96x72 .* do not match the rectangle"):
        parse_layout(doc)


def test_eye_on_and_behind_a_plane():
    doc = _doc()
    doc["eye"] = [0.0, 1.7, doc["screens"][0]["bottom_left"][2]]     # on the wall's plane
    with pytest.raises(InputError, match=r"screen 'r0c0': the eye is on the screen's plane"):
        parse_layout(doc)
    doc = _doc()
    s = doc["screens"][3]
    s["bottom_left"], s["bottom_right"] = s["bottom_right"], s["bottom_left"]   # faces away
    s["top_left"][0] = s["bottom_left"][0]
    with pytest.raises(InputError, match=r"screen 'r1c0': the eye is behind the screen"):
        parse_layout(doc)


def test_overlapping_screens():
    doc = _doc()
    s = doc["screens"][1]
    for k in ("bottom_left", "bottom_right", "top_left"):
        s[k][0] -= 0.3                # r0c1 slides 0.3 m over r0c0
    with pytest.raises(InputError, match=r"screen 'r0c0': overlaps screen 'r0c1' as seen from the eye"):
        parse_layout(doc)


def test_overlap_seen_from_the_eye_not_only_in_a_plane():
    """A small screen hung nearer the eye in front of a wall screen hides part of it: an
    overlap although the two rectangles do not intersect in space."""
    doc = _doc()
    eye = np.array(doc["eye"])
    a = doc["screens"][4]             # r1c1, straight ahead and below the eye line
    centre = (np.array(a["bottom_left"]) + np.array(a["bottom_right"]) + np.array(a["top_left"])) / 3
    mid = eye + 0.5 * (centre - eye)  # halfway along the line of sight
    doc["screens"].append({"name": "near", "bottom_left": (mid + [-0.08, -0.045, 0]).tolist(),
                           "bottom_right": (mid + [0.08, -0.045, 0]).tolist(),
                           "top_left": (mid + [-0.08, 0.045, 0]).tolist(), "pixels": [96, 54]})
    with pytest.raises(InputError, match=r"screen 'r1c1': overlaps screen 'near'"):
        parse_layout(doc)
    # moved sideways out of r1c1's directions (and of every other screen's) it is accepted
    doc["screens"][-1] = {"name": "near", "bottom_left": [4.0, 1.0, 11.84], "bottom_right": [4.0, 1.0, 12.0],
                          "top_left": [4.0, 1.09, 11.84], "pixels": [96, 54]}
    parse_layout(doc)


def test_names_and_pixels_checked(tmp_path):
    doc = _doc()
    doc["screens"][1]["name"] = "r0c0"
    with pytest.raises(InputError, match=r"screen 'r0c0': two screens have this name"):
        parse_layout(doc)
    doc = _doc()
    doc["screens"][0]["name"] = "../x"
    with pytest.raises(InputError, match=r"screens\[0\]: name must be"):
        parse_layout(doc)
    p = tmp_path / "l.json"
    p.write_text("{nope")
    with pytest.raises(InputError, match=r"l.json: not valid JSON"):
        load_layout(p)
    with pytest.raises(InputError, match=r"no such layout file"):
        load_layout(tmp_path / "missing.json")


def test_a_cave_corner_is_valid():
    """Two screens meeting at a right angle in front of the eye (a CAVE corner) share an edge
    and do not overlap."""
    doc = {"eye": [0, 1.6, 0], "screens": [
        {"name": "front", "bottom_left": [-1, 1, -1], "bottom_right": [1, 1, -1], "top_left": [-1, 2.125, -1],
         "pixels": [1920, 1080]},
        {"name": "right", "bottom_left": [1, 1, -1], "bottom_right": [1, 1, 1], "top_left": [1, 2.125, -1],
         "pixels": [1920, 1080]}]}
    parse_layout(doc)


def test_clock_and_routes():
    lay = wall_layout(pixels=(96, 54))
    clock, reports = ExhibitClock(t0=5.0, speed=2.0), Reports()
    routes = exhibit_routes(lay, clock, reports)
    code, ctype, body = routes["/exhibit/clock"]({})
    st = json.loads(body)
    assert code == 200 and ctype == "application/json"
    assert clock.time_at(st["epoch_ms"] + 1500) == pytest.approx(5.0 + 2.0 * 1.5)
    assert json.loads(routes["/exhibit/layout.json"]({})[2])["screens"][0]["name"] == "r0c0"
    routes["/exhibit/report"]({"screen": "r0c0", "t": "1.25", "hips": "1,2,3", "flicker": "7"})
    last = json.loads(routes["/exhibit/reports"]({})[2])
    assert last["r0c0"]["t"] == 1.25 and last["r0c0"]["hips"] == [1.0, 2.0, 3.0]
    with pytest.raises(InputError, match="--speed"):
        ExhibitClock(speed=math.inf)


def test_the_documented_default_layout_is_the_wall_layout():
    from pathlib import Path
    doc = Path(__file__).resolve().parents[2] / "docs" / "exhibit_wall_3x2.json"
    lay, ref = load_layout(doc), wall_layout()
    assert [s.name for s in lay.screens] == [s.name for s in ref.screens]
    for a, b in zip(lay.screens, ref.screens):
        assert np.allclose(a.bottom_left, b.bottom_left) and a.pixels == b.pixels
