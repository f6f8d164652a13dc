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

    def _level_rotations(self, local_rotations: torch.Tensor) -> list[torch.Tensor]:
        """Global rotations level by level: one (..., joints of the level, 3, 3) per depth of the tree."""
        levels, _ = self._indices(local_rotations.device)
        rotations = [local_rotations.index_select(-3, levels[0][0])]
        for joints, parents in levels[1:]:
            rotations.append(rotations[-1].index_select(-3, parents) @ local_rotations.index_select(-3, joints))
        return rotations

    def _level_positions(self, level_rotations: list[torch.Tensor], offsets: torch.Tensor,
                         root_translation: torch.Tensor) -> list[torch.Tensor]:
        """Positions level by level (one (..., joints of the level, 3) per depth) from the global rotations
        level by level: p_j = p_parent + R_parent @ offsets[j]."""
        levels, _ = self._indices(root_translation.device)
        positions = [(root_translation + offsets[..., 0, :])[..., None, :]]
        for (joints, parents), parent_rotations in zip(levels[1:], level_rotations):
            offset = offsets.index_select(-2, joints)
            positions.append(positions[-1].index_select(-2, parents)
                             + (parent_rotations.index_select(-3, parents) @ offset[..., None])[..., 0])
        return positions

    def _unsorted(self, per_level: list[torch.Tensor], batch: torch.Size, dim: int) -> torch.Tensor:
        """(*batch, J, ...) in joint order from one tensor per level, joints along ``dim`` (-3 or -2)."""
        _, unsort = self._indices(per_level[0].device)
        joined = torch.cat([x.expand(*batch, *x.shape[dim:]) for x in per_level], dim=dim)
        return joined.index_select(dim, unsort)

    def _positions(self, level_rotations: list[torch.Tensor], rotation_batch: torch.Size, offsets: torch.Tensor,
                   root_translation: torch.Tensor) -> torch.Tensor:
        """Positions (..., J, 3) in joint order from the global rotations level by level (their batch dims
        ``rotation_batch``); the batch is theirs, the offsets' and the root's broadcast."""
        batch = torch.broadcast_shapes(rotation_batch, offsets.shape[:-2], root_translation.shape[:-1])
        return self._unsorted(self._level_positions(level_rotations, offsets, root_translation), batch, -2)

    def transforms(self, local_rotations: torch.Tensor, offsets: torch.Tensor,
                   root_translation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Global joint rotations (..., J, 3, 3) and positions (..., J, 3).

        local_rotations: (..., J, 3, 3); offsets: (..., J, 3), broadcastable (e.g. (J, 3) or (B, 1, J, 3));
        root_translation: (..., 3).
        """
        rotations = self._level_rotations(local_rotations)
        positions = self._positions(rotations, local_rotations.shape[:-3], offsets, root_translation)
        return self._unsorted(rotations, positions.shape[:-2], -3), positions

    def global_rotations(self, local_rotations: torch.Tensor) -> torch.Tensor:
        """Global joint rotations (..., J, 3, 3) from local ones: :meth:`transforms`' first output alone."""
        return self._unsorted(self._level_rotations(local_rotations), local_rotations.shape[:-3], -3)

    def positions(self, local_rotations: torch.Tensor, offsets: torch.Tensor,
                  root_translation: torch.Tensor) -> torch.Tensor:
        """Joint positions (..., J, 3); arguments as in :meth:`transforms`."""
        return self._positions(self._level_rotations(local_rotations), local_rotations.shape[:-3], offsets,
                               root_translation)

    def positions_from_global(self, global_rotations: torch.Tensor, offsets: torch.Tensor,
                              root_translation: torch.Tensor) -> torch.Tensor:
        """Joint positions (..., J, 3) from global rotations (..., J, 3, 3): p_j = p_parent + R_parent @ offsets[j],
        with no composition of local rotations (offsets, root_translation as in :meth:`transforms`). The deepest
        level's rotations are not read: no joint hangs from them."""
        levels, _ = self._indices(global_rotations.device)
        parents_rotations = [global_rotations.index_select(-3, joints) for joints, _ in levels[:-1]]
        return self._positions(parents_rotations, global_rotations.shape[:-3], offsets, root_translation)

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
