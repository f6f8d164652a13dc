"""Skeletons, rotations, BVH I/O, URDF and forward kinematics."""

from kinpred.skeleton.fk import ForwardKinematics, fk_positions
from kinpred.skeleton.hhi import HHI_JOINT_NAMES, HHI_PARENTS, hhi_skeleton, is_hhi_skeleton
from kinpred.skeleton.skeleton import AgentState, Motion, Skeleton

__all__ = ["AgentState", "ForwardKinematics", "HHI_JOINT_NAMES", "HHI_PARENTS", "Motion", "Skeleton",
           "fk_positions", "hhi_skeleton", "is_hhi_skeleton"]
