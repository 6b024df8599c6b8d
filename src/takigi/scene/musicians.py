"""The hayashi, the chorus (jiutai) and the koken as seated figures on the stage (issue 27, item 1).

Where they sit (scene frame of takigi.scene.stage: +Z towards the audience, +X east = the
audience's right, the jiutai-za on the east side):

- **the hayashi** in a row across the ato-za, facing the audience; seen from the audience,
  from the left: taiko, otsuzumi, kotsuzumi, nohkan, the nohkan nearest the fue pillar (rear
  right, named after it). "The leftmost performer plays a small taiko, set on a stand before
  him, with two drumsticks. To his right is the otsuzumi hip drum, followed by the kotsuzumi
  shoulder drum, and the Noh flute" (R. Cavaye, P. Griffith, A. Senda, *A Guide to the Japanese
  Stage*, Kodansha 2004, p. 173). The two tsuzumi players sit on stools (shogi), the flute and
  the taiko players on the floor (Nogami Toyoichiro, *Japanese Noh Plays: How to See Them*,
  "Production": "The shoulder-drum player and the knee-drum player sit on stools and the flute
  player and the flat-drum player sit on the floor");
- **the instruments** as JPARC ("Musicians", jparc.online/nohgaku_top/performance-nohgaku/
  performers/musicians/) describes them: the kotsuzumi held near the right shoulder with the
  left hand and struck with the right; the otsuzumi resting on the left thigh, struck from the
  side with the right hand; the taiko suspended in a frame before the player, two sticks; the
  nohkan held out to the player's right;
- **the jiutai**, eight in two rows of four at the jiutai-za, kneeling (seiza), facing the
  stage (west), each with the closed fan on the floor before the knees (Nogami, ibid.: six or
  eight, in two rows, the chorus leader in the middle of the back row);
- **the koken**, two, kneeling at the rear left of the ato-za (the koken-za, left of and
  behind the taiko), facing the audience.

The figures (`figure_parts`): seated or kneeling bodies built from takigi.scene.mesh
primitives: a head with short hair, the torso in the kataginu of a kamishimo with its stiff
shoulder wings and a white collar, black montsuki sleeves, hands, and the hakama over the
folded legs, a lap in seiza or thighs and trouser legs to the
floor on a stool; formal dark colours. Each figure is an articulated skeleton of joint nodes
(Root, Spine, Chest, Head, Left/Right Arm, ForeArm, Hand, named `<figure>_<joint>`; the arms
hang from the Spine) whose parts
are rigid meshes on their joints (no skin: the parts overlap at the joints, so nothing opens
when a joint turns); its instrument and props are rigid on a joint. A figure's parts are merged per rigid body
(the joints that move: Root with the props, Spine with the arms that do not strike, Chest with
the head, each striking arm's three segments; in the chorus the head and the fan on their own),
with their colours as COLOR_0, one material: 69 draws for the fourteen figures.
Rest rotations are identity: a joint's axes are the figure's (facing +Z, its left +X).

The motion (takigi.scene.musician_motion) is one glTF animation `musicians`, LINEAR keys at
30 fps plus each stroke time and each chorus phrase's start and end, over the score's length:
breathing in every chest, the drummers' striking arms (lifted before each stroke of their
instrument and landing on its time), the nohkan player's sway on its phrases, and the chorus
with its chant (the score's `jiutai` phrases, `chant_phrases`):

- **the fan** (its own node `<figure>_Fan` on the Root): lying closed before the knees at rest,
  taken up just before the chant and held upright, one end on the floor to the left of the right
  knee, its top in the right hand, laid down again when the phrase ends. JPARC, "Fans"
  (jparc.online/nohgaku_top/performance-nohgaku/costumes/fans/): "Just before chanting, they
  carefully pick up their fans [...] hold them vertically in their right hands, to the left of
  their right knees. At the end of a chant section, they place the fans back on the floor";
  M. Stopes, *Plays of Old Japan: The No* (1913), "The Chorus": "raised upright, with one end
  touching the ground, and [...] laid down again directly the words are finished";
- **the right hand** takes it up (`hand_reach`, `bow_to_reach`, `two_bone_ik`): it leaves the
  lap REACH_S before the fan moves and goes to the fan, the upper body bowing from the hips
  just as far as the arm needs (at most BOW_RAD; about 45 degrees for the fan lying before the
  knees: a kneeling figure's shoulder is 0.72 m above the boards, its arm and hand 0.60 m
  long), holds it while it turns up and stands (the grip sliding from near its pivot end to
  near its top), the bow easing off as it rises, and the same way back when it is laid down,
  returning to the lap REACH_S after, on an arc clear of the knees (REACH_ARC_M); the arm is
  a two-bone chain solved by the law of cosines, its elbow kept on the side it bends to at
  rest; the chorus's right sleeve hangs half as deep as the others, to clear the boards;
- **the chant posture** `chant_posture(t)` in [0, 1], 0 outside every phrase: the upper body
  (Spine) leans CHANT_LEAN_RAD towards the stage from the hips and the head (Head, its own body
  in the chorus) lifts CHANT_HEAD_RAD against it, reached within CHANT_RAMP_S of the phrase's
  start and left within CHANT_RAMP_S of its end (smoothstep; at most 0.3 of a short phrase),
  so the figure is at rest again exactly when the phrase ends. The angles are authored: the
  sources describe the fan and the breath, and the fan held "to straighten their posture"
  (JPARC, ibid.), not a measured lean;
- **the breath** (`chant_breath`): the resting sine, but before each phrase's start a deeper
  breath in (CHANT_BREATH_DEPTH x the resting amplitude, over CHANT_INHALE_S) and through the
  phrase one slow breath out; the chorus leader signals "changes in rhythm and intensity
  through his chant and breath" (JPARC, "Jiutai", jparc.online/nohgaku_top/performance-nohgaku/
  performers/jiutai/), and a sung phrase is one exhalation.

Approximations: the fue is held up throughout (not lowered between phrases); a figure's hands
hold their instrument without fingers; the kakegoe are not given to a drummer's head; the
chorus takes up its fan with the right hand only ("with both hands" is not modelled) and the
hand has no fingers: its palm lies on the fan; at the bottom of the reach the right sleeve
grazes the hakama over the knee (docs/music.md); all
eight chant in unison with the same posture curve (their breaths keep their own rates between
phrases).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from takigi.errors import InputError
from takigi.scene import musician_motion as mm
from takigi.scene.gltf import GltfBuilder
from takigi.scene.mesh import Mesh, box, ellipsoid, merge, orient_outward, surface, tube

ANIMATION_NAME = "musicians"
GLTF_PATH = "geometry/musicians.glb"
HIP_SEIZA_M = 0.25       # hip joint above the floor kneeling in seiza (sitting on the heels) [A]
HIP_STOOL_M = 0.44       # on a shogi stool, seat 0.36 m [A]
STOOL_TOP_M = 0.36
JOINTS = ["Root", "Spine", "Chest", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm",
          "RightHand"]
# the arms hang from the Spine, not the Chest: the breath moves the chest and head and leaves
# the hands where they play (a stick lands on the drum head at the same height every stroke)
PARENT = {"Root": None, "Spine": "Root", "Chest": "Spine", "Head": "Chest", "LeftArm": "Spine",
          "LeftForeArm": "LeftArm", "LeftHand": "LeftForeArm", "RightArm": "Spine", "RightForeArm": "RightArm",
          "RightHand": "RightForeArm"}
# a kneeling figure's depth along its facing, hakama back to fan: what the jiutai-za's two rows need
SEIZA_BACK_M, SEIZA_FRONT_M = 0.17, 0.42

# relative to the hip point H = (0, hip, 0) of the figure frame (metres; left = +X, front = +Z)
CHEST_M = (0.0, 0.20, 0.0)
HEAD_M = (0.0, 0.58, 0.01)
SHOULDER_M = (0.20, 0.47, 0.0)
# (elbow, wrist) per arm and holding pose, relative to H [A: from photographs of the hayashi]
ARMS = {
    "rest": {"Left": ((0.25, 0.22, 0.10), (0.15, 0.07, 0.27)), "Right": ((-0.25, 0.22, 0.10), (-0.15, 0.07, 0.27))},
    "nohkan": {"Left": ((0.10, 0.36, 0.25), (-0.03, 0.60, 0.18)), "Right": ((-0.38, 0.33, 0.12), (-0.28, 0.60, 0.14))},
    "kotsuzumi": {"Left": ((0.08, 0.30, 0.22), (-0.13, 0.47, 0.12)),
                  "Right": ((-0.37, 0.34, 0.13), (-0.33, 0.54, 0.27))},
    "otsuzumi": {"Left": ((0.31, 0.25, 0.10), (0.25, 0.20, 0.33)), "Right": ((-0.24, 0.24, 0.20), (0.00, 0.15, 0.22))},
    "taiko": {"Left": ((0.25, 0.28, 0.16), (0.12, 0.30, 0.36)), "Right": ((-0.25, 0.28, 0.16), (-0.12, 0.30, 0.36))},
}
TAIKO_HEAD_TOP_M = 0.15              # the taiko's upper head above H (0.40 m above the floor in seiza)
TAIKO_CENTER_Z_M = 0.42
TAIKO_RADIUS_M = 0.18
STICK_RADIUS_M = 0.011
# the striking arms: joint -> (axis in the figure frame, gain on the lift a(t)); peak lift (rad)
STRIKE = {
    "taiko": ({"Arm": ((1.0, 0.0, 0.0), -1.0), "ForeArm": ((1.0, 0.0, 0.0), -0.8)}, 0.8, ("Right", "Left")),
    "kotsuzumi": ({"Arm": ((0.0, 1.0, 0.0), -0.9), "ForeArm": ((0.0, 1.0, 0.0), -0.6)}, 0.7, ("Right",)),
    "otsuzumi": ({"Arm": ((0.0, 1.0, 0.0), -1.1), "ForeArm": ((0.0, 1.0, 0.0), -0.9)}, 0.9, ("Right",)),
}
BREATH_LIFT_M, BREATH_TILT_RAD = 0.003, 0.012
# the chorus's chant (module docstring): lean of the upper body towards the stage, head lift
# against it (a negative rotation about the figure's +X lifts the face), ramps at a phrase's edges
CHANT_LEAN_RAD, CHANT_HEAD_RAD, CHANT_RAMP_S = 0.06, -0.08, 0.6
CHANT_INHALE_S, CHANT_BREATH_DEPTH = 0.9, 2.0
# the fan: its right end (the pivot, figure frame) lying before the knees and standing upright
# on the floor left of the right knee, its top in the right hand (ARMS["rest"]); taken up over
# [t0 - FAN_LEAD_S, t0 - FAN_LEAD_S + FAN_MOVE_S], laid down over [t1, t1 + FAN_MOVE_S]
FAN_SIZE_M = (0.30, 0.018, 0.032)            # closed: length (along +X lying), thickness, width
FAN_FLOOR_PIVOT_M = (-0.15, 0.009, 0.39)
FAN_UPRIGHT_PIVOT_M = (-0.134, 0.004, 0.40)
FAN_UPRIGHT_AXIS = (0.0, 0.274, -0.10)       # its length, leaning back to the hand
FAN_LEAD_S, FAN_MOVE_S = 0.8, 0.5
FAN_HOP_M = 0.015         # lifted clear of the boards on the way: the end's corners swing through 9 mm
# the way up: first turned about the figure's Z to stand straight in front of the knees, then
# tilted back into the hand (a straight slerp would sweep the fan's far end through the lap)
FAN_STAND_AT = 0.6
# the right hand takes the fan up and lays it down (hand_reach): it reaches down over REACH_S
# before the fan moves, the upper body bowing up to BOW_RAD from the hips (a kneeling figure's
# shoulder is 0.72 m above the boards, its arm and hand 0.60 m long: the fan before the knees
# is in reach at 45 degrees of bow), holds the fan at a point sliding from FAN_GRIP_M[0] along
# it from its pivot end (lying) to FAN_GRIP_M[1] (upright: at its top, in reach unbowed), the
# palm HAND_RADIUS_M off it, and comes back to the lap over REACH_S after the fan is down
REACH_S = 0.5
BOW_RAD = 0.80
FAN_GRIP_M = (0.06, 0.28)
HAND_AHEAD_M, HAND_RADIUS_M = 0.04, 0.028     # the hand's centre beyond the wrist; its half-height
REACH_ARC_M = (0.0, 0.05, 0.04)

# linear RGB of each part (formal dark dress), written as COLOR_0: one draw per rigid body,
# not one per colour (glTF 2.0 section 3.7.2.1: COLOR_0 x baseColorFactor)
COLOURS = {
    "kamishimo": (0.036, 0.033, 0.031),   # hakama and kataginu: dark grey-brown
    "montsuki": (0.016, 0.015, 0.015),    # the black montsuki sleeves
    "collar": (0.72, 0.71, 0.67),
    "skin": (0.60, 0.45, 0.36),
    "hair": (0.012, 0.010, 0.010),
    "tabi": (0.80, 0.80, 0.78),
    "lacquer": (0.025, 0.012, 0.008),
    "drum_head": (0.72, 0.64, 0.50),
    "cords": (0.62, 0.14, 0.05),
    "wood": (0.12, 0.07, 0.04),
    "stick": (0.45, 0.34, 0.20),
    "fan": (0.55, 0.42, 0.18),
}
# one material for all the figures: one shader program, and with COLOR_0 one draw per rigid
# body (their frame cost: docs/music.md, "The musicians on stage")
MATERIAL = dict(roughness=0.7)


@dataclass(frozen=True)
class Seat:
    """One figure's place: `position_m` on the floor under its hips (scene frame), facing
    `facing_deg` about +Y from +Z (0: the audience; -90: west, towards the main stage)."""
    name: str
    role: str                 # hayashi | jiutai | koken
    instrument: str | None    # nohkan | kotsuzumi | otsuzumi | taiko | None (the fan of the jiutai)
    pose: str                 # seiza | stool
    area: str                 # atoza | jiutai_za
    position_m: tuple[float, float, float]
    facing_deg: float


def areas(params) -> dict[str, tuple[float, float, float, float]]:
    """The floor rectangles (x0, x1, z0, z1) of the ato-za and the jiutai-za, as
    takigi.scene.stage.build_stage lays them."""
    h, m = params.half, params.floor_margin_m
    return {"atoza": (-h - m, h + m, -h - params.atoza_depth_m, -h),
            "jiutai_za": (h + m, h + m + params.jiutai_width_m, -h, params.front_edge_z)}


def seat_layout(params) -> list[Seat]:
    """The fourteen seats (module docstring) on the stage of `params` (a StageParams)."""
    h, fy = params.half, params.floor_height_m
    ax0, ax1, az0, az1 = areas(params)["atoza"]
    jx0, jx1, jz0, jz1 = areas(params)["jiutai_za"]
    depth = az1 - az0
    if jx1 - jx0 < 2 * (SEIZA_BACK_M + SEIZA_FRONT_M) + 0.02:
        raise InputError(f"the jiutai-za is {jx1 - jx0:.2f} m wide; two rows of the chorus need "
                         f"{2 * (SEIZA_BACK_M + SEIZA_FRONT_M) + 0.02:.2f} m", entry="stage.jiutai_width_m")
    row_z = az1 - 0.31 * depth
    seats = [Seat("fue", "hayashi", "nohkan", "seiza", "atoza", (0.75 * h, fy, row_z), 0.0),
             Seat("kotsuzumi", "hayashi", "kotsuzumi", "stool", "atoza", (0.38 * h, fy, row_z), 0.0),
             Seat("otsuzumi", "hayashi", "otsuzumi", "stool", "atoza", (0.0, fy, row_z), 0.0),
             Seat("taiko", "hayashi", "taiko", "seiza", "atoza", (-0.38 * h, fy, row_z), 0.0)]
    kz = az1 - 0.72 * depth
    seats += [Seat("koken_1", "koken", None, "seiza", "atoza", (-0.64 * h, fy, kz), 0.0),
              Seat("koken_2", "koken", None, "seiza", "atoza", (-0.88 * h, fy, kz), 0.0)]
    # two rows facing west: the front row's fans just inside the jiutai-za's stage edge, the
    # back row's hakama just inside its outer edge
    x_front = jx0 + 0.01 + SEIZA_FRONT_M
    x_back = jx1 - 0.01 - SEIZA_BACK_M
    zc = 0.5 * (jz0 + jz1)
    step = min(0.85, (jz1 - jz0) / 4.4)
    for row, x in enumerate((x_front, x_back)):
        for k in range(4):
            seats.append(Seat(f"jiutai_{4 * row + k + 1}", "jiutai", None, "seiza", "jiutai_za",
                              (x, fy, zc + (k - 1.5) * step), -90.0))
    return seats


# ---------------------------------------------------------------------- primitives

def _floor_clamp(m: Mesh) -> Mesh:
    """Vertices below the floor (y < 0) onto it: a flat base that rests on the boards."""
    m.positions[:, 1] = np.maximum(m.positions[:, 1], 0.0)
    m.normals = m.tangents = None
    return m


def _cylinder(p0, p1, r0, r1=None, n=16, caps=True, scale_xz=None) -> Mesh:
    """A tube from p0 to p1 (radius r0 -> r1); `scale_xz` = (sx, sz) squashes a vertical one
    to an elliptic section."""
    r1 = r0 if r1 is None else r1
    path = np.linspace(np.asarray(p0, float), np.asarray(p1, float), 4)
    m = tube(path, np.linspace(r0, r1, 4), n_around=n, caps=caps)
    if scale_xz is not None:
        c = 0.5 * (np.asarray(p0, float) + np.asarray(p1, float))
        m.positions[:, 0] = c[0] + (m.positions[:, 0] - c[0]) * scale_xz[0]
        m.positions[:, 2] = c[2] + (m.positions[:, 2] - c[2]) * scale_xz[1]
        m.normals = m.tangents = None
    return m


def _ellipsoid(c, r, n_u=18, n_v=12) -> Mesh:
    return ellipsoid(c, r, n_u, n_v)


def _hexa(corners: np.ndarray) -> Mesh:
    """A convex hexahedron from 8 corners ordered (bottom 0-3, top 4-7, same winding):
    flat faces, outward."""
    c = np.asarray(corners, dtype=np.float64)
    faces = [(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    parts = []
    for f in faces:
        p = c[list(f)]
        parts.append(Mesh(p, [[0, 1, 2], [0, 2, 3]], np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)))
    return orient_outward(merge(parts), c.mean(axis=0))


def _panel_below(a, b, drop: float, thick: float) -> Mesh:
    """A sleeve: a slab hanging `drop` below the segment a-b, `thick` across it."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    along = b - a
    side = np.cross(along, [0.0, 1.0, 0.0])
    side = side / max(np.linalg.norm(side), 1e-9) * thick / 2
    down = np.array([0.0, -drop, 0.0])
    bot = [a - side + down, b - side + down, b + side + down, a + side + down]
    top = [a - side, b - side, b + side, a + side]
    return _hexa(np.array(bot + top))


