"""Best-of-N: the oracle choice among N predicted samples, for comparison with papers that report it.

A robot cannot pick the best sample with hindsight, so kinpred always reports a single-prediction figure
(mean or median of the N samples, which :meth:`kinpred.training.Run.predict` forms in feature space)
beside it. The choice is made per window and per agent.
"""

from __future__ import annotations

import torch

from kinpred.errors import KinpredError
from kinpred.evaluation.metrics import pose_errors_mm
from kinpred.skeleton import AgentState


def best_sample_index(sample_positions: torch.Tensor, target_positions: torch.Tensor) -> torch.Tensor:
    """(B,) index of the sample with the lowest pelvis-aligned MPJPE over all future frames.

    sample_positions: (B, N, F, J, 3); target_positions: (B, F, J, 3).
    """
    shape = sample_positions.shape
    if sample_positions.dim() != 5 or shape[:1] + shape[2:] != target_positions.shape:
        raise KinpredError(f"samples {tuple(sample_positions.shape)} do not match the target "
                           f"{tuple(target_positions.shape)}; expected (B, N, F, J, 3) and (B, F, J, 3)")
    errors = pose_errors_mm(sample_positions, target_positions[:, None].expand_as(sample_positions))
    return errors.mean(dim=-1).argmin(dim=1)


def _select(tensor: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """tensor (B, N, ...) -> (B, ...) with sample index[b] for window b."""
    return tensor[torch.arange(tensor.shape[0], device=tensor.device), index]


def best_of_n(samples: AgentState, target: AgentState) -> AgentState:
    """Per window, the sample closest to the ground truth (an oracle figure).

    samples: positions (B, N, F, J, 3), root_translation (B, N, F, 3), local_rotations (B, N, F, J, 3, 3)
        or None, offsets (B, J, 3) or (B, N, J, 3); target: positions (B, F, J, 3).
    Returns the chosen samples with (B, F, ...) shapes and (B, J, 3) offsets.
    """
    index = best_sample_index(samples.positions, target.positions)
    per_sample_offsets = samples.offsets.dim() == samples.positions.dim() - 1
    return AgentState(
        positions=_select(samples.positions, index),
        root_translation=_select(samples.root_translation, index),
        local_rotations=None if samples.local_rotations is None else _select(samples.local_rotations, index),
        offsets=_select(samples.offsets, index) if per_sample_offsets else samples.offsets,
    )
