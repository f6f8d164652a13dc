"""From world-space targets to joint rotations: two-bone IK for legs and arms, aim frames, FK.

A pose is built in two steps: :func:`solve_body` sets pelvis, spine chain and legs (legs by two-bone IK
to ankle targets, so planted feet never slide), then :func:`with_arms` adds the arms by two-bone IK to
wrist targets. Arms do not move the trunk, so contact points on a body (:func:`body_point`) can be read
from the first step and handed to the partner's arms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.hhi import HHI_JOINT_NAMES, HHI_PARENTS
from kinpred.skeleton.rotations import axis_rotmat, euler_to_rotmat
from kinpred.skeleton.skeleton import Motion

from kinpred.data.synth.anthropometry import Subject

J = {name: index for index, name in enumerate(HHI_JOINT_NAMES)}
SPINE_CHAIN = ("Spine", "Spine1", "Neck", "Head")
# (upper joint, lower joint, end joint) per limb, left then right.
LEGS = (("LeftUpLeg", "LeftLeg", "LeftFoot"), ("RightUpLeg", "RightLeg", "RightFoot"))
ARMS = (("LeftArm", "LeftForeArm", "LeftHand"), ("RightArm", "RightForeArm", "RightHand"))
# Direction the middle joint points in the rest pose: knees forward, elbows backward.
KNEE_REST_POLE = np.array([0.0, 0.0, 1.0])
ELBOW_REST_POLE = np.array([0.0, 0.0, -1.0])
_FK = ForwardKinematics(HHI_PARENTS)


def rot_x(angle) -> np.ndarray:
    """(..., 3, 3) rotation about X by ``angle`` (...) radians (flexion of trunk and pelvis)."""
    return axis_rotmat(torch.tensor(np.asarray(angle, dtype=np.float64)), "X").numpy()


def rot_y(angle) -> np.ndarray:
    """(..., 3, 3) rotation about the vertical axis by ``angle`` (...) radians (heading)."""
    return axis_rotmat(torch.tensor(np.asarray(angle, dtype=np.float64)), "Y").numpy()


def rot_zxy(angles: np.ndarray) -> np.ndarray:
    """(..., 3, 3) from intrinsic ZXY Euler angles (..., 3) in radians (the BVH channel order)."""
    return euler_to_rotmat(torch.tensor(np.asarray(angles, dtype=np.float64)), "ZXY").numpy()


def normalize(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.maximum(np.linalg.norm(vectors, axis=-1, keepdims=True), 1e-9)


@dataclass
class BodyTargets:
    """What one agent's trunk and legs should do, per frame (world frame, meters, radians).

    pelvis_position: (F, 3) the Hips joint; pelvis_rotation: (F, 3, 3) its orientation.
    spine_angles: (F, 4, 3) ZXY Euler angles of Spine, Spine1, Neck, Head (X = flexion forward).
    ankles: (F, 2, 3) left/right ankle targets; foot_rotation: (F, 2, 3, 3) global foot orientation.
    knee_poles: (F, 2, 3) world direction each knee should point to.
    """

    pelvis_position: np.ndarray
    pelvis_rotation: np.ndarray
    spine_angles: np.ndarray
    ankles: np.ndarray
    foot_rotation: np.ndarray
    knee_poles: np.ndarray


@dataclass
class Pose:
    """A solved agent: local rotations (F, 21, 3, 3), global rotations (F, 21, 3, 3), positions (F, 21, 3)."""

    subject: Subject
    root_translation: np.ndarray
    local_rotations: np.ndarray
    global_rotations: np.ndarray
    positions: np.ndarray

    def motion(self, fps: float) -> Motion:
        return Motion(self.subject.skeleton, self.root_translation.copy(), self.local_rotations.copy(), fps)


def forward(subject: Subject, local_rotations: np.ndarray, root_translation: np.ndarray) -> Pose:
    """Run the project's FK on (F, 21, 3, 3) local rotations and (F, 3) root translation."""
    rotations, positions = _FK.transforms(torch.from_numpy(local_rotations),
                                          torch.from_numpy(subject.offsets),
                                          torch.from_numpy(root_translation))
    return Pose(subject, root_translation, local_rotations, rotations.numpy(), positions.numpy())


