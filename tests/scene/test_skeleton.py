"""The performer's joints: hierarchy, and the documented CMU BVH names exist in the real files."""

import re
from pathlib import Path

import numpy as np
import pytest

from takigi.scene import skeleton as sk

BVH = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "cmu-mocap-bvh"


def test_parents_come_before_children_and_bones_have_length():
    seen = set()
    for name, parent, _ in sk.JOINTS:
        assert parent is None or parent in seen
        seen.add(name)
        if parent:
            assert np.linalg.norm(sk.POSITIONS[name] - sk.POSITIONS[parent]) > 0.02
    assert len(seen) == len(sk.JOINT_NAMES) == 22
    # mirror symmetry of the kamae
    for n in sk.JOINT_NAMES:
        if n.startswith("Left"):
            m = sk.POSITIONS[n.replace("Left", "Right")]
            assert np.allclose(m, sk.POSITIONS[n] * [-1, 1, 1])


@pytest.mark.parametrize("style,pattern", [(0, "cmu_131_*.bvh"), (1, "cmu_6*_*.bvh")])
def test_cmu_names_exist_in_the_shared_bvh(style, pattern):
    files = sorted(BVH.glob(pattern))
    if not files:
        pytest.skip("shared/data/cmu-mocap-bvh not present")
    names = set(re.findall(r"(?:ROOT|JOINT)\s+(\S+)", files[0].read_text()))
    for joint, cmu in sk.CMU_NAMES.items():
        if cmu[style] != "-":
            assert cmu[style] in names, (joint, cmu[style], files[0].name)


def test_skin_weights_are_normalised_and_local():
    pts = np.array([sk.POSITIONS["LeftHand"] + [0, 0, 0.02], sk.POSITIONS["Head"] + [0, 0.05, 0]])
    j, w = sk.skin_weights(pts)
    assert np.allclose(w.sum(axis=1), 1.0)
    assert sk.JOINT_NAMES[j[0, 0]] == "LeftHand" and sk.JOINT_NAMES[j[1, 0]] == "Head"
    j, w = sk.skin_weights(pts, only=["Head"])
    assert np.all(j[:, 0] == sk.JOINT_NAMES.index("Head")) and np.allclose(w[:, 0], 1.0)
