"""Every agent of a window (one or two) as one feature tensor, in the canonical frame of the last observed frame."""

from __future__ import annotations

import torch

from kinpred.errors import KinpredError
from kinpred.representations.base import Representation
from kinpred.representations.frame import RigidTransform, canonical_transform
from kinpred.skeleton.skeleton import AgentState


class PairCodec:
    """Encodes windows of A agents (HHI-Assist: CG, CR) to features (..., T, A, dim) and decodes them back to
    the world frame.

    The canonical frame is fixed by the first agent (HHI-Assist: the caregiver) at frame
    ``observed - 1`` (the last one a model sees), so it never uses future information.
    """

    def __init__(self, representation: Representation, observed: int, agents: int = 2):
        if observed < 1:
            raise KinpredError(f"observed frames must be at least 1, got {observed}")
        if agents < 1:
            raise KinpredError(f"agents must be at least 1, got {agents}")
        self.representation = representation
        self.observed = observed
        self._agents = agents

    @property
    def agents(self) -> int:
        return self._agents

    def encode(self, *states: AgentState) -> tuple[torch.Tensor, RigidTransform]:
        """Features (..., T, A, dim) of the A agents' states in the canonical frame, and the world -> canonical
        transform."""
        if len(states) != self.agents:
            raise KinpredError(f"expected {self.agents} agents' windows, got {len(states)}")
        frames = states[0].positions.shape[-3]
        if any(state.positions.shape[-3] != frames for state in states):
            raise KinpredError("the agents' windows differ in length ("
                               + ", ".join(str(state.positions.shape[-3]) for state in states) + " frames)")
        if self.observed > frames:
            raise KinpredError(f"window of {frames} frames is shorter than the {self.observed} observed frames")
        transform = canonical_transform(states[0], self.observed - 1)
        features = [self.representation.encode(transform.apply(agent)) for agent in states]
        return torch.stack(features, dim=-2), transform

    def decode(self, features: torch.Tensor, *offsets_and_transform) -> tuple[AgentState, ...]:
        """The A agents' states in the world frame from features (..., T, A, dim):
        ``decode(features, offsets_1, ..., offsets_A, transform)`` (HHI-Assist: cg_offsets, cr_offsets).

        Offsets (..., J, 3) and the transform's batch dims must broadcast against the features' dims before T.
        """
        *offsets, transform = offsets_and_transform
        if features.shape[-2] != self.agents or len(offsets) != self.agents:
            raise KinpredError(f"expected features (..., T, {self.agents}, dim) and {self.agents} offsets, got "
                               f"{tuple(features.shape)} and {len(offsets)}")
        to_world = transform.inverse()
        return tuple(to_world.apply(self.representation.decode(features[..., agent, :], agent_offsets))
                     for agent, agent_offsets in enumerate(offsets))