def _hourglass(center, axis, length: float, head_r: float, waist_r: float) -> dict[str, list[Mesh]]:
    """A tsuzumi: a lacquered hourglass body, two hide heads wider than it, six cords."""
    c, d = np.asarray(center, float), np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.linspace(-0.5, 0.5, 9)
    r = waist_r + (0.75 * head_r - waist_r) * (2 * np.abs(t)) ** 2
    body = tube(c + np.outer(t * length, d), r, n_around=14)
    heads = [tube(np.array([c + s * (0.5 * length - 0.006) * d, c + s * (0.5 * length + 0.006) * d]),
                  head_r, n_around=20) for s in (-1.0, 1.0)]
    e1 = np.cross(d, [0.0, 1.0, 0.0])
    e1 = e1 / np.linalg.norm(e1) if np.linalg.norm(e1) > 1e-6 else np.array([1.0, 0, 0])
    e2 = np.cross(d, e1)
    cords = []
    for k in range(6):
        ang = 2 * math.pi * k / 6
        off = (math.cos(ang) * e1 + math.sin(ang) * e2) * head_r * 0.85
        cords.append(tube(np.array([c - 0.5 * length * d + off, c + 0.5 * length * d + off]), 0.004, n_around=5))
    return {"lacquer": [body], "drum_head": heads, "cords": cords}


