"""The musicians and the chorus on stage (issue 27, item 1): where the figures sit, that they
rest on the floor and touch nothing, and that the taiko player's strokes land on the score.

Everything is read back from the written musicians.glb (tests/scene/musicians_gltf.py, from the
glTF specification); the stage rectangles come from StageParams as takigi.scene.stage lays the
floors, and the stroke times from the score's own numbers (tempo map and beats, summed here)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from takigi.errors import InputError
from takigi.music.default import default_score
from takigi.scene import musicians as mus
from takigi.scene.stage import StageParams
from tests.scene.musicians_gltf import MusiciansGltf

FRAME_S = 1.0 / 30.0


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    part = tmp_path_factory.mktemp("musicians")
    (part / "geometry").mkdir()
    score = default_score()
    params = StageParams()
    entry = mus.write_musicians(part, params, score, "default")
    return {"part": part, "entry": entry, "score": score, "params": params,
            "glb": MusiciansGltf(part / entry["gltf"])}


def _rectangles(p: StageParams) -> dict[str, tuple[float, float, float, float]]:
    """(x0, x1, z0, z1) of the floors, as build_stage writes them: the ato-za from the west to
    the east floor edge, behind the rear pillar line; the jiutai-za east of the main floor."""
    h, m = p.span_m / 2, p.floor_margin_m
    return {"atoza": (-h - m, h + m, -h - p.atoza_depth_m, -h),
            "jiutai_za": (h + m, h + m + p.jiutai_width_m, -h, h + m)}


def _pillar_boxes(p: StageParams) -> list[tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned boxes of the four pillars and the ato-za's two rear posts (stage.py)."""
    h, m, s = p.span_m / 2, p.floor_margin_m, p.pillar_section_m / 2
    centres = [(-h, -h), (-h, h), (h, h), (h, -h), (-h - m + 0.12, -h - p.atoza_depth_m),
               (h + m - 0.12, -h - p.atoza_depth_m)]
    return [(np.array([x - s, 0.0, z - s]), np.array([x + s, 10.0, z + s])) for x, z in centres]


def _overlap(a, b) -> bool:
    return bool(np.all(a[0] < b[1]) and np.all(b[0] < a[1]))


def test_the_fourteen_figures_in_their_places(built):
    figs = {f["name"]: f for f in built["entry"]["figures"]}
    assert len(figs) == 14
    roles = [f["role"] for f in figs.values()]
    assert roles.count("hayashi") == 4 and roles.count("jiutai") == 8 and roles.count("koken") == 2
    # seen from the audience, from the left: taiko, otsuzumi, kotsuzumi, nohkan (Cavaye 2004, p. 173)
    xs = [figs[n]["position_m"][0] for n in ("taiko", "otsuzumi", "kotsuzumi", "fue")]
    assert xs == sorted(xs) and len(set(xs)) == 4
    assert len({figs[n]["position_m"][2] for n in ("taiko", "otsuzumi", "kotsuzumi", "fue")}) == 1   # one row
    assert figs["kotsuzumi"]["pose"] == figs["otsuzumi"]["pose"] == "stool"
    assert figs["fue"]["pose"] == figs["taiko"]["pose"] == "seiza"
    # the koken behind the row, at the rear left
    for k in ("koken_1", "koken_2"):
        assert figs[k]["position_m"][2] < figs["taiko"]["position_m"][2] and figs[k]["position_m"][0] < 0
    # the chorus: two rows of four facing the stage (west)
    chorus = [f for f in figs.values() if f["role"] == "jiutai"]
    rows = sorted({round(f["position_m"][0], 4) for f in chorus})
    assert len(rows) == 2 and all(sum(round(f["position_m"][0], 4) == r for f in chorus) == 4 for r in rows)
    assert all(f["facing_deg"] == -90.0 and f["pose"] == "seiza" for f in chorus)


