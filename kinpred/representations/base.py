"""The interface every representation implements: an agent's motion <-> a flat feature vector per frame."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import torch

from kinpred.errors import KinpredError
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.skeleton import AgentState


# Spreads below these are numerical noise, not motion: 1 mm for coordinates (meters) and 0.01 (about
# 0.6 degrees) for the entries of a rotation's encoding.
POSITION_FLOOR_M = 1e-3
ROTATION_FLOOR = 1e-2


class Representation(ABC):
    """Maps an :class:`AgentState` to features (..., T, dim) and back, for one skeleton tree.

    ``token_slices`` partitions [0, dim) into per-joint tokens, token 0 being the root (root translation,
    plus the root rotation for angle representations), so token-wise models can embed joints separately.
    """

    name: str
    is_angle: bool
    rotations: str | None  # the frame of angle features' rotations ("local" or "global"); None for positions
    joint_positions: bool  # whether angle features hold each joint's position too; False for positions

    def __init__(self, parents: Sequence[int]):
        self.parents = tuple(int(p) for p in parents)
        self.fk = ForwardKinematics(self.parents)

    @property
    def num_joints(self) -> int:
        return len(self.parents)

    @property
    @abstractmethod
    def token_slices(self) -> tuple[slice, ...]:
        """One slice per joint (root first), together covering [0, dim) in order."""

    @property
    def dim(self) -> int:
        """Features per agent and frame."""
        return self.token_slices[-1].stop

    @property
    def feature_floor(self) -> torch.Tensor:
        """(dim,) the smallest spread per feature worth standardizing to: the normalizer's lower bound on
        std. Without it a feature that is constant up to numerical noise (a locked joint's rotation, a
        canonical-frame coordinate) is blown up to unit variance, and its noise dominates every loss."""
        return torch.full((self.dim,), POSITION_FLOOR_M)

    @abstractmethod
    def encode(self, state: AgentState) -> torch.Tensor:
        """(..., T, dim) features of ``state``."""

    @abstractmethod
    def decode(self, features: torch.Tensor, offsets: torch.Tensor) -> AgentState:
        """The state described by ``features`` (..., T, dim) for a subject with ``offsets`` (..., J, 3).

        The batch dims of ``offsets`` (before J) must broadcast against those of ``features`` (before T).
        """

    def _check_state(self, state: AgentState) -> None:
        if state.positions.shape[-2:] != (self.num_joints, 3):
            raise KinpredError(f"{self.name} representation: positions must be (..., T, {self.num_joints}, 3), "
                               f"got {tuple(state.positions.shape)}")

    def _check_features(self, features: torch.Tensor, offsets: torch.Tensor) -> None:
        if features.shape[-1] != self.dim:
            raise KinpredError(f"{self.name} representation: expected {self.dim} features per frame, "
                               f"got {features.shape[-1]}")
        if offsets.shape[-2:] != (self.num_joints, 3):
            raise KinpredError(f"{self.name} representation: offsets must be (..., {self.num_joints}, 3), "
                               f"got {tuple(offsets.shape)}")

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, joints={self.num_joints}, dim={self.dim})"