# ---------------------------------------------------------------------- a figure

def _arm_points(seat: Seat, hip: float) -> dict[str, np.ndarray]:
    """Joint positions of the figure frame (floor under the hips at the origin)."""
    H = np.array([0.0, hip, 0.0])
    arms = ARMS[seat.instrument or "rest"]
    pts = {"Root": H.copy(), "Spine": H.copy(), "Chest": H + CHEST_M, "Head": H + HEAD_M}
    for side, sx in (("Left", 1.0), ("Right", -1.0)):
        elbow, wrist = arms[side]
        pts[side + "Arm"] = H + np.array(SHOULDER_M) * [sx, 1, 1]
        pts[side + "ForeArm"] = H + elbow
        pts[side + "Hand"] = H + wrist
    return pts


def figure_parts(seat: Seat) -> tuple[dict[str, np.ndarray], dict[str, dict[str, list[Mesh]]]]:
    """(joint positions, {joint, "props" or "Fan": {material: [meshes]}}) of one figure in its own
    frame (facing +Z, floor at y = 0, the hips above the origin); "props" stay on the figure node,
    a chorus figure's "Fan" is lying on the floor (its node's rest pose)."""
    hip = HIP_STOOL_M if seat.pose == "stool" else HIP_SEIZA_M
    J = _arm_points(seat, hip)
    H = J["Root"]
    parts: dict[str, dict[str, list[Mesh]]] = {j: {} for j in JOINTS + ["props", "Fan"]}

    def add(joint, mat, mesh):
        parts[joint].setdefault(mat, []).append(mesh)

    # ---- lower body: hakama over the folded legs (seiza) or the thighs on a stool
    if seat.pose == "seiza":
        add("Root", "kamishimo", _floor_clamp(_ellipsoid([0.0, 0.12, 0.10], [0.25, 0.15, 0.26])))
    else:
        add("Root", "kamishimo", _ellipsoid([0.0, 0.43, 0.14], [0.24, 0.075, 0.27]))
        add("Root", "kamishimo", _floor_clamp(_cylinder([0.0, -0.01, 0.34], [0.0, 0.44, 0.34], 1.0, 1.0,
                                                        scale_xz=(0.26, 0.13), n=18)))
        for sx in (0.09, -0.09):
            add("Root", "tabi", _floor_clamp(_ellipsoid([sx, 0.028, 0.45], [0.042, 0.032, 0.075], 12, 8)))
        seat_y = STOOL_TOP_M - 0.015
        add("props", "lacquer", box([0.0, seat_y, -0.03], [0.34, 0.03, 0.26]))
        for sx in (0.15, -0.15):
            for z0, z1 in ((-0.14, 0.08), (0.08, -0.14)):
                add("props", "lacquer", _floor_clamp(tube(np.array([[sx, seat_y - 0.015, z0], [sx, -0.004, z1]]),
                                                          0.012, n_around=6)))
    # the hakama's waist, its back board (koshiita)
    add("Root", "kamishimo", _cylinder(H + [0, -0.08, -0.01], H + [0, 0.20, -0.01], 1.0, scale_xz=(0.20, 0.16)))
    add("Root", "kamishimo", box(H + [0.0, 0.16, -0.165], [0.22, 0.12, 0.02]))

    # ---- torso in the kataginu, shoulder wings, collar
    sections = np.array([(0.00, 0.17, 0.125), (0.18, 0.165, 0.115), (0.34, 0.18, 0.115), (0.45, 0.20, 0.11),
                         (0.51, 0.14, 0.09), (0.545, 0.06, 0.055)])
    th = np.linspace(0.0, 2 * math.pi, 21)
    P = np.stack([np.stack([a * np.sin(th), np.full_like(th, H[1] + y), b * np.cos(th)], -1)
                  for y, a, b in sections])
    UV = np.stack(np.broadcast_arrays(th[None, :] / (2 * math.pi) * 4.0, sections[:, 0:1]), -1)
    torso = surface(P, UV)
    torso = orient_outward(torso, H + [0, 0.27, 0])
    add("Chest", "kamishimo", torso)
    add("Chest", "kamishimo", box(H + [0.0, 0.535, 0.01], [0.62, 0.018, 0.21]))
    ring = np.stack([0.065 * np.sin(th), np.full_like(th, H[1] + 0.53), 0.06 * np.cos(th) + 0.005], -1)
    add("Chest", "collar", tube(ring, 0.012, n_around=6, caps=False))
    # ---- neck and head
    add("Head", "skin", tube(np.array([H + [0, 0.50, 0.0], H + [0, 0.64, 0.01]]), 0.042, n_around=10))
    add("Head", "skin", _ellipsoid(H + [0.0, 0.71, 0.02], [0.075, 0.10, 0.09], 18, 12))
    add("Head", "skin", _ellipsoid(H + [0.0, 0.695, 0.105], [0.012, 0.02, 0.015], 8, 6))
    add("Head", "hair", _ellipsoid(H + [0.0, 0.735, -0.008], [0.079, 0.092, 0.088], 18, 12))
    # ---- arms: black sleeves, hanging sleeve panels, hands
    for side in ("Left", "Right"):
        s, e, w = J[side + "Arm"], J[side + "ForeArm"], J[side + "Hand"]
        add(side + "Arm", "montsuki", tube(np.array([s, e]), 0.058, n_around=10))
        add(side + "Arm", "montsuki", _ellipsoid(e, [0.058] * 3, 10, 8))
        add(side + "ForeArm", "montsuki", tube(np.array([e, w]), [0.05, 0.042], n_around=10))
        # the chorus's right sleeve hangs half as deep: it reaches down to the fan before the knees
        drop = 0.08 if seat.role == "jiutai" and side == "Right" else 0.16
        add(side + "ForeArm", "montsuki", _panel_below(e, e + 0.8 * (w - e), drop, 0.03))
        fdir = (w - e) / np.linalg.norm(w - e)
        add(side + "Hand", "skin", _ellipsoid(w + 0.04 * fdir, [0.032, 0.028, 0.04], 10, 8))

    # ---- instrument or fan
    inst = seat.instrument
    if inst == "nohkan":
        add("Chest", "lacquer", tube(np.array([H + [0.04, 0.655, 0.135], H + [-0.40, 0.62, 0.135]]), 0.012,
                                     n_around=8))
    elif inst == "kotsuzumi":
        for mat, ms in _hourglass(H + [-0.21, 0.56, 0.10], [-0.3, 0.05, 1.0], 0.25, 0.10, 0.035).items():
            for m in ms:
                add("Chest", mat, m)
    elif inst == "otsuzumi":
        for mat, ms in _hourglass(H + [0.20, 0.17, 0.20], [1.0, 0.15, 0.25], 0.29, 0.115, 0.045).items():
            for m in ms:
                add("Root", mat, m)
    elif inst == "taiko":
        top = H[1] + TAIKO_HEAD_TOP_M
        zc, r = TAIKO_CENTER_Z_M, TAIKO_RADIUS_M
        add("props", "lacquer", _cylinder([0, top - 0.14, zc], [0, top - 0.01, zc], r * 0.92, n=24))
        add("props", "drum_head", _cylinder([0, top - 0.012, zc], [0, top, zc], r, n=24))
        add("props", "drum_head", _cylinder([0, top - 0.152, zc], [0, top - 0.14, zc], r, n=24))
        for ang in (45, 135, 225, 315):       # the stand (dai): four legs under the drum
            a = math.radians(ang)
            x, z = 0.8 * r * math.cos(a), zc + 0.8 * r * math.sin(a)
            add("props", "wood", box([x, (top - 0.152) / 2, z], [0.03, top - 0.152, 0.03]))
        for side, sx in (("Left", 1.0), ("Right", -1.0)):
            w = J[side + "Hand"]
            tip = np.array([sx * 0.05, top + STICK_RADIUS_M, zc + 0.02])
            d = (tip - w) / np.linalg.norm(tip - w)
            stick = tube(np.array([tip - 0.30 * d, tip]), STICK_RADIUS_M, n_around=6)
            stick.positions[:, 1] += top - stick.positions[:, 1].min()     # its lowest point on the head
            add(side + "Hand", "stick", stick)
    elif seat.role == "jiutai":
        x, y, z = FAN_FLOOR_PIVOT_M
        add("Fan", "fan", box([x + FAN_SIZE_M[0] / 2, y, z], list(FAN_SIZE_M)))
    return J, parts


