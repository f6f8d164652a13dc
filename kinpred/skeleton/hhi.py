"""The 21-joint OptiTrack Motive skeleton of HHI-Assist: joint order, tree and channel orders."""

from __future__ import annotations

import numpy as np

from kinpred.skeleton.skeleton import Skeleton

HHI_JOINT_NAMES: tuple[str, ...] = (
    "Hips", "Spine", "Spine1", "Neck", "Head",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
)
HHI_PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3,
    2, 5, 6, 7,
    2, 9, 10, 11,
    0, 13, 14, 15,
    0, 17, 18, 19,
)
# Joints whose BVH block ends in an End Site.
HHI_END_SITE_JOINTS: tuple[int, ...] = (4, 8, 12, 16, 20)
HHI_CHANNEL_ORDER = "ZXY"
HHI_FPS = 120.0


def hhi_skeleton(offsets: np.ndarray, end_sites: dict[int, np.ndarray] | None = None) -> Skeleton:
    """The HHI-Assist skeleton with one subject's offsets (21, 3) in meters."""
    return Skeleton(HHI_JOINT_NAMES, HHI_PARENTS, np.asarray(offsets, dtype=np.float64),
                    (HHI_CHANNEL_ORDER,) * len(HHI_JOINT_NAMES), dict(end_sites or {}))


def is_hhi_skeleton(skeleton: Skeleton) -> bool:
    """True if ``skeleton`` has the HHI-Assist joint names and tree (offsets may be anyone's)."""
    return skeleton.names == HHI_JOINT_NAMES and skeleton.parents == HHI_PARENTS
