"""The N-screen layout of an exhibit (docs/exhibit.md, "Layout file"): an eye and the
rectangles of the physical screens, in the scene bundle's world frame (metres, Y up).

    {"eye": [x, y, z],
     "screens": [{"name": "top_left", "bottom_left": [...], "bottom_right": [...],
                  "top_left": [...], "pixels": [w, h]}, ...]}

Each screen is drawn with the off-axis (generalised) perspective projection of its own
rectangle from the eye (Kooima, "Generalized Perspective Projection", 2008; three.js's
CameraUtils.frameCorners implements the same), so a flat wall of screens shows one
continuous image and a bent one (a CAVE) the view through its physical windows.

`check_layout` refuses, naming the screen: a degenerate rectangle (an edge shorter than
1 mm, or the two edges parallel), a non-rectangular one (edges not perpendicular within
0.1 degree, i.e. |cos| > 1.75e-3), pixels whose aspect differs from the rectangle's by more
than 1 % (non-square pixels would stretch the image), an eye on a screen's plane (closer
than 1 mm) or behind it (the screen's front, right x up, faces away from the eye), and two
screens that overlap as seen from the eye (a ray from the eye through the interiors of
both: their images would show the same directions twice). The viewer makes the same checks
(viewer/src/exhibit.ts, `checkLayout`).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from takigi.errors import InputError

MIN_EDGE_M = 1e-3          # an edge shorter than this is degenerate
MAX_COS = 1.75e-3          # |cos| of the corner angle: 90 +- 0.1 degrees
ASPECT_TOL = 0.01          # pixel aspect vs rectangle aspect
MIN_EYE_DIST_M = 1e-3      # eye-to-plane distance below this: on the plane
OVERLAP_FRAC = 1e-6        # overlap area (fraction of the smaller screen) counted as overlap
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")   # a file name: DIR/<name>.png


@dataclass(frozen=True)
class Screen:
    name: str
    bottom_left: np.ndarray
    bottom_right: np.ndarray
    top_left: np.ndarray
    pixels: tuple[int, int]

    @property
    def right(self) -> np.ndarray:
        return self.bottom_right - self.bottom_left

    @property
    def up(self) -> np.ndarray:
        return self.top_left - self.bottom_left

    @property
    def normal(self) -> np.ndarray:
        """Unit normal of the screen's front (right x up: towards the eye)."""
        n = np.cross(self.right, self.up)
        return n / np.linalg.norm(n)

    def to_json(self) -> dict:
        return {"name": self.name, "bottom_left": self.bottom_left.tolist(), "bottom_right": self.bottom_right.tolist(),
                "top_left": self.top_left.tolist(), "pixels": list(self.pixels)}


@dataclass(frozen=True)
class Layout:
    eye: np.ndarray
    screens: tuple[Screen, ...]

    def to_json(self) -> dict:
        return {"format": "takigi.exhibit_layout", "version": 1, "eye": self.eye.tolist(),
                "screens": [s.to_json() for s in self.screens]}

    def screen(self, name: str) -> Screen:
        for s in self.screens:
            if s.name == name:
                return s
        raise KeyError(name)


def _vec3(v, where: str, path) -> np.ndarray:
    if not (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                          for x in v)):
        raise InputError(f"must be [x, y, z] in metres (three numbers), got {json.dumps(v)[:80]}", path=path,
                         entry=where)
    a = np.array(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise InputError(f"must be finite numbers, got {v}", path=path, entry=where)
    return a


def parse_layout(doc, path=None) -> Layout:
    """A Layout from the decoded JSON `doc`, checked (check_layout); InputError names the entry."""
    if not isinstance(doc, dict):
        raise InputError("a layout must be a JSON object with \"eye\" and \"screens\"", path=path)
    eye = _vec3(doc.get("eye"), "eye", path)
    raw = doc.get("screens")
    if not isinstance(raw, list) or not raw:
        raise InputError("must be a non-empty list of screens", path=path, entry="screens")
    screens, seen = [], set()
    for i, s in enumerate(raw):
        where = f"screens[{i}]"
        if not isinstance(s, dict):
            raise InputError("must be an object with name, bottom_left, bottom_right, top_left, pixels", path=path,
                             entry=where)
        name = s.get("name")
        if not (isinstance(name, str) and NAME_RE.match(name)):
            raise InputError(f"name must be 1-64 letters, digits, '_', '.', '-' (it names DIR/<name>.png), "
                             f"got {name!r}", path=path, entry=where)
        where = f"screen {name!r}"
        if name in seen:
            raise InputError("two screens have this name; names must be unique", path=path, entry=where)
        seen.add(name)
        px = s.get("pixels")
        if not (isinstance(px, list) and len(px) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                               and 16 <= x <= 8192 for x in px)):
            raise InputError(f"pixels must be [width, height], integers in 16..8192, got {json.dumps(px)}",
                             path=path, entry=where)
        screens.append(Screen(name, _vec3(s.get("bottom_left"), f"{where}: bottom_left", path),
                              _vec3(s.get("bottom_right"), f"{where}: bottom_right", path),
                              _vec3(s.get("top_left"), f"{where}: top_left", path), (px[0], px[1])))
    layout = Layout(eye, tuple(screens))
    check_layout(layout, path)
    return layout