# ---------------------------------------------------------------------- the chant

def chant_phrases(score: dict, merge_abutting: bool = True) -> list[tuple[float, float]]:
    """The score's jiutai phrases as (start, end) seconds in time order (takigi.music.score
    timed_events); overlapping phrases, and with `merge_abutting` ones that end where the next
    begins, joined into one."""
    from takigi.music import score as scorelib

    out: list[tuple[float, float]] = []
    for e in scorelib.timed_events(score):
        if e["instrument"] != "jiutai":
            continue
        t0, t1 = e["t"], e["t"] + e["dur"]
        if out and (t0 < out[-1][1] - 1e-9 or (merge_abutting and t0 <= out[-1][1] + 1e-9)):
            out[-1] = (out[-1][0], max(out[-1][1], t1))
        else:
            out.append((t0, t1))
    return out


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _plateau(t: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    """0 before a, smoothstep up to 1 at b, 1 to c, down to 0 at d, 0 after (a <= b <= c <= d)."""
    up = _smoothstep((t - a) / max(b - a, 1e-9))
    down = 1.0 - _smoothstep((t - c) / max(d - c, 1e-9))
    return np.where((t < a) | (t > d), 0.0, np.minimum(up, down))


def chant_posture(t: np.ndarray, phrases: list[tuple[float, float]]) -> np.ndarray:
    """c(t) in [0, 1] (module docstring): 0 outside every phrase and at its edges, 1 from
    CHANT_RAMP_S (at most 0.3 x the phrase) after its start to as long before its end."""
    t = np.asarray(t, dtype=np.float64)
    c = np.zeros_like(t)
    for t0, t1 in phrases:
        r = min(CHANT_RAMP_S, 0.3 * (t1 - t0))
        c = np.maximum(c, _plateau(t, t0, t0 + r, t1 - r, t1))
    return c


def chant_breath(t: np.ndarray, rest: np.ndarray, phrases: list[tuple[float, float]]) -> np.ndarray:
    """The breath phase of a chorus figure: `rest` (its resting sine, takigi.scene.musician_motion
    .breathing) blended, over CHANT_INHALE_S before each phrase, into a breath in to
    CHANT_BREATH_DEPTH at its start, then one breath out to -1 at its end, and back to `rest`
    over CHANT_INHALE_S after it."""
    t = np.asarray(t, dtype=np.float64)
    b = np.asarray(rest, dtype=np.float64).copy()
    for t0, t1 in phrases:
        w = _plateau(t, t0 - CHANT_INHALE_S, t0, t1, t1 + CHANT_INHALE_S)
        out = CHANT_BREATH_DEPTH + (-1.0 - CHANT_BREATH_DEPTH) * _smoothstep((t - t0) / (t1 - t0))
        b = (1.0 - w) * b + w * out
    return b


def fan_raised(t: np.ndarray, phrases: list[tuple[float, float]]) -> np.ndarray:
    """f(t) in [0, 1]: 0 with the fan on the floor, 1 held upright (module docstring); kept up
    across a gap between phrases too short to lay it down and take it up again."""
    t = np.asarray(t, dtype=np.float64)
    f = np.zeros_like(t)
    for a, d in fan_spans(phrases):
        f = np.maximum(f, _plateau(t, a, a + FAN_MOVE_S, d - FAN_MOVE_S, d))
    return f


def fan_spans(phrases: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The (start, end) of each time the fan is off the floor: from FAN_LEAD_S before a phrase
    to FAN_MOVE_S after it, phrases closer than that sharing one span (fan_raised)."""
    spans: list[list[float]] = []
    for t0, t1 in phrases:
        a, d = t0 - FAN_LEAD_S, t1 + FAN_MOVE_S
        if spans and a <= spans[-1][1]:
            spans[-1][1] = max(spans[-1][1], d)
        else:
            spans.append([a, d])
    return [(a, d) for a, d in spans]


def _quat_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation (xyzw, ... x 4) taking direction a onto direction b."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    q = np.concatenate([np.cross(a, b), 1.0 + np.sum(a * b, axis=-1, keepdims=True)], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def two_bone_ik(s: np.ndarray, e: np.ndarray, w: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (xyzw, F x 4) of the upper arm about the shoulder s and of the forearm about
    the elbow e (in the upper arm's frame; both identity at rest) that put the wrist w on
    `target` (F x 3, the shoulder's parent frame), the elbow kept on the side it bends to at
    rest; a target out of reach is met as near as the straight arm goes. The triangle of the
    two bones by the law of cosines (takigi.motion.legik.joint_positions, the rest elbow's
    direction as the pole)."""
    from takigi.motion import quat
    from takigi.motion.legik import joint_positions

    l1, l2 = np.linalg.norm(e - s), np.linalg.norm(w - e)
    pole = np.broadcast_to(e - s, np.shape(target))
    elbow, wrist, _, _ = joint_positions(s, target, pole, l1, l2, l1 + l2 - 1e-4, min_gap=1e-4)
    q1 = _quat_between(pole, elbow - s)
    fore = quat.rotate(quat.conj(q1), wrist - elbow)                 # the forearm's goal in the upper arm's frame
    q2 = _quat_between(np.broadcast_to(w - e, np.shape(target)), fore)
    return q1, q2


def hand_reach(t: np.ndarray, phrases: list[tuple[float, float]]) -> np.ndarray:
    """w(t) in [0, 1]: how far the right hand has gone from its rest in the lap to its grip on
    the fan; 1 all the time the fan is off the floor, smoothstep over REACH_S before and after."""
    w = np.zeros_like(np.asarray(t, dtype=np.float64))
    for a, d in fan_spans(phrases):
        w = np.maximum(w, _plateau(t, a - REACH_S, a, d, d + REACH_S))
    return w


def bow_to_reach(J: dict, grip: np.ndarray) -> np.ndarray:
    """The smallest bow (rad, about the figure's X through the hips, at most BOW_RAD) that
    brings `grip` (F x 3, figure frame: where the hand's centre goes) within 1 cm of the right
    arm's reach (its two bones and HAND_AHEAD_M): |H + R(b) p - grip| = r solved as
    A cos b + B sin b = C, p the shoulder from the hips."""
    H = J["Root"]
    p = J["RightArm"] - H
    r = np.linalg.norm(J["RightForeArm"] - J["RightArm"]) + np.linalg.norm(J["RightHand"] - J["RightForeArm"]) \
        + HAND_AHEAD_M - 0.01
    g = grip - H
    A = p[1] * g[:, 1] + p[2] * g[:, 2]
    B = p[1] * g[:, 2] - p[2] * g[:, 1]
    C = (p @ p + np.sum(g * g, axis=-1) - 2 * p[0] * g[:, 0] - r * r) / 2
    R, phi = np.hypot(A, B), np.arctan2(B, A)
    b = phi - np.arccos(np.clip(C / np.maximum(R, 1e-12), -1.0, 1.0))
    b = np.where(C <= A, 0.0, np.where(C > R, phi, b))              # in reach upright; out of reach at any bow
    return np.clip(b, 0.0, BOW_RAD)


def _quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """xyzw of a rotation matrix (Shepperd 1978: from the largest of w, x, y, z)."""
    m = np.asarray(m, dtype=np.float64)
    tr = np.trace(m)
    cand = [tr, m[0, 0], m[1, 1], m[2, 2]]
    k = int(np.argmax(cand))
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [(m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w), w]
    else:
        i, j, l = k - 1, k % 3, (k + 1) % 3
        r = 0.5 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[l, l])
        q = [0.0, 0.0, 0.0, (m[l, j] - m[j, l]) / (4 * r)]
        q[i], q[j], q[l] = r, (m[j, i] + m[i, j]) / (4 * r), (m[l, i] + m[i, l]) / (4 * r)
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def fan_rotation(f: np.ndarray) -> np.ndarray:
    """The fan's rotation (xyzw, F x 4) at raised fraction f in [0, 1]: from lying (identity)
    to standing straight up in front of the knees at FAN_STAND_AT, then to fan_upright_rotation."""
    from takigi.motion import quat

    f = np.asarray(f, dtype=np.float64)
    stand = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])    # +X onto +Y
    first = quat.slerp(np.array([0.0, 0.0, 0.0, 1.0]), stand, np.clip(f / FAN_STAND_AT, 0.0, 1.0))
    second = quat.slerp(stand, fan_upright_rotation(), np.clip((f - FAN_STAND_AT) / (1.0 - FAN_STAND_AT), 0.0, 1.0))
    return np.where((f <= FAN_STAND_AT)[..., None], first, second)


