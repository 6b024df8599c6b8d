"""The performer's skeleton in the kamae posture, and skin weights.

Joint names follow the common humanoid convention (Mixamo / CMU-converted BVH: Hips,
Spine, LeftArm, LeftForeArm, ...), so a motion capture (paper section 5: forward
kinematics from root to leaves) retargets by name. docs/scene.md lists the joints with
the CMU BVH names of both naming styles in /work/shared/data/cmu-mocap-bvh that map onto
them (`CMU_NAMES`).

Bind pose = kamae (the Noh standing posture): knees slightly bent (hips lowered),
torso upright and slightly forward, arms rounded in an oval in front, hands at hip
height. Rest rotations are identity (joint axes = performer axes); the performer faces
+Z, its left hand side is +X. Positions are metres above the feet (performer frame).
"""

from __future__ import annotations

import numpy as np

# (name, parent, position in the performer frame, metres). Proportions of a ~1.65 m adult
# (segment lengths: thigh 0.41, shin 0.40, upper arm 0.33, forearm 0.28); the hips are
# lowered ~5 cm from standing by the knee bend (assumption, kamae photographs).
_HALF = [
    ("Hips", None, (0.0, 0.90, 0.0)),
    ("Spine", "Hips", (0.0, 1.02, -0.01)),
    ("Spine1", "Spine", (0.0, 1.16, 0.0)),
    ("Spine2", "Spine1", (0.0, 1.28, 0.01)),
    ("Neck", "Spine2", (0.0, 1.42, 0.02)),
    ("Head", "Neck", (0.0, 1.52, 0.03)),
    ("LeftShoulder", "Spine2", (0.04, 1.38, 0.01)),
    ("LeftArm", "LeftShoulder", (0.18, 1.36, 0.0)),
    ("LeftForeArm", "LeftArm", (0.40, 1.12, 0.04)),
    ("LeftHand", "LeftForeArm", (0.30, 0.99, 0.26)),
    ("LeftUpLeg", "Hips", (0.09, 0.87, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.10, 0.47, 0.07)),
    ("LeftFoot", "LeftLeg", (0.10, 0.08, -0.01)),
    ("LeftToeBase", "LeftFoot", (0.11, 0.02, 0.12)),
]


def _mirror(name: str) -> str:
    return name.replace("Left", "Right") if name.startswith("Left") else name


JOINTS: list[tuple[str, str | None, tuple[float, float, float]]] = []
for _n, _p, _pos in _HALF:
    JOINTS.append((_n, _p, _pos))
for _n, _p, _pos in _HALF:
    if _n.startswith("Left"):
        JOINTS.append((_mirror(_n), _mirror(_p), (-_pos[0], _pos[1], _pos[2])))

JOINT_NAMES = [j[0] for j in JOINTS]
POSITIONS = {n: np.array(p, dtype=np.float64) for n, _, p in JOINTS}
PARENTS = {n: p for n, p, _ in JOINTS}

# Ends of the leaf bones (for skinning distances): beyond the last joint.
LEAF_TIPS = {"Head": (0.0, 1.70, 0.04), "LeftHand": (0.27, 0.95, 0.36), "RightHand": (-0.27, 0.95, 0.36),
             "LeftToeBase": (0.11, 0.02, 0.20), "RightToeBase": (-0.11, 0.02, 0.20)}

# The names of the two CMU BVH styles in shared/data that correspond (for retargeting).
CMU_NAMES = {
    "Hips": ("Hips", "hip"), "Spine": ("lowerback", "abdomen"), "Spine1": ("Chest", "chest"),
    "Spine2": ("Chest2", "chest"), "Neck": ("Neck", "neck"), "Head": ("Head", "head"),
    "LeftShoulder": ("LeftCollar", "lCollar"), "LeftArm": ("LeftShoulder", "lShldr"),
    "LeftForeArm": ("LeftElbow", "lForeArm"), "LeftHand": ("LeftWrist", "lHand"),
    "LeftUpLeg": ("LeftHip", "lThigh"), "LeftLeg": ("LeftKnee", "lShin"),
    "LeftFoot": ("LeftAnkle", "lFoot"), "LeftToeBase": ("LeftToe", "-"),
}
for _k, _v in list(CMU_NAMES.items()):
    if _k.startswith("Left"):
        CMU_NAMES[_mirror(_k)] = (_v[0].replace("Left", "Right"), ("r" + _v[1][1:]) if _v[1] != "-" else "-")


def bones() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(driving joint, segment start, segment end): each bone is moved by its parent end's joint."""
    out = []
    children = {n: [c for c, p in PARENTS.items() if p == n] for n in JOINT_NAMES}
    for n in JOINT_NAMES:
        for c in children[n]:
            if n == "Spine2" and c.endswith("Shoulder"):
                continue   # the clavicle bone is driven by the Shoulder joint itself
            out.append((n, POSITIONS[n], POSITIONS[c]))
        if n in LEAF_TIPS:
            out.append((n, POSITIONS[n], np.array(LEAF_TIPS[n])))
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def skin_weights(positions: np.ndarray, only: list[str] | None = None, falloff: float = 4.0):
    """JOINTS_0 / WEIGHTS_0 for vertices: inverse-distance (power `falloff`) to the bones,
    the 4 strongest kept and normalised. `only` restricts the candidate joints
    (e.g. ["Head"] binds rigidly). Approximation: no heat diffusion / geodesic weights."""
    cand = [(j, a, b) for j, a, b in bones() if only is None or j in only]
    if not cand and only:
        cand = [(only[0], POSITIONS[only[0]], POSITIONS[only[0]] + 1e-3)]
    d = np.stack([_segment_distance(positions.astype(np.float64), a, b) for _, a, b in cand], axis=1)
    w = 1.0 / (d + 0.01) ** falloff
    # several bones may be driven by the same joint: sum per joint
    names = sorted({j for j, _, _ in cand}, key=JOINT_NAMES.index)
    per_joint = np.zeros((len(positions), len(names)))
    for k, (j, _, _) in enumerate(cand):
        per_joint[:, names.index(j)] += w[:, k]
    order = np.argsort(-per_joint, axis=1)[:, :4]
    top = np.take_along_axis(per_joint, order, axis=1)
    if top.shape[1] < 4:
        pad = 4 - top.shape[1]
        top = np.pad(top, ((0, 0), (0, pad)))
        order = np.pad(order, ((0, 0), (0, pad)))
    top = top / top.sum(axis=1, keepdims=True)
    joints = np.array([JOINT_NAMES.index(names[i]) for i in range(len(names))])[order]
    joints[top == 0] = 0
    return joints.astype(np.uint16), top.astype(np.float32)


def inverse_bind_matrices() -> np.ndarray:
    """(J, 4, 4): the inverse of each joint's bind transform (a pure translation) in the
    performer frame (glTF skin spec: mesh space -> joint space)."""
    out = np.zeros((len(JOINT_NAMES), 4, 4))
    for i, n in enumerate(JOINT_NAMES):
        out[i] = np.eye(4)
        out[i, :3, 3] = -POSITIONS[n]
    return out


def local_translation(name: str) -> np.ndarray:
    """A joint's rest translation relative to its parent (the bone offset)."""
    parent = PARENTS[name]
    return POSITIONS[name] - (POSITIONS[parent] if parent else 0.0)