def two_bone_ik(root: np.ndarray, target: np.ndarray, upper: float, lower: float, pole: np.ndarray,
                max_bend_deg: float = 160.0) -> tuple[np.ndarray, np.ndarray]:
    """Middle and end joint positions (..., 3) of a two-bone chain from ``root`` towards ``target``.

    The chain bends in the plane of (target - root) and ``pole`` (..., 3), the middle joint on the pole's
    side. A target out of reach is approached along the same line: the chain stops at 99.9% extension,
    or at ``max_bend_deg`` of flexion of the middle joint (elbows and knees do not fold further).
    """
    reach = target - root
    distance = np.linalg.norm(reach, axis=-1, keepdims=True)
    along = normalize(reach)
    shortest = np.sqrt(upper ** 2 + lower ** 2 + 2.0 * upper * lower * np.cos(np.deg2rad(max_bend_deg)))
    distance = np.clip(distance, shortest, 0.999 * (upper + lower))
    side = normalize(pole - np.sum(pole * along, axis=-1, keepdims=True) * along)
    cos_root = (upper ** 2 + distance ** 2 - lower ** 2) / (2.0 * upper * distance)
    sin_root = np.sqrt(np.clip(1.0 - cos_root ** 2, 0.0, 1.0))
    middle = root + upper * (cos_root * along + sin_root * side)
    return middle, root + distance * along