def fan_upright_rotation() -> np.ndarray:
    """The fan's rotation (xyzw) from lying to upright: its length (+X lying) onto
    FAN_UPRIGHT_AXIS, its width (+Z lying) across the figure (+X), its thickness facing front."""
    d = np.asarray(FAN_UPRIGHT_AXIS, dtype=np.float64)
    d = d / np.linalg.norm(d)
    x = np.array([1.0, 0.0, 0.0])
    return _quat_from_matrix(np.stack([d, np.cross(x, d), x], axis=1))


# ---------------------------------------------------------------------- the glTF

def _quat_y(deg: float) -> list[float]:
    a = math.radians(deg) / 2
    return [0.0, math.sin(a), 0.0, math.cos(a)]


def _bodies(seat: Seat, parts: dict) -> dict[str, dict[str, list[Mesh]]]:
    """The parts regrouped on the joints that move: the props on Root (the figure node never
    moves), the head on the Chest (except in the chorus, whose head lifts to chant), an arm
    that does not move (strike, or take up the chorus's fan) on the Spine, the chorus's fan on
    its own node."""
    sides = STRIKE[seat.instrument][2] if seat.instrument in STRIKE else ("Right",) if seat.role == "jiutai" else ()
    moving = {side + j for side in sides for j in ("Arm", "ForeArm", "Hand")}
    target = {"props": "Root"} if seat.role == "jiutai" else {"props": "Root", "Head": "Chest"}
    for side in ("Left", "Right"):
        for j in ("Arm", "ForeArm", "Hand"):
            if side + j not in moving:
                target[side + j] = "Spine"
    out: dict[str, dict[str, list[Mesh]]] = {}
    for j, by_mat in parts.items():
        for mat, ms in by_mat.items():
            out.setdefault(target.get(j, j), {}).setdefault(mat, []).extend(ms)
    return out


