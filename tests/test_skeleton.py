"""Skeleton validation, the HHI-Assist definition, and the error type."""

import numpy as np
import pytest

from kinpred import KinpredError
from kinpred.skeleton import HHI_JOINT_NAMES, HHI_PARENTS, Skeleton, hhi_skeleton, is_hhi_skeleton


def test_hhi_tree_matches_the_paper():
    # Parents as listed in the HHI-Assist reference: Hips' children Spine, LeftUpLeg, RightUpLeg;
    # Spine1's children Neck, LeftShoulder, RightShoulder.
    name_parent = {n: (HHI_JOINT_NAMES[p] if p >= 0 else None) for n, p in zip(HHI_JOINT_NAMES, HHI_PARENTS)}
    assert len(HHI_JOINT_NAMES) == 21
    assert [n for n, p in name_parent.items() if p == "Hips"] == ["Spine", "LeftUpLeg", "RightUpLeg"]
    assert [n for n, p in name_parent.items() if p == "Spine1"] == ["Neck", "LeftShoulder", "RightShoulder"]
    assert name_parent["LeftHand"] == "LeftForeArm" and name_parent["RightToeBase"] == "RightFoot"


def test_hhi_skeleton_and_link_lengths():
    offsets = np.zeros((21, 3))
    offsets[1:, 1] = np.arange(1, 21) * 0.01
    skeleton = hhi_skeleton(offsets)
    assert is_hhi_skeleton(skeleton)
    np.testing.assert_allclose(skeleton.link_lengths(), np.arange(1, 21) * 0.01)
    assert skeleton.index("LeftArm") == 6
    assert skeleton.children(2) == [3, 5, 9]


@pytest.mark.parametrize("parents, orders", [
    ((-1, 1), ("ZXY", "ZXY")),     # parent after child
    ((0, 0), ("ZXY", "ZXY")),      # no root
    ((-1, 0), ("ZXY", "ABC")),     # unknown rotation order
])
def test_invalid_skeleton_is_rejected(parents, orders):
    with pytest.raises(KinpredError):
        Skeleton(("a", "b"), parents, np.zeros((2, 3)), orders)


def test_error_is_one_line_with_path_and_line():
    error = KinpredError("bad value 'x'\nmore", path="take.bvh", line=12)
    assert str(error) == "take.bvh:12: bad value 'x' more"
    assert str(KinpredError("no such option")) == "no such option"
