"""Left-right mirroring of motion: the joint pairs from the names, and the mirrored states (an augmentation).

A reflection M of the world across the vertical plane x = 0 (Y is up) maps a body onto its mirror image with
left and right exchanged. For joints j and their partners s(j): positions p'_j = M p_s(j), offsets
o'_j = M o_s(j) (the subject's mirror image) and local rotations R'_j = M R_s(j) M, so that FK of the mirrored
rotations and offsets gives the mirrored positions exactly (M = M⁻¹ and M R M is a rotation).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from kinpred.errors import KinpredError
from kinpred.skeleton.skeleton import AgentState

_SWAPS = (("Left", "Right"), ("left", "right"), ("LEFT", "RIGHT"))
_AFFIXES = (("_L", "_R"), ("_l", "_r"), (".L", ".R"), ("L", "R"), ("l", "r"))


def _partner_candidates(name: str) -> list[str]:
    """Names a joint's left-right partner could have: LeftArm/RightArm, Hand_L/Hand_R, LHipJoint/RHipJoint."""
    candidates = []
    for a, b in _SWAPS:
        for x, y in ((a, b), (b, a)):
            if x in name:
                candidates.append(name.replace(x, y))
    for a, b in _AFFIXES:
        for x, y in ((a, b), (b, a)):
            if name.endswith(x):
                candidates.append(name[:-len(x)] + y)
            if len(x) == 1 and name.startswith(x):
                candidates.append(y + name[1:])
    return candidates


def mirror_permutation(names: Sequence[str], parents: Sequence[int]) -> tuple[int, ...]:
    """Each joint's left-right partner (itself for a joint on the midline), from the joint names.

    Raises KinpredError when the names give no pair, or pairs that do not mirror the tree (a joint's partner's
    parent must be its parent's partner).
    """
    index = {name: j for j, name in enumerate(names)}
    partner = []
    for j, name in enumerate(names):
        found = [index[c] for c in _partner_candidates(name) if c in index and index[c] != j]
        partner.append(found[0] if found else j)
    if all(p == j for j, p in enumerate(partner)):
        raise KinpredError("no left/right joint pairs in the joint names (expected e.g. LeftArm / RightArm, "
                           "Hand_L / Hand_R or LHip / RHip)")
    for j, p in enumerate(partner):
        expected = -1 if parents[j] < 0 else partner[parents[j]]
        if partner[p] != j or parents[p] != expected:
            parent_names = [names[q] if q >= 0 else "none" for q in (parents[j], parents[p])]
            raise KinpredError(f"the left/right pair {names[j]} / {names[p]} does not mirror the tree (parents "
                               f"{parent_names[0]} / {parent_names[1]})")
    return tuple(partner)


def mirror_state(state: AgentState, partner: Sequence[int]) -> AgentState:
    """The mirror image of ``state`` (positions (..., T, J, 3), rotations (..., T, J, 3, 3), offsets (..., J, 3))
    across the world's plane x = 0, left and right joints exchanged by ``partner`` (mirror_permutation)."""
    index = torch.as_tensor(partner, dtype=torch.long, device=state.positions.device)
    flip = state.positions.new_tensor([-1.0, 1.0, 1.0])
    rotations = state.local_rotations
    if rotations is not None:
        rotations = rotations.index_select(-3, index) * (flip[:, None] * flip[None, :])   # M R M
    return AgentState(state.positions.index_select(-2, index) * flip, state.root_translation * flip, rotations,
                      state.offsets.index_select(-2, index) * flip)


def mirror_some(states: tuple[AgentState, ...], partner: Sequence[int], chosen: torch.Tensor) -> tuple[AgentState, ...]:
    """Windows ``states`` (each (B, ...)) with the windows where ``chosen`` (B,) is True mirrored, every agent of a
    window alike (one reflection of the scene)."""
    def pick(mirrored: torch.Tensor, original: torch.Tensor) -> torch.Tensor:
        return torch.where(chosen.view(-1, *[1] * (original.ndim - 1)), mirrored, original)

    out = []
    for state in states:
        mirrored = mirror_state(state, partner)
        rotations = None if state.local_rotations is None else pick(mirrored.local_rotations, state.local_rotations)
        out.append(AgentState(pick(mirrored.positions, state.positions),
                              pick(mirrored.root_translation, state.root_translation), rotations,
                              pick(mirrored.offsets, state.offsets)))
    return tuple(out)