def _body_mesh(gb: GltfBuilder, material: int, name: str, by_colour: dict[str, list[Mesh]], origin) -> int:
    """One glTF mesh of a rigid body: one primitive, its parts' colours as COLOR_0, positions
    relative to the body's joint."""
    import pygltflib as g

    ms, cs = [], []
    for mat, lst in by_colour.items():
        for m in lst:
            ms.append(_shift(m, -np.asarray(origin)))
            cs.append(np.broadcast_to(COLOURS[mat], (m.n_vertices, 3)))
    idx = gb.mesh(name, [(merge(ms), material)], tangents=False)
    prim = gb.gltf.meshes[idx].primitives[0]
    prim.attributes.COLOR_0 = gb._accessor(np.concatenate(cs).astype(np.float32), "VEC3", g.FLOAT, g.ARRAY_BUFFER)
    return idx


def build_musicians(params, score: dict, seed: int = 0) -> tuple[GltfBuilder, dict]:
    """The musicians' glTF (root node `musicians`, one node per seat with its skeleton and
    parts, animation `musicians` from `score`) and the bundle.json entry's figures."""
    from takigi.motion import quat
    from takigi.music import score as scorelib

    gb = GltfBuilder()
    material = gb.material("musicians", **MATERIAL)
    seats = seat_layout(params)
    duration = scorelib.duration_s(score)
    events = {inst: mm.strokes(score, inst) for inst in STRIKE}
    phrases = chant_phrases(score)
    sung = chant_phrases(score, merge_abutting=False)      # each phrase start: a breath
    times = mm.key_times(duration, [e["t"] for ev in events.values() for e in ev] +
                         [t for ph in phrases for t in ph])
    chant = chant_posture(times, phrases)
    fan = fan_raised(times, phrases)
    reach = hand_reach(times, phrases)
    mesh_cache: dict[tuple, int] = {}
    figure_nodes, figures, channels = [], [], []
    for index, seat in enumerate(seats):
        J, parts = figure_parts(seat)
        kind = (seat.role, seat.instrument, seat.pose)
        bodies = _bodies(seat, parts)
        node_of = {}
        for j in JOINTS:
            parent = PARENT[j]
            local = J[j] - (J[parent] if parent else 0.0)
            mesh = None
            if bodies.get(j):
                key = kind + (j,)
                if key not in mesh_cache:
                    mesh_cache[key] = _body_mesh(gb, material, f"{seat.role}_{seat.instrument or 'rest'}_{j}",
                                                 bodies[j], J[j])
                mesh = mesh_cache[key]
            node_of[j] = gb.node(f"{seat.name}_{j}", mesh=mesh, translation=local)
        for j in JOINTS:
            if PARENT[j]:
                gb.add_child(node_of[PARENT[j]], node_of[j])
        if bodies.get("Fan"):
            pivot = np.asarray(FAN_FLOOR_PIVOT_M)
            key = kind + ("Fan",)
            if key not in mesh_cache:
                mesh_cache[key] = _body_mesh(gb, material, f"{seat.role}_fan", bodies["Fan"], pivot)
            node_of["Fan"] = gb.node(f"{seat.name}_Fan", mesh=mesh_cache[key], translation=pivot - J["Root"])
            gb.add_child(node_of["Root"], node_of["Fan"])
        kids = [node_of["Root"]]
        figure_nodes.append(gb.node(seat.name, children=kids, translation=seat.position_m,
                                    rotation=_quat_y(seat.facing_deg),
                                    extras={"role": seat.role, "instrument": seat.instrument, "pose": seat.pose}))
        # ---- motion
        s = mm.breathing(times, index, seed)
        if seat.role == "jiutai":
            s = chant_breath(times, s, sung)
        chest_rest = J["Chest"] - J["Spine"]
        channels.append((node_of["Chest"], "translation",
                         chest_rest[None, :] + np.outer(s, [0.0, BREATH_LIFT_M, 0.0])))
        channels.append((node_of["Chest"], "rotation",
                         quat.from_axis_angle(np.broadcast_to([1.0, 0.0, 0.0], (len(times), 3)), -BREATH_TILT_RAD * s)))
        if seat.role == "jiutai":
            x_axis = np.broadcast_to([1.0, 0.0, 0.0], (len(times), 3))
            lying, upright = np.asarray(FAN_FLOOR_PIVOT_M), np.asarray(FAN_UPRIGHT_PIVOT_M)
            hop = np.outer(4.0 * fan * (1.0 - fan), [0.0, FAN_HOP_M, 0.0])
            fan_t = (lying - J["Root"])[None, :] + np.outer(fan, upright - lying) + hop
            fan_q = fan_rotation(fan)
            grip = _fan_grip(J, fan_t, fan_q, fan)
            spine = quat.from_axis_angle(x_axis, CHANT_LEAN_RAD * chant + reach * bow_to_reach(J, grip))
            channels.append((node_of["Spine"], "rotation", spine))
            channels.append((node_of["Head"], "rotation", quat.from_axis_angle(x_axis, CHANT_HEAD_RAD * chant)))
            channels.append((node_of["Fan"], "translation", fan_t))
            channels.append((node_of["Fan"], "rotation", fan_q))
            q1, q2 = _right_hand_on(J, spine, grip, reach)
            channels.append((node_of["RightArm"], "rotation", q1))
            channels.append((node_of["RightForeArm"], "rotation", q2))
        if seat.instrument == "nohkan":
            roll, lean = mm.flute_sway(times, score)
            q = quat.mul(quat.from_axis_angle(np.broadcast_to([0.0, 0.0, 1.0], (len(times), 3)), roll),
                         quat.from_axis_angle(np.broadcast_to([1.0, 0.0, 0.0], (len(times), 3)), lean))
            channels.append((node_of["Spine"], "rotation", q))
        if seat.instrument in STRIKE:
            joints, peak, hands = STRIKE[seat.instrument]
            for side, (ts, vs) in zip(hands, mm.hand_strokes(events[seat.instrument], len(hands))):
                a = mm.lift_curve(times, ts, vs, peak, duration)
                for jname, (axis, gain) in joints.items():
                    ax = np.broadcast_to(np.asarray(axis, float), (len(times), 3))
                    channels.append((node_of[side + jname], "rotation", quat.from_axis_angle(ax, gain * a)))
        figures.append({**{k: v for k, v in asdict(seat).items() if k != "position_m"},
                        "position_m": [round(float(v), 4) for v in seat.position_m],
                        "node": seat.name, "joints": [f"{seat.name}_{j}" for j in JOINTS],
                        "strokes": len(events.get(seat.instrument, [])) if seat.instrument in STRIKE else 0})
    gb.animation(ANIMATION_NAME, times, channels, extras={"source": "takigi.scene.musician_motion",
                                                           "frame_rate_hz": mm.FPS})
    gb.node("musicians", children=figure_nodes, root=True,
            extras={"figures": len(seats), "facing": "hayashi and koken +Z, jiutai -X"})
    info = {"figures": figures, "duration_s": duration, "keys": int(len(times))}
    return gb, info


