"""Rigid transforms of agent states and the canonical pair frame.

The canonical frame of a window: origin on the floor (y = 0) under the first agent's pelvis (HHI-Assist: the
caregiver's) at one frame (the last observed one), axes turned about Y so that that pelvis faces +z. Every agent
is expressed in it, so their relative placement is kept while the absolute one is factored out.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from kinpred.errors import KinpredError
from kinpred.skeleton.rotations import rotation_about_y
from kinpred.skeleton.skeleton import AgentState

# Below this horizontal length the pelvis' forward axis is (nearly) vertical and has no usable heading.
_MIN_HEADING_NORM = 1e-6


@dataclass(frozen=True)
class RigidTransform:
    """x -> rotation @ x + translation, batched.

    rotation: (..., 3, 3); translation: (..., 3). Applied to a state with positions (..., T, J, 3), the
    transform's batch dims must broadcast against the state's (before T); e.g. a transform for (B,)
    windows applies to (B, N) samples as ``RigidTransform(t.rotation[:, None], t.translation[:, None])``.
    """

    rotation: torch.Tensor
    translation: torch.Tensor

    def apply_points(self, points: torch.Tensor) -> torch.Tensor:
        """Transform points (..., 3) whose batch dims broadcast against the transform's."""
        return (self.rotation @ points[..., None])[..., 0] + self.translation

    def apply(self, state: AgentState) -> AgentState:
        """The state seen in the new frame: positions, root translation and root rotation change;
        the other joints' local rotations and the offsets do not.

        The root translation keeps positions[..., 0, :] = root_translation + offsets[..., 0, :].
        """
        per_frame = RigidTransform(self.rotation[..., None, :, :], self.translation[..., None, :])
        per_joint = RigidTransform(self.rotation[..., None, None, :, :], self.translation[..., None, None, :])
        positions = per_joint.apply_points(state.positions)
        root_offset = state.offsets[..., None, 0, :]
        root_translation = per_frame.apply_points(state.root_translation + root_offset) - root_offset
        rotations = state.local_rotations
        if rotations is not None:
            root = per_frame.rotation @ rotations[..., 0, :, :]
            rotations = torch.cat((root[..., None, :, :], rotations[..., 1:, :, :]), dim=-3)
        return AgentState(positions, root_translation, rotations, state.offsets)

    def inverse(self) -> "RigidTransform":
        rotation = self.rotation.transpose(-1, -2)
        return RigidTransform(rotation, -(rotation @ self.translation[..., None])[..., 0])


def heading_yaw(root_rotations: torch.Tensor) -> torch.Tensor:
    """Heading (...) in radians of root rotations (..., 3, 3) about the vertical Y axis.

    "Forward" of a Y-up BVH skeleton is its local +z: the yaw is atan2(f_x, f_z) of the forward axis
    f = R e_z projected on the floor (equal to the first angle of an intrinsic YXZ decomposition).
    Where f is vertical (a pelvis pitched by 90 degrees), the lateral axis R e_x turned to
    (R e_x) × e_y, horizontal in that case, gives the heading instead.
    """
    forward_x, forward_z = root_rotations[..., 0, 2], root_rotations[..., 2, 2]
    # (R e_x) × e_y = (-(R e_x)_z, 0, (R e_x)_x)
    lateral_x, lateral_z = -root_rotations[..., 2, 0], root_rotations[..., 0, 0]
    vertical = torch.hypot(forward_x, forward_z) < _MIN_HEADING_NORM
    return torch.atan2(torch.where(vertical, lateral_x, forward_x), torch.where(vertical, lateral_z, forward_z))


def canonical_transform(anchor: AgentState, frame: int) -> RigidTransform:
    """World -> canonical frame of the agent ``anchor`` (a window's first) at ``frame`` (an index along T).

    Rotation (..., 3, 3) = Ry(-yaw of the anchor's pelvis); translation (..., 3) moves the floor point under
    that pelvis to the origin (y is kept, so the floor stays at y = 0).
    """
    frames = anchor.positions.shape[-3]
    if not -frames <= frame < frames:
        raise KinpredError(f"canonical frame index {frame} is outside the window of {frames} frames")
    if anchor.local_rotations is None:
        raise KinpredError("canonical frame needs the first agent's root rotation; this state has positions only")
    rotation = rotation_about_y(-heading_yaw(anchor.local_rotations[..., frame, 0, :, :]))
    floor_point = anchor.positions[..., frame, 0, :] * anchor.positions.new_tensor((1.0, 0.0, 1.0))
    return RigidTransform(rotation, -(rotation @ floor_point[..., None])[..., 0])


def relative_placement(anchor: AgentState, their_anchor: AgentState, frame: int) -> RigidTransform:
    """The rigid move (a turn about the vertical and a shift, batched as the anchors) that puts what stood
    relative to ``their_anchor`` at ``frame`` where it stands relative to ``anchor``: the two anchors' canonical
    frames (:func:`canonical_transform`) made one, x -> R_aᵀ (R_b x + t_b - t_a)."""
    ours, theirs = canonical_transform(anchor, frame), canonical_transform(their_anchor, frame)
    back = ours.rotation.transpose(-1, -2)
    return RigidTransform(back @ theirs.rotation, (back @ (theirs.translation - ours.translation)[..., None])[..., 0])