def aim_rotation(direction: np.ndarray, normal: np.ndarray, rest_direction: np.ndarray,
                 rest_normal: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation taking ``rest_direction`` (3,) to ``direction`` (..., 3) and ``rest_normal`` (3,)
    to ``normal`` (..., 3); each normal must be orthogonal to its direction (a limb's bending axis)."""

    def frame(d, n):
        d, n = normalize(d), normalize(n)
        return np.stack([d, np.cross(n, d), n], axis=-1)

    return frame(direction, normal) @ np.swapaxes(frame(rest_direction, rest_normal), -1, -2)


def _solve_limb(pose: Pose, chain: tuple[str, str, str], target: np.ndarray, pole: np.ndarray,
                rest_pole: np.ndarray) -> None:
    """Set the local rotations of a limb's upper and lower joints in ``pose`` (in place, rotations only).

    Both bones turn about the same bending axis (the normal of the plane of target and pole), so the
    middle joint (knee, elbow) is a hinge and its rotation is the bend alone.
    """
    upper, lower, end = (J[name] for name in chain)
    offsets = pose.subject.offsets
    root = pose.positions[:, upper]
    middle, tip = two_bone_ik(root, target, float(np.linalg.norm(offsets[lower])),
                              float(np.linalg.norm(offsets[end])), pole)
    normal = np.cross(tip - root, pole)
    rest_normal = np.cross(offsets[lower], rest_pole)
    upper_global = aim_rotation(middle - root, normal, offsets[lower], rest_normal)
    lower_global = aim_rotation(tip - middle, normal, offsets[end], rest_normal)
    parent_global = pose.global_rotations[:, HHI_PARENTS[upper]]
    pose.local_rotations[:, upper] = np.swapaxes(parent_global, -1, -2) @ upper_global
    pose.local_rotations[:, lower] = np.swapaxes(upper_global, -1, -2) @ lower_global


def solve_body(subject: Subject, body: BodyTargets) -> Pose:
    """Pose with pelvis, spine chain and legs set from ``body``; arms still in the rest T-pose."""
    frames = body.pelvis_position.shape[0]
    local = np.tile(np.eye(3), (frames, len(HHI_JOINT_NAMES), 1, 1))
    local[:, 0] = body.pelvis_rotation
    for index, name in enumerate(SPINE_CHAIN):
        local[:, J[name]] = rot_zxy(body.spine_angles[:, index])
    root_translation = body.pelvis_position - subject.offsets[0]
    pose = forward(subject, local, root_translation)
    for side, chain in enumerate(LEGS):
        _solve_limb(pose, chain, body.ankles[:, side], body.knee_poles[:, side], KNEE_REST_POLE)
    pose = forward(subject, local, root_translation)
    for side, chain in enumerate(LEGS):
        shank = pose.global_rotations[:, J[chain[1]]]
        local[:, J[chain[2]]] = np.swapaxes(shank, -1, -2) @ body.foot_rotation[:, side]
    return forward(subject, local, root_translation)


def with_arms(pose: Pose, wrists: np.ndarray, elbow_poles: np.ndarray,
              wrist_angles: np.ndarray | None = None) -> Pose:
    """``pose`` with both arms reaching the wrist targets (F, 2, 3); elbows towards ``elbow_poles`` (F, 2, 3).

    wrist_angles: optional (F, 2, 3) ZXY Euler angles of the hands relative to the forearms.
    """
    local = pose.local_rotations.copy()
    arm_pose = Pose(pose.subject, pose.root_translation, local, pose.global_rotations, pose.positions)
    for side, chain in enumerate(ARMS):
        _solve_limb(arm_pose, chain, wrists[:, side], elbow_poles[:, side], ELBOW_REST_POLE)
        if wrist_angles is not None:
            local[:, J[chain[2]]] = rot_zxy(wrist_angles[:, side])
    return forward(pose.subject, local, pose.root_translation)


def body_point(pose: Pose, joint: str, local_offset) -> np.ndarray:
    """(F, 3) world position of a point fixed in ``joint``'s frame at ``local_offset`` (3,) meters."""
    index = J[joint]
    return pose.positions[:, index] + pose.global_rotations[:, index] @ np.asarray(local_offset, dtype=np.float64)


def fit_pelvis_to_feet(subject: Subject, body: BodyTargets, max_extension: float = 0.985) -> BodyTargets:
    """``body`` with the pelvis lowered where a leg could not reach its ankle target (planted feet stay put).

    The hip joint of each leg must lie within ``max_extension`` of the leg's length from its ankle.
    """
    local = np.tile(np.eye(3), (body.pelvis_position.shape[0], len(HHI_JOINT_NAMES), 1, 1))
    local[:, 0] = body.pelvis_rotation
    pose = forward(subject, local, body.pelvis_position - subject.offsets[0])
    drop = np.zeros(body.pelvis_position.shape[0])
    for side, (upper, lower, end) in enumerate(LEGS):
        length = max_extension * (subject.length(lower) + subject.length(end))
        hip = pose.positions[:, J[upper]]
        horizontal = np.linalg.norm((hip - body.ankles[:, side])[:, [0, 2]], axis=-1)
        highest = body.ankles[:, side, 1] + np.sqrt(np.clip(length ** 2 - horizontal ** 2, 0.0, None))
        drop = np.maximum(drop, hip[:, 1] - highest)
    pelvis = body.pelvis_position.copy()
    pelvis[:, 1] -= drop
    return BodyTargets(pelvis, body.pelvis_rotation, body.spine_angles, body.ankles, body.foot_rotation,
                       body.knee_poles)


def moved(motion: Motion, yaw: float, translation: np.ndarray) -> Motion:
    """``motion`` turned by ``yaw`` radians about the vertical through the origin, then shifted (3,) meters."""
    turn = rot_y(yaw)
    root_offset = motion.skeleton.offsets[0]
    rotations = motion.local_rotations.copy()
    rotations[:, 0] = turn @ rotations[:, 0]
    root = (motion.root_translation + root_offset) @ turn.T + translation - root_offset
    return Motion(motion.skeleton, root, rotations, motion.fps)
