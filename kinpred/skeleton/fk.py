"""Differentiable batched forward kinematics: the FK that models, losses and evaluation use.

Joints at the same depth of the tree are processed together, so a 21-joint human costs 7 batched
matrix products instead of 21.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


class ForwardKinematics:
    """Forward kinematics of a fixed tree, built once from its parent indices, then called on batches.

    p_root = root_translation + offsets[0];  R_root = local_rotations[0]
    R_j = R_parent @ local_rotations[j];     p_j = p_parent + R_parent @ offsets[j]
    """

    def __init__(self, parents: Sequence[int]):
        self.parents = tuple(int(p) for p in parents)
        depth = [0] * len(self.parents)
        for joint, parent in enumerate(self.parents[1:], start=1):
            depth[joint] = depth[parent] + 1
        levels = [[j for j in range(len(self.parents)) if depth[j] == d] for d in range(max(depth) + 1)]
        # A joint's parent is always in the previous level: keep its index within that level.
        self._levels = [(level, [levels[d - 1].index(self.parents[j]) for j in level]) if d else (level, [])
                        for d, level in enumerate(levels)]
        order = [j for level in levels for j in level]
        self._unsort = [order.index(j) for j in range(len(order))]
        self._device_indices: dict[torch.device, list] = {}

    @property
    def num_joints(self) -> int:
        return len(self.parents)

    def _indices(self, device: torch.device) -> list:
        if device not in self._device_indices:
            as_tensor = lambda ix: torch.tensor(ix, dtype=torch.long, device=device)  # noqa: E731
            self._device_indices[device] = [
                [(as_tensor(joints), as_tensor(parents)) for joints, parents in self._levels],
                as_tensor(self._unsort)]
        return self._device_indices[device]

    def transforms(self, local_rotations: torch.Tensor, offsets: torch.Tensor,
                   root_translation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Global joint rotations (..., J, 3, 3) and positions (..., J, 3).

        local_rotations: (..., J, 3, 3); offsets: (..., J, 3), broadcastable (e.g. (J, 3) or (B, 1, J, 3));
        root_translation: (..., 3).
        """
        levels, unsort = self._indices(local_rotations.device)
        root = levels[0][0]
        rotations = [local_rotations.index_select(-3, root)]
        positions = [(root_translation + offsets[..., 0, :])[..., None, :]]
        for joints, parents in levels[1:]:
            parent_rot = rotations[-1].index_select(-3, parents)
            parent_pos = positions[-1].index_select(-2, parents)
            offset = offsets.index_select(-2, joints)
            rotations.append(parent_rot @ local_rotations.index_select(-3, joints))
            positions.append(parent_pos + (parent_rot @ offset[..., None])[..., 0])
        batch = torch.broadcast_shapes(local_rotations.shape[:-3], offsets.shape[:-2],
                                       root_translation.shape[:-1])
        rotations = torch.cat([r.expand(*batch, *r.shape[-3:]) for r in rotations], dim=-3)
        positions = torch.cat([p.expand(*batch, *p.shape[-2:]) for p in positions], dim=-2)
        return rotations.index_select(-3, unsort), positions.index_select(-2, unsort)

    def positions(self, local_rotations: torch.Tensor, offsets: torch.Tensor,
                  root_translation: torch.Tensor) -> torch.Tensor:
        """Joint positions (..., J, 3); arguments as in :meth:`transforms`."""
        return self.transforms(local_rotations, offsets, root_translation)[1]

    def local_rotations(self, global_rotations: torch.Tensor) -> torch.Tensor:
        """Local rotations (..., J, 3, 3) from global ones (..., J, 3, 3), :meth:`transforms`' inverse:
        R_local_j = R_parentᵀ R_j (the root's unchanged)."""
        parents = global_rotations.new_tensor(self.parents[1:], dtype=torch.long)
        parent = global_rotations.index_select(-3, parents)
        children = global_rotations[..., 1:, :, :]
        return torch.cat([global_rotations[..., :1, :, :], parent.transpose(-1, -2) @ children], dim=-3)


def fk_positions(parents: Sequence[int], local_rotations: torch.Tensor, offsets: torch.Tensor,
                 root_translation: torch.Tensor) -> torch.Tensor:
    """One-off FK: joint positions (..., J, 3). Build a :class:`ForwardKinematics` for repeated calls."""
    return ForwardKinematics(parents).positions(local_rotations, offsets, root_translation)
