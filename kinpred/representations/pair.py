"""Both agents of a window as one feature tensor, in the canonical frame of the last observed frame."""

from __future__ import annotations

import torch

from kinpred.errors import KinpredError
from kinpred.representations.base import Representation
from kinpred.representations.frame import RigidTransform, canonical_transform
from kinpred.skeleton.skeleton import AgentState


class PairCodec:
    """Encodes (CG, CR) windows to pair features (..., T, 2, dim) and decodes them back to the world frame.

    The canonical frame is fixed by the caregiver at frame ``observed - 1`` (the last one a model sees),
    so it never uses future information.
    """

    def __init__(self, representation: Representation, observed: int):
        if observed < 1:
            raise KinpredError(f"observed frames must be at least 1, got {observed}")
        self.representation = representation
        self.observed = observed

    @property
    def agents(self) -> int:
        return 2

    def encode(self, cg: AgentState, cr: AgentState) -> tuple[torch.Tensor, RigidTransform]:
        """Pair features (..., T, 2, dim) in the canonical frame, and the world -> canonical transform."""
        frames = cg.positions.shape[-3]
        if cr.positions.shape[-3] != frames:
            raise KinpredError(f"caregiver and care receiver windows differ in length ({frames} vs "
                               f"{cr.positions.shape[-3]} frames)")
        if self.observed > frames:
            raise KinpredError(f"window of {frames} frames is shorter than the {self.observed} observed frames")
        transform = canonical_transform(cg, self.observed - 1)
        features = [self.representation.encode(transform.apply(agent)) for agent in (cg, cr)]
        return torch.stack(features, dim=-2), transform

    def decode(self, features: torch.Tensor, cg_offsets: torch.Tensor, cr_offsets: torch.Tensor,
               transform: RigidTransform) -> tuple[AgentState, AgentState]:
        """(CG, CR) states in the world frame from pair features (..., T, 2, dim).

        Offsets (..., J, 3) and the transform's batch dims must broadcast against the features' dims before T.
        """
        if features.shape[-2] != self.agents:
            raise KinpredError(f"pair features must be (..., T, 2, dim), got {tuple(features.shape)}")
        to_world = transform.inverse()
        return tuple(to_world.apply(self.representation.decode(features[..., agent, :], offsets))
                     for agent, offsets in enumerate((cg_offsets, cr_offsets)))