def test_every_figure_lies_inside_its_floor_and_on_it(built):
    """Bind-pose vertices of each figure (instrument and props included) inside its rectangle;
    its lowest point on the boards: not floating, not below."""
    g, p = built["glb"], built["params"]
    rects = _rectangles(p)
    for f in built["entry"]["figures"]:
        v = g.figure_vertices(f["node"])
        x0, x1, z0, z1 = rects[f["area"]]
        assert v[:, 0].min() > x0 and v[:, 0].max() < x1, (f["name"], v[:, 0].min(), v[:, 0].max(), x0, x1)
        assert v[:, 2].min() > z0 and v[:, 2].max() < z1, (f["name"], v[:, 2].min(), v[:, 2].max(), z0, z1)
        low = v[:, 1].min() - p.floor_height_m
        assert -1e-4 < low < 2e-3, (f["name"], low)
        # the knees (seiza) or the feet (stool) are what rests there: the lowest vertices lie
        # in front of the hips, not only under them
        local = (v - np.array(f["position_m"])) @ np.array([[np.sin(np.radians(f["facing_deg"])), 0,
                                                            np.cos(np.radians(f["facing_deg"]))]]).T
        on_floor = v[:, 1] < p.floor_height_m + 2e-3
        assert local[on_floor].max() > 0.2, (f["name"], local[on_floor].max())


def _bodies(g: MusiciansGltf, figure: str, key: int | None) -> list[dict]:
    """Each rigid body (a node with a mesh) of a figure: its world vertices, its world
    axis-aligned box and, in its node's frame, its oriented box (centre, axes as columns,
    half-extents) and convex hull (scipy's Qhull)."""
    out = []
    for k in g.descendants(g.index[figure]):
        if g.g.nodes[k].mesh is None:
            continue
        v = g.mesh_vertices(k)
        lo, hi = v.min(axis=0), v.max(axis=0)
        m = g.world(k, key)
        w = v @ m[:3, :3].T + m[:3, 3]
        out.append({"v": w, "aabb": (w.min(axis=0), w.max(axis=0)), "m": m, "hull": _hull(g, k),
                    "obb": (m[:3, :3] @ ((lo + hi) / 2) + m[:3, 3], m[:3, :3], (hi - lo) / 2)})
    return out


_HULLS: dict = {}


def _hull(g: MusiciansGltf, node: int) -> np.ndarray:
    """Facet planes (n, d: n . x + d <= 0 inside) of a node's mesh's convex hull, node frame."""
    mesh = g.g.nodes[node].mesh
    if (id(g), mesh) not in _HULLS:
        from scipy.spatial import ConvexHull
        _HULLS[(id(g), mesh)] = ConvexHull(g.mesh_vertices(node)).equations
    return _HULLS[(id(g), mesh)]


def _inside(points: np.ndarray, body: dict, margin: float = 1e-3) -> bool:
    """Whether any of the world points lies more than `margin` inside the body's convex hull."""
    m = body["m"]
    local = (points - m[:3, 3]) @ m[:3, :3]
    return bool(np.any(np.all(local @ body["hull"][:, :3].T + body["hull"][:, 3] < -margin, axis=1)))


def _bodies_meet(a: dict, b: dict) -> bool:
    """Two bodies meet where their oriented boxes overlap and a vertex of one lies inside the
    other's convex hull (the hull is tighter than the box round a limb held at a slant; two
    hulls crossing edge through edge with no vertex inside either are not caught)."""
    return _obb_overlap(a["obb"], b["obb"]) and (_inside(a["v"], b) or _inside(b["v"], a))