def load_layout(path) -> Layout:
    """Read and check a layout file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("no such layout file; see docs/exhibit.md for the format and a default 3 x 2 wall",
                         path=p) from None
    except OSError as exc:
        raise InputError(f"cannot read the layout file ({exc.strerror})", path=p) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})", path=p) from None
    return parse_layout(doc, p)


def check_screen(s: Screen, eye: np.ndarray, path=None) -> None:
    """InputError naming screen `s` if it is degenerate, not a rectangle, its pixels are not
    square, or the eye is on its plane or behind it."""
    where = f"screen {s.name!r}"
    w, h = float(np.linalg.norm(s.right)), float(np.linalg.norm(s.up))
    if w < MIN_EDGE_M or h < MIN_EDGE_M:
        raise InputError(f"degenerate rectangle: its width is {w:.4g} m and height {h:.4g} m (each must be "
                         f">= {MIN_EDGE_M * 1000:g} mm); bottom_right and top_left must lie away from bottom_left",
                         path=path, entry=where)
    cos = float(np.dot(s.right, s.up) / (w * h))
    if abs(cos) > 1 - 1e-9:
        raise InputError("degenerate rectangle: bottom_left->bottom_right and bottom_left->top_left are parallel",
                         path=path, entry=where)
    if abs(cos) > MAX_COS:
        ang = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
        raise InputError(f"not a rectangle: the corner at bottom_left is {ang:.2f} degrees (must be 90 within 0.1); "
                         "give the three corners of a rectangle", path=path, entry=where)
    aspect_px, aspect_m = s.pixels[0] / s.pixels[1], w / h
    if abs(aspect_px / aspect_m - 1) > ASPECT_TOL:
        raise InputError(f"pixels {s.pixels[0]}x{s.pixels[1]} (aspect {aspect_px:.4f}) do not match the rectangle "
                         f"{w:.4g} x {h:.4g} m (aspect {aspect_m:.4f}); non-square pixels would stretch the image: "
                         "give the screen's visible area and its resolution", path=path, entry=where)
    d = float(np.dot(eye - s.bottom_left, s.normal))
    if abs(d) < MIN_EYE_DIST_M:
        raise InputError(f"the eye is on the screen's plane ({d * 1000:.3g} mm from it); it must be in front of "
                         "the screen", path=path, entry=where)
    if d < 0:
        raise InputError(f"the eye is behind the screen ({-d:.3g} m): its front (right x up) faces away from the "
                         "eye; swap bottom_left and bottom_right or move the eye", path=path, entry=where)


def _clip(poly: list[np.ndarray], n: np.ndarray, c: float) -> list[np.ndarray]:
    """Sutherland-Hodgman: the part of polygon `poly` (3-D points) with n.x >= c."""
    out = []
    for i, p in enumerate(poly):
        q = poly[(i + 1) % len(poly)]
        dp, dq = float(np.dot(n, p) - c), float(np.dot(n, q) - c)
        if dp >= 0:
            out.append(p)
        if (dp >= 0) != (dq >= 0):
            out.append(p + (q - p) * (dp / (dp - dq)))
    return out


def _clip2(poly: list[np.ndarray], a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """The part of 2-D polygon `poly` left of the directed edge a->b."""
    e = b - a
    side = lambda p: e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0])  # noqa: E731
    out = []
    for i, p in enumerate(poly):
        q = poly[(i + 1) % len(poly)]
        sp, sq = side(p), side(q)
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0):
            out.append(p + (q - p) * (sp / (sp - sq)))
    return out


def _area2(poly) -> float:
    return 0.5 * abs(sum(p[0] * q[1] - q[0] * p[1] for p, q in zip(poly, poly[1:] + poly[:1]))) if len(poly) >= 3 else 0.0


def overlap_area(a: Screen, b: Screen, eye: np.ndarray) -> float:
    """Area (m^2, on a's plane) of the part of `a` that rays from `eye` through `b`'s interior
    also cross: b is cut to the directions that reach a's plane in front of the eye, projected
    centrally onto a's plane and intersected with a's rectangle (both convex)."""
    n = a.normal
    corners = [b.bottom_left, b.bottom_right, b.bottom_right + b.up, b.top_left]
    dist = float(np.dot(eye - a.bottom_left, n))           # > 0 (check_screen)
    front = _clip(corners, -n, float(np.dot(-n, eye)) + 1e-9 * dist)   # directions heading towards a's plane
    if len(front) < 3:
        return 0.0
    ur, uu = a.right / np.linalg.norm(a.right), a.up / np.linalg.norm(a.up)
    proj = []
    for p in front:
        d = p - eye
        s = dist / float(np.dot(d, -n))
        x = eye + d * s - a.bottom_left
        proj.append(np.array([float(np.dot(x, ur)), float(np.dot(x, uu))]))
    if _area2(proj) > 0 and sum(p[0] * q[1] - q[0] * p[1] for p, q in zip(proj, proj[1:] + proj[:1])) < 0:
        proj = proj[::-1]                                   # counter-clockwise for the clip
    w, h = float(np.linalg.norm(a.right)), float(np.linalg.norm(a.up))
    rect = [np.array([0.0, 0.0]), np.array([w, 0.0]), np.array([w, h]), np.array([0.0, h])]
    poly = proj
    for i in range(4):
        poly = _clip2(poly, rect[i], rect[(i + 1) % 4])
        if len(poly) < 3:
            return 0.0
    return _area2(poly)


def check_layout(layout: Layout, path=None) -> None:
    """Every check of the module docstring; the first failure is an InputError naming the screen(s)."""
    for s in layout.screens:
        check_screen(s, layout.eye, path)
    for i, a in enumerate(layout.screens):
        for b in layout.screens[i + 1:]:
            area = max(overlap_area(a, b, layout.eye), overlap_area(b, a, layout.eye))
            small = min(float(np.linalg.norm(np.cross(s.right, s.up))) for s in (a, b))
            if area > OVERLAP_FRAC * small:
                raise InputError(f"overlaps screen {b.name!r} as seen from the eye ({area:.4g} m^2 of screen "
                                 f"{a.name!r} shows directions {b.name!r} shows too); move one so their "
                                 "rectangles only share edges", path=path, entry=f"screen {a.name!r}")


def wall_layout(eye=(0.0, 1.7, 13.0), distance_m: float = 2.0, cols: int = 3, rows: int = 2,
                screen_m=(1.2, 0.675), pixels=(1920, 1080), gap_m: float = 0.0) -> Layout:
    """A flat cols x rows wall of screens facing -z (the default: the Shiro-shoin seat of the
    default bundle looking north at the stage, six 16:9 screens 1.2 x 0.675 m at 2 m), centred
    on the eye's line of sight. Names: r<row>c<col>, row 0 at the top."""
    e = np.array(eye, dtype=np.float64)
    W, H = cols * screen_m[0] + (cols - 1) * gap_m, rows * screen_m[1] + (rows - 1) * gap_m
    z = e[2] - distance_m
    screens = []
    for r in range(rows):
        for c in range(cols):
            x0 = e[0] - W / 2 + c * (screen_m[0] + gap_m)
            y1 = e[1] + H / 2 - r * (screen_m[1] + gap_m)
            y0 = y1 - screen_m[1]
            screens.append(Screen(f"r{r}c{c}", np.array([x0, y0, z]), np.array([x0 + screen_m[0], y0, z]),
                                  np.array([x0, y1, z]), (int(pixels[0]), int(pixels[1]))))
    layout = Layout(e, tuple(screens))
    check_layout(layout)
    return layout