def _fan_grip(J: dict, fan_t: np.ndarray, fan_q: np.ndarray, fan: np.ndarray) -> np.ndarray:
    """Where the right hand's centre holds the fan (F x 3, figure frame): FAN_GRIP_M along it
    from its pivot end, sliding as it is raised, HAND_RADIUS_M off it: on its upper face while
    it lies, turning to its right edge (the figure's right while it stands) as it is raised."""
    from takigi.motion import quat

    grip_x = FAN_GRIP_M[0] + (FAN_GRIP_M[1] - FAN_GRIP_M[0]) * fan
    u = _smoothstep(fan) * (math.pi / 2)         # the palm from the fan's upper face to its right edge
    local = np.stack([grip_x, (FAN_SIZE_M[1] / 2 + HAND_RADIUS_M) * np.cos(u),
                      -(FAN_SIZE_M[2] / 2 + HAND_RADIUS_M) * np.sin(u)], -1)
    return J["Root"] + fan_t + quat.rotate(fan_q, local)


def _right_hand_on(J: dict, spine: np.ndarray, grip: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The chorus figure's right arm (RightArm, RightForeArm rotations) putting the hand's
    centre on `grip` (figure frame) as far as `reach` says, from its rest; solved in the
    Spine's frame (the arm hangs from it, and the Spine bows and leans)."""
    from takigi.motion import quat

    H = J["Root"]
    s, e, w = J["RightArm"], J["RightForeArm"], J["RightHand"]
    ahead = HAND_AHEAD_M * (w - e) / np.linalg.norm(w - e)
    grip_spine = H + quat.rotate(quat.conj(spine), grip - H)               # in the Spine's frame
    # from the lap to the grip along an arc REACH_ARC_M forward and up at its middle (clear of the knees)
    arc = (4.0 * reach * (1.0 - reach))[:, None] * np.asarray(REACH_ARC_M)[None, :]
    goal = (w + ahead)[None, :] + reach[:, None] * (grip_spine - (w + ahead)[None, :]) + arc
    target = goal - ahead[None, :]
    for _ in range(4):                     # the wrist such that the hand's centre, ahead along the forearm, is on goal
        q1, q2 = two_bone_ik(s, e, w, target)
        fore = quat.rotate(quat.mul(q1, q2), np.broadcast_to(w - e, target.shape))
        target = goal - HAND_AHEAD_M * fore / np.linalg.norm(fore, axis=-1, keepdims=True)
    return q1, q2


def _shift(m: Mesh, d) -> Mesh:
    out = Mesh(m.positions + np.asarray(d, dtype=np.float32), m.indices.copy(), m.uvs)
    return out


def write_musicians(part, params, score: dict, score_source: str, seed: int = 0) -> dict:
    """Write geometry/musicians.glb into the bundle folder `part`; returns bundle.json
    `musicians` (docs/formats/bundle.md)."""
    from pathlib import Path

    gb, info = build_musicians(params, score, seed)
    gb.write(Path(part) / GLTF_PATH)
    return {"gltf": GLTF_PATH, "animation": ANIMATION_NAME, "source": "generated", "score": score_source,
            "duration_s": round(info["duration_s"], 6), "keys": info["keys"], "frame_rate_hz": mm.FPS,
            "interpolation": "LINEAR", "start_s": 0.0, "figures": info["figures"]}


def check_entry(root, entry: dict, idx) -> None:
    """validate_bundle's checks of bundle.json `musicians`: the glb exists and holds the root
    node, every figure's node and joints, and the animation `musicians` with LINEAR keys from
    0 to `duration_s` on those joints."""
    from pathlib import Path

    import pygltflib

    from takigi.scene.gltf import accessor_array

    rel = entry.get("gltf")
    if not isinstance(rel, str) or not (Path(root) / rel).exists():
        raise InputError(f"missing referenced file {rel!r}; rebuild the bundle", path=idx, entry="musicians.gltf")
    path = Path(root) / rel
    try:
        g = pygltflib.GLTF2().load(str(path))
    except Exception as exc:  # pygltflib raises assorted errors on bad files
        raise InputError(f"cannot be read as glTF 2.0 ({exc}); rebuild the bundle", path=path) from None
    names = {n.name for n in g.nodes}
    want = ["musicians"] + [f.get("node") for f in entry.get("figures", [])] + \
        [j for f in entry.get("figures", []) for j in f.get("joints", [])]
    missing = [n for n in want if n not in names]
    if missing:
        raise InputError(f"node(s) {missing[:5]} missing (bundle.json musicians.figures); rebuild the bundle",
                         path=path)
    anims = [a for a in g.animations if a.name == entry.get("animation")]
    if not anims:
        raise InputError(f"has no animation named {entry.get('animation')!r}; rebuild the bundle", path=path,
                         entry="musicians.animation")
    dur = float(entry.get("duration_s", -1))
    for k, ch in enumerate(anims[0].channels):
        smp = anims[0].samplers[ch.sampler]
        t = accessor_array(g, smp.input).reshape(-1)
        if (smp.interpolation or "LINEAR") != "LINEAR" or t.size < 2 or abs(float(t[0])) > 1e-6 \
                or abs(float(t[-1]) - dur) > 1e-3 or np.any(np.diff(t) <= 0):
            raise InputError(f"channel {k}: LINEAR keys increasing from 0 to duration_s = {dur} s expected; "
                             "rebuild the bundle", path=path, entry="musicians.animation")


def bundle_musicians(part, params, seed: int = 0) -> dict:
    """The musicians of a bundle being built in `part`: timed to its score.json where one is
    already there (takigi.music.score.load), else to the default score (takigi.music.default,
    the default kata's length)."""
    from pathlib import Path

    from takigi.music import score as scorelib

    p = Path(part) / "score.json"
    if p.exists():
        return write_musicians(part, params, scorelib.load(p), "score.json", seed)
    from takigi.music.default import default_score

    return write_musicians(part, params, default_score(), "default", seed)