def _obb_overlap(a, b) -> bool:
    """Whether two oriented boxes overlap: no separating axis among their 3 + 3 face normals
    and 9 edge cross products (Gottschalk, Lin and Manocha 1996, "OBBTree", section 4)."""
    (ca, ra, ea), (cb, rb, eb) = a, b
    axes = [ra[:, i] for i in range(3)] + [rb[:, i] for i in range(3)]
    axes += [np.cross(ra[:, i], rb[:, j]) for i in range(3) for j in range(3)]
    d = cb - ca
    for ax in axes:
        n = np.linalg.norm(ax)
        if n < 1e-9:
            continue
        ax = ax / n
        if abs(d @ ax) > np.abs(ra.T @ ax) @ ea + np.abs(rb.T @ ax) @ eb:
            return False
    return True


def test_no_figure_touches_a_pillar_or_another_while_playing(built):
    """Every rigid body of every figure (its parts on one joint) at the bind pose and at every
    20th key of the clip (the strokes' peaks and the chorus bowing for its fans included): its
    box disjoint from the pillars' boxes, and meeting no body of another figure (_bodies_meet).
    (Per body, not one axis-aligned box per figure: the chorus's back row bows over its fans
    behind the front row, whose backs it does not touch but whose figure boxes it enters.)"""
    g, p = built["glb"], built["params"]
    keys = list(range(0, len(g.times), 20))
    names = [f["node"] for f in built["entry"]["figures"]]
    for key in [None] + keys:
        bodies = {n: _bodies(g, n, key) for n in names}
        for n in names:
            for bi, body in enumerate(bodies[n]):
                for k, pb in enumerate(_pillar_boxes(p)):
                    assert not _overlap(body["aabb"], pb), (n, bi, key, k)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                for ai, body_a in enumerate(bodies[a]):
                    for bi, body_b in enumerate(bodies[b]):
                        if _overlap(body_a["aabb"], body_b["aabb"]):
                            assert not _bodies_meet(body_a, body_b), (a, ai, b, bi, key)


