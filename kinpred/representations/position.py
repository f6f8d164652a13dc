"""The position representation (the paper's IDD): root translation + pelvis-relative joint positions."""

from __future__ import annotations

import torch

from kinpred.representations.base import Representation
from kinpred.skeleton.skeleton import AgentState


class PositionRepresentation(Representation):
    """Features per frame: root translation (3), then p_j - p_pelvis (3) for each non-pelvis joint j.

    dim = 3 J (63 for the 21-joint HHI skeleton). Link lengths are not enforced: decoded positions are the
    network's, and ``local_rotations`` is None.
    """

    name = "position"
    is_angle = False
    rotations = None
    joint_positions = False

    @property
    def token_slices(self) -> tuple[slice, ...]:
        return tuple(slice(3 * j, 3 * j + 3) for j in range(self.num_joints))

    def encode(self, state: AgentState) -> torch.Tensor:
        self._check_state(state)
        relative = state.positions[..., 1:, :] - state.positions[..., :1, :]
        return torch.cat((state.root_translation, relative.flatten(-2)), dim=-1)

    def decode(self, features: torch.Tensor, offsets: torch.Tensor) -> AgentState:
        self._check_features(features, offsets)
        root_translation = features[..., :3]
        pelvis = root_translation + offsets[..., None, 0, :]
        relative = features[..., 3:].unflatten(-1, (self.num_joints - 1, 3))
        positions = torch.cat((pelvis[..., None, :], pelvis[..., None, :] + relative), dim=-2)
        return AgentState(positions, root_translation, None, offsets)
