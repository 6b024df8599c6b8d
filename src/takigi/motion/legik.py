"""Two-bone leg inverse kinematics on the bundle skeleton (hip - knee - ankle).

Given the hip joint's world position, the ankle's target and a pole direction (where the
knee points: forward over the toes), the knee lies in the plane of hip, ankle and pole at
the angle the law of cosines gives for thigh length a, shin length b and hip-ankle
distance c: cos(alpha) = (a^2 + c^2 - b^2) / (2 a c) (the standard analytic two-bone
solution; e.g. Kulpa & Multon 2005, "Fast inverse kinematics and kinetics solver for human-
like figures"). A target beyond reach is pulled in to `max_reach` of a + b, so the knee
never locks straight. Each bone's world rotation is the rotation taking its bind frame
(bone direction, the knee's hinge axis) to its new frame, so the leg does not twist.
"""

from __future__ import annotations

import numpy as np

from takigi.motion import quat

MAX_REACH = 0.995   # of thigh + shin


def _normalize(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n < 1e-12, 1.0, n)


def frame(direction, hinge):
    """(..., 3, 3) orthonormal frames whose columns are (hinge', direction, hinge' x direction),
    hinge' = hinge made orthogonal to direction."""
    u = _normalize(direction)
    h = _normalize(hinge - np.sum(hinge * u, axis=-1, keepdims=True) * u)
    return np.stack([h, u, np.cross(h, u)], axis=-1)


def matrix_to_quat(m):
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (x, y, z, w), Shepperd's
    method (the largest of the four squared components picks the branch)."""
    m = np.asarray(m, dtype=float)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    k = np.argmax(cand, axis=-1)
    q = np.empty(m.shape[:-2] + (4,))
    # w largest
    s = np.sqrt(np.maximum(1.0 + tr, 1e-12)) * 2
    qw = np.stack([(m[..., 2, 1] - m[..., 1, 2]) / s, (m[..., 0, 2] - m[..., 2, 0]) / s,
                   (m[..., 1, 0] - m[..., 0, 1]) / s, 0.25 * s], axis=-1)
    s = np.sqrt(np.maximum(1.0 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], 1e-12)) * 2
    qx = np.stack([0.25 * s, (m[..., 0, 1] + m[..., 1, 0]) / s, (m[..., 0, 2] + m[..., 2, 0]) / s,
                   (m[..., 2, 1] - m[..., 1, 2]) / s], axis=-1)
    s = np.sqrt(np.maximum(1.0 + m[..., 1, 1] - m[..., 0, 0] - m[..., 2, 2], 1e-12)) * 2
    qy = np.stack([(m[..., 0, 1] + m[..., 1, 0]) / s, 0.25 * s, (m[..., 1, 2] + m[..., 2, 1]) / s,
                   (m[..., 0, 2] - m[..., 2, 0]) / s], axis=-1)
    s = np.sqrt(np.maximum(1.0 + m[..., 2, 2] - m[..., 0, 0] - m[..., 1, 1], 1e-12)) * 2
    qz = np.stack([(m[..., 0, 2] + m[..., 2, 0]) / s, (m[..., 1, 2] + m[..., 2, 1]) / s, 0.25 * s,
                   (m[..., 1, 0] - m[..., 0, 1]) / s], axis=-1)
    for i, c in enumerate((qw, qx, qy, qz)):
        q = np.where((k == i)[..., None], c, q) if i else c.copy()
    return quat.normalize(q)


def joint_positions(root, target, pole, a, b, reach, min_gap=1e-6):
    """The middle joint and the reached end of a two-bone chain (bones a, b) from `root`
    towards `target` (..., 3), the middle joint in the plane of root, target and `pole` on the
    pole's side, by the law of cosines (module docstring); the distance is clipped to
    [|a - b| + min_gap, reach]. Returns (middle, end, u the unit root->target direction, the
    pole made orthogonal to u)."""
    root = np.asarray(root, float)
    c_vec = np.asarray(target, float) - root
    c = np.linalg.norm(c_vec, axis=-1, keepdims=True)
    c_cl = np.clip(c, abs(a - b) + min_gap, reach)
    u = c_vec / np.where(c < 1e-12, 1.0, c)
    end = root + u * c_cl
    p = np.asarray(pole, float)
    p = _normalize(p - np.sum(p * u, axis=-1, keepdims=True) * u)
    cos_a = np.clip((a ** 2 + c_cl ** 2 - b ** 2) / (2 * a * c_cl), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a ** 2)
    return root + a * (cos_a * u + sin_a * p), end, u, p


def two_bone(hip, target, pole, thigh, shin, bind_thigh, bind_shin, bind_hinge, max_reach=MAX_REACH):
    """World rotations (..., 4) of the thigh and the shin, and the reached ankle position.

    hip, target, pole (..., 3): hip joint, wanted ankle, the direction the knee should
    point; thigh, shin: bone lengths; bind_thigh, bind_shin (3,): the bones' bind
    directions (hip->knee, knee->ankle) with identity rest rotations; bind_hinge (3,): the
    knee's hinge axis at bind (the performer's +X)."""
    hip = np.asarray(hip, float)
    knee, ankle, u, p = joint_positions(hip, target, pole, thigh, shin, max_reach * (thigh + shin))
    hinge = np.cross(p, u)          # the knee bends about this axis (towards -u x p)
    # bind frames: make the bind hinge consistent with the same construction
    f_thigh0 = frame(np.asarray(bind_thigh, float), np.asarray(bind_hinge, float))
    f_shin0 = frame(np.asarray(bind_shin, float), np.asarray(bind_hinge, float))
    f_thigh = frame(knee - hip, hinge)
    f_shin = frame(ankle - knee, hinge)
    r_thigh = matrix_to_quat(f_thigh @ np.swapaxes(f_thigh0, -1, -2))
    r_shin = matrix_to_quat(f_shin @ np.swapaxes(f_shin0, -1, -2))
    return r_thigh, r_shin, ankle