def _beat_seconds(score: dict, b: float) -> float:
    """Seconds from the start to beat index b (0 = beat 1 of bar 0): the seconds of every beat
    before it summed under the tempo entry that beat lies in (docs/formats/score.md, "Time of an
    event")."""
    tempo = sorted(score["tempo"], key=lambda e: e["bar"])
    bpm_of_bar = [[e["bpm"] for e in tempo if e["bar"] <= bar][-1] for bar in range(score["bars"])]
    t, whole = 0.0, int(np.floor(b))
    for k in range(whole):
        t += 60.0 / bpm_of_bar[k // 8]
    if whole < 8 * score["bars"]:
        t += (b - whole) * 60.0 / bpm_of_bar[whole // 8]
    return t


def _stroke_times(score: dict, instrument: str) -> list[float]:
    """Each stroke's time from the score's numbers."""
    return sorted(_beat_seconds(score, 8 * e["bar"] + e["beat"] - 1) for e in score["events"]
                  if e["instrument"] == instrument)


def _chorus_phrases(score: dict) -> list[tuple[float, float]]:
    """The jiutai phrases (start, end) in seconds from the score's numbers, each one as written."""
    out = []
    for e in score["events"]:
        if e["instrument"] == "jiutai":
            b = 8 * e["bar"] + e["beat"] - 1
            out.append((_beat_seconds(score, b), _beat_seconds(score, b + e["duration_beats"])))
    return sorted(out)


def _sung(phrases, t, margin):
    """Whether time t lies inside a phrase shrunk (margin > 0) or grown (margin < 0) by margin at
    both ends; phrases that touch count as one span (the chant goes on)."""
    spans = []
    for a, b in phrases:
        if spans and a <= spans[-1][1] + 1e-6:
            spans[-1][1] = max(spans[-1][1], b)
        else:
            spans.append([a, b])
    return any(a + margin <= t <= b - margin for a, b in spans)


def _angle(q) -> float:
    """A unit quaternion's rotation angle, from its vector part (accurate near 0 in float32)."""
    return 2.0 * float(np.arcsin(min(1.0, np.linalg.norm(np.asarray(q)[:3]))))


def test_taiko_hand_lands_on_each_stroke_within_a_frame(built):
    g, score = built["glb"], built["score"]
    strokes = _stroke_times(score, "taiko")
    assert len(strokes) > 40, len(strokes)
    assert abs(g.times[-1] - built["entry"]["duration_s"]) < 1e-3
    hands = [g.index["taiko_RightHand"], g.index["taiko_LeftHand"]]
    y = np.array([[g.world(h, k)[1, 3] for h in hands] for k in range(len(g.times))]).min(axis=1)
    contact = []
    for k, tk in enumerate(strokes):
        lo = tk - 0.5 * (tk - strokes[k - 1]) if k else tk - 0.5
        hi = tk + 0.5 * (strokes[k + 1] - tk) if k + 1 < len(strokes) else tk + 0.5
        inside = np.nonzero((g.times >= lo) & (g.times <= hi))[0]
        at = inside[np.argmin(y[inside])]
        assert abs(g.times[at] - tk) <= FRAME_S + 1e-6, (k, tk, g.times[at])
        contact.append(y[at])
        # the arm lifted before it came down: 4 cm above the contact height within 0.45 s before
        before = (g.times > tk - 0.45) & (g.times < tk)
        assert y[before].max() - y[at] > 0.04, (k, tk, y[before].max() - y[at])
    # every stroke lands at the same height: the stick on the drum head
    assert np.ptp(contact) < 1e-3, np.ptp(contact)


def test_taiko_sticks_touch_the_head_at_a_stroke(built):
    """At a stroke's key the lowest stick vertex is on the drum's upper head (within 2 mm), and
    0.15 s before it the stick is well above."""
    g, p = built["glb"], built["params"]
    props = g.figure_vertices("taiko")   # bind pose
    root = g.index["taiko_Root"]          # the drum on its stand rides on the Root, before the lap
    m = g.world(root)
    v = g.mesh_vertices(root) @ m[:3, :3].T + m[:3, 3]
    head_top = v[v[:, 2] - g.node_world_position("taiko")[2] > 0.30][:, 1].max()
    assert 0.3 < head_top - p.floor_height_m < 0.5, head_top
    tk = _stroke_times(built["score"], "taiko")[10]
    key = int(np.argmin(np.abs(g.times - tk)))
    assert abs(g.times[key] - tk) < 1e-4     # the stroke time is a key of the clip
    tips = []
    for k in (key, int(np.argmin(np.abs(g.times - (tk - 0.15))))):
        lows = []
        for side in ("Right", "Left"):
            i = g.index[f"taiko_{side}Hand"]
            v = g.mesh_vertices(i)
            m = g.world(i, k)
            lows.append((v @ m[:3, :3].T + m[:3, 3])[:, 1].min())
        tips.append(min(lows))
    assert abs(tips[0] - head_top) < 2e-3, (tips[0], head_top)
    assert tips[1] - head_top > 0.03, (tips[1], head_top)
    assert props[:, 1].min() >= p.floor_height_m - 1e-4


def test_everyone_breathes_and_only_the_drummers_strike(built):
    g = built["glb"]
    starts = [a for a, _ in _chorus_phrases(built["score"])]
    for f in built["entry"]["figures"]:
        chest = g.index[f"{f['node']}_Chest"]
        ty = g.channels[(chest, "translation")][:, 1]
        rest = g.g.nodes[chest].translation[1]
        if f["role"] == "jiutai":
            # a deeper breath in before each phrase: at its start the chest stands higher than
            # the resting breath's +3 mm ever takes it
            assert 0.008 < np.ptp(ty) < 0.012, (f["name"], np.ptp(ty))
            for t0 in starts:
                k = int(np.argmin(np.abs(g.times - t0)))
                assert ty[k] - rest > 0.0045, (f["name"], t0, ty[k] - rest)
        else:
            assert 0.004 < np.ptp(ty) < 0.008, (f["name"], np.ptp(ty))       # +-3 mm
        arm = (g.index[f"{f['node']}_RightArm"], "rotation")
        assert (arm in g.channels) == (f["instrument"] in ("kotsuzumi", "otsuzumi", "taiko") or f["role"] == "jiutai"), \
            f["name"]        # the chorus's right arm takes up the fan
    assert (g.index["fue_Spine"], "rotation") in g.channels


def test_chorus_leans_into_its_chant_within_a_frame_of_each_phrase(built):
    """The jiutai's chant posture from the score's phrases (times summed here): every chorus
    figure's upper body (the Spine, which carries the chest) and head are turned from their rest
    pose at every key more than a frame inside a phrase, at rest at every key more than a frame
    outside them (the Spine: there, and where the right arm is at rest, not bowing to reach the
    fan: test_chorus_hand_takes_up_the_fan); in the middle of a phrase the chest is tipped towards the main stage (world
    -X: the chorus faces west) and the face lifted above the chest's own facing."""
    g, score = built["glb"], built["score"]
    phrases = _chorus_phrases(score)
    assert len(phrases) == 8, phrases
    chorus = [f for f in built["entry"]["figures"] if f["role"] == "jiutai"]
    inside = np.array([_sung(phrases, t, FRAME_S + 1e-6) for t in g.times])
    outside = np.array([not _sung(phrases, t, -FRAME_S - 1e-6) for t in g.times])
    assert inside.sum() > 1000 and outside.sum() > 1000
    for f in chorus:
        arm = np.array([_angle(q) for q in g.channels[(g.index[f"{f['node']}_RightArm"], "rotation")]])
        resting = outside & (arm < 1e-6)
        assert resting.sum() > 1000, resting.sum()
        for joint in ("Spine", "Head"):
            i = g.index[f"{f['node']}_{joint}"]
            assert g.g.nodes[i].rotation in (None, [0, 0, 0, 1])       # rest rotation: identity
            ang = np.array([_angle(q) for q in g.channels[(i, "rotation")]])
            assert ang[inside].min() > 1e-4, (f["name"], joint, ang[inside].min())
            rest = resting if joint == "Spine" else outside
            assert ang[rest].max() < 1e-6, (f["name"], joint, ang[rest].max())
        for t0, t1 in phrases:
            k = int(np.argmin(np.abs(g.times - 0.5 * (t0 + t1))))
            chest = g.world(g.index[f"{f['node']}_Chest"], k)[:3, :3]
            head = g.world(g.index[f"{f['node']}_Head"], k)[:3, :3]
            assert chest[0, 1] < -np.sin(0.03), (f["name"], t0, chest[0, 1])      # up axis towards -X
            lift = np.arcsin(head[1, 2]) - np.arcsin(chest[1, 2])                  # facing (+Z) pitched up
            assert lift > 0.05, (f["name"], t0, lift)


def test_chorus_holds_its_fan_upright_while_it_chants(built):
    """The fan lies closed before the knees at rest and stands upright while the chorus sings
    (JPARC, "Fans": taken up just before chanting, held vertically in the right hand to the left
    of the right knee, laid down at the end): one end on the floor, the other at the right hand,
    at every 10th key inside each phrase; flat on the floor at every 10th key more than 1.5 s
    away from any phrase."""
    g, p = built["glb"], built["params"]
    phrases = _chorus_phrases(built["score"])
    floor = p.floor_height_m
    for f in (f for f in built["entry"]["figures"] if f["role"] == "jiutai"):
        fan, hand = g.index[f"{f['node']}_Fan"], g.index[f"{f['node']}_RightHand"]
        for k in range(0, len(g.times), 10):
            t = g.times[k]
            m = g.world(fan, k)
            v = g.mesh_vertices(fan) @ m[:3, :3].T + m[:3, 3]
            assert v[:, 1].min() > floor - 1e-3, (f["name"], t)
            if _sung(phrases, t, 0.0):
                assert v[:, 1].min() < floor + 0.01 and np.ptp(v[:, 1]) > 0.25, (f["name"], t)
                top = v[np.argmax(v[:, 1])]
                assert np.linalg.norm(top - g.world(hand, k)[:3, 3]) < 0.06, (f["name"], t)
            elif not _sung(phrases, t, -1.5):
                assert np.ptp(v[:, 1]) < 0.02 and v[:, 1].max() < floor + 0.02, (f["name"], t)


def test_chorus_hand_takes_up_the_fan(built):
    """The right hand goes to the fan, takes it up and lays it down: at every key where the fan
    is off its place on the floor (its node away from its rest transform) the right hand's mesh
    (its node's vertices, world) touches the fan's box (the fan node's mesh's box in the fan
    node's frame, at that key): within 2 mm of it, its centre outside it; the fan on the floor
    and the hand more than 0.1 m from it at every key more than 1.5 s from a phrase, the arm
    at rest there; the arm above the boards throughout. (The fan leaves the floor with the hand
    on it: the hand went down to it.)"""
    g = built["glb"]
    phrases = _chorus_phrases(built["score"])
    gaps, lifted = [], 0
    for f in (f for f in built["entry"]["figures"] if f["role"] == "jiutai"):
        fan, hand = g.index[f"{f['node']}_Fan"], g.index[f"{f['node']}_RightHand"]
        arm = g.index[f"{f['node']}_RightArm"]
        vf, vh = g.mesh_vertices(fan), g.mesh_vertices(hand)
        lo, hi = vf.min(axis=0), vf.max(axis=0)
        rest = g.world(fan, 0)
        for k in range(0, len(g.times), 2):
            m, mh = g.world(fan, k), g.world(hand, k)
            local = ((vh @ mh[:3, :3].T + mh[:3, 3]) - m[:3, 3]) @ m[:3, :3]      # the hand in the fan's frame
            gap = np.linalg.norm(np.maximum(np.maximum(lo - local, local - hi), 0.0), axis=1).min()
            centre = local.mean(axis=0)
            moved = np.abs(m - rest).max() > 1e-6
            for part in ("RightArm", "RightForeArm", "RightHand"):      # the reaching arm stays above the boards
                i = g.index[f"{f['node']}_{part}"]
                mp = g.world(i, k)
                low = (g.mesh_vertices(i) @ mp[:3, :3].T + mp[:3, 3])[:, 1].min()
                assert low > built["params"].floor_height_m, (f["name"], part, g.times[k], low)
            if moved:
                lifted += 1
                gaps.append(gap)
                assert gap < 2e-3, (f["name"], g.times[k], gap)
                assert np.any((centre < lo) | (centre > hi)), (f["name"], g.times[k], centre)
            elif not _sung(phrases, g.times[k], -1.5):
                assert gap > 0.1, (f["name"], g.times[k], gap)
                assert _angle(g.channels[(arm, "rotation")][k]) < 1e-6, (f["name"], g.times[k])
    assert lifted > 500, lifted
    print(f"\nhand to fan while it is off the floor: {lifted} keys, gap max {max(gaps) * 1000:.2f} mm")


def test_the_body_check_finds_a_touch(built):
    """_bodies_meet, the check of test_no_figure_touches_...: a chorus figure's bodies moved
    5 cm into its neighbour's meet them; at the bind pose they do not."""
    g = built["glb"]
    a, b = _bodies(g, "jiutai_1", None), _bodies(g, "jiutai_2", None)
    assert not any(_bodies_meet(x, y) for x in a for y in b)
    gap = min(np.min(y["v"][:, 2]) for y in b) - max(np.max(x["v"][:, 2]) for x in a)   # the row runs along +Z
    shift = np.array([0.0, 0.0, gap + 0.05])
    moved = [{**x, "v": x["v"] + shift, "m": x["m"] + np.pad(shift[:, None], ((0, 1), (3, 0)))[:4],
              "obb": (x["obb"][0] + shift, x["obb"][1], x["obb"][2])} for x in a]
    assert any(_bodies_meet(x, y) for x in moved for y in b)


def test_bundle_entry_validates_and_a_broken_one_is_refused(built, tmp_path):
    part, entry = built["part"], built["entry"]
    mus.check_entry(part, entry, part / "bundle.json")
    bad = json.loads(json.dumps(entry))
    bad["figures"][3]["joints"][2] = "taiko_Elbow"
    with pytest.raises(InputError, match="taiko_Elbow"):
        mus.check_entry(part, bad, part / "bundle.json")
    bad = dict(entry, animation="dance")
    with pytest.raises(InputError, match="dance"):
        mus.check_entry(part, bad, part / "bundle.json")
    bad = dict(entry, duration_s=50.0)
    with pytest.raises(InputError, match="duration_s"):
        mus.check_entry(part, bad, part / "bundle.json")


def test_a_user_score_times_the_strokes(tmp_path):
    """A score.json in the bundle folder drives the clip: its length and its taiko strokes."""
    score = {"format": "takigi-score", "version": 1, "bars": 2, "grid": {"beats_per_bar": 8, "subdivision": 2},
             "tempo": [{"bar": 0, "bpm": 90}],
             "events": [{"instrument": "taiko", "stroke": "ten", "bar": 0, "beat": 2.5},
                        {"instrument": "taiko", "stroke": "tsuku", "bar": 1, "beat": 4.0}]}
    (tmp_path / "geometry").mkdir()
    (tmp_path / "score.json").write_text(json.dumps(score))
    entry = mus.bundle_musicians(tmp_path, StageParams())
    assert entry["score"] == "score.json" and entry["duration_s"] == pytest.approx(16 * 60 / 90)
    g = MusiciansGltf(tmp_path / entry["gltf"])
    for tk in _stroke_times(score, "taiko"):
        assert np.min(np.abs(g.times - tk)) < 1e-4
    (tmp_path / "score.json").write_text(json.dumps({**score, "tempo": []}))
    with pytest.raises(InputError, match="tempo"):
        mus.bundle_musicians(tmp_path, StageParams())


def test_scene_build_no_musicians_flag(monkeypatch, tmp_path):
    import takigi.scene.bundle as bundle
    from takigi.cli import main

    seen = []
    monkeypatch.setattr(bundle, "build_bundle", lambda out, opts, force=False: seen.append(opts) or out)
    assert main(["scene", "build", "-o", str(tmp_path / "b"), "--no-musicians", "-q"]) == 0
    assert main(["scene", "build", "-o", str(tmp_path / "b"), "-q"]) == 0
    assert [o.musicians for o in seen] == [False, True]


def test_a_too_narrow_jiutai_za_is_refused():
    p = StageParams()
    p.jiutai_width_m = 1.0
    with pytest.raises(InputError, match="jiutai_width_m"):
        mus.seat_layout(p)


def test_scene_build_score_flag_and_a_bad_score_fails_before_any_work(monkeypatch, tmp_path):
    import takigi.scene.bundle as bundle
    from takigi.cli import main

    seen = []
    monkeypatch.setattr(bundle, "build_bundle", lambda out, opts, force=False: seen.append(opts) or out)
    assert main(["scene", "build", "-o", str(tmp_path / "b"), "--score", "my.json", "-q"]) == 0
    assert seen[0].score == "my.json"
    monkeypatch.undo()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**default_score(), "events": [{"instrument": "biwa", "stroke": "x", "bar": 0,
                                                                "beat": 1.0}]}))
    with pytest.raises(InputError, match="biwa") as e:
        bundle.build_bundle(tmp_path / "out", bundle.BundleOptions(score=str(bad)))
    assert "bad.json" in str(e.value)
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.partial").exists()
