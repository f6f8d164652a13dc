"""Training loss terms: pure functions of predictions and targets, each reduced to a scalar mean."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import torch

from kinpred.errors import KinpredError
from kinpred.representations.so3 import geodesic_distance
from kinpred.skeleton.skeleton import AgentState

VELOCITY_NORMS = ("l1", "l2")


def diffusion_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean squared error over the entries where ``mask`` is True (the diffusion ε-MSE on future entries).

    pred, target: (..., D); mask: bool with the shape of pred or of a prefix of it, e.g. (B, T, A) for
    (B, T, A, D) — the missing trailing dims are broadcast. An all-False mask gives 0 (still differentiable).
    """
    mask = mask.reshape(*mask.shape, *([1] * (pred.dim() - mask.dim()))).expand_as(pred)
    squared = torch.where(mask, (pred - target) ** 2, torch.zeros_like(pred))
    return squared.sum() / mask.sum().clamp_min(1)


def token_matrix(token_slices: Sequence[slice], dim: int) -> torch.Tensor:
    """(D, K) 0/1 matrix: feature d belongs to token k."""
    matrix = torch.zeros(dim, len(token_slices))
    for k, s in enumerate(token_slices):
        matrix[s, k] = 1.0
    return matrix


def per_token_l2(error: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
    """(..., K) Euclidean norm of each token's slice of error (..., D); tokens (D, K) from token_matrix.

    On positions a token is a joint's xyz: siMLPe's per-joint L2 distance."""
    return ((error ** 2) @ tokens).clamp_min(1e-12).sqrt()


def fk_position_loss(pred: AgentState, target: AgentState) -> torch.Tensor:
    """Mean Euclidean distance (meters) between pelvis-aligned joint positions (..., T, J, 3).

    Each state's joints minus its own pelvis, averaged over the J-1 non-pelvis joints (the pelvis is 0 by
    construction), as in the MPJPE metric. For an angle model ``pred`` comes from decoding its features,
    i.e. from the FK with the subject's offsets, so the gradient reaches the rotation features.
    """
    aligned = [s.positions[..., 1:, :] - s.positions[..., :1, :] for s in (pred, target)]
    return torch.linalg.vector_norm(aligned[0] - aligned[1], dim=-1).mean()


def root_position_loss(pred: AgentState, target: AgentState) -> torch.Tensor:
    """Mean Euclidean distance (meters) between the root joints' (the pelvis') positions (..., T, 3) in the frame
    both states are in: where the body is, which the pelvis-aligned :func:`fk_position_loss` does not see."""
    return torch.linalg.vector_norm(pred.positions[..., 0, :] - target.positions[..., 0, :], dim=-1).mean()


def fk_velocity_loss(pred: AgentState, target: AgentState) -> torch.Tensor:
    """Mean Euclidean distance (meters per frame) between the frame-to-frame displacements of pelvis-aligned
    joint positions (..., T, J, 3): siMLPe's velocity loss, on the decoded positions of any representation."""
    aligned = [s.positions[..., 1:, :] - s.positions[..., :1, :] for s in (pred, target)]
    return velocity_loss(aligned[0], aligned[1], time_dim=-3)


def geodesic_loss(rotmats_pred: torch.Tensor, rotmats_target: torch.Tensor) -> torch.Tensor:
    """Mean angle (radians) of the relative rotations R_predᵀ R_target, rotations (..., 3, 3)."""
    return geodesic_distance(rotmats_pred, rotmats_target).mean()


def velocity_loss(pred: torch.Tensor, target: torch.Tensor, norm: str = "l2", time_dim: int = -2) -> torch.Tensor:
    """Error of frame-to-frame differences along ``time_dim`` of pred and target (..., T, D).

    norm "l2": mean over the other dims of the Euclidean norm over the last dim; siMLPe's velocity loss
        is this on positions (B, T, J, 3) with ``time_dim=-3`` (per-joint velocity error in meters).
    norm "l1": mean absolute difference over all entries.
    """
    if norm not in VELOCITY_NORMS:
        raise KinpredError(f"unknown velocity loss norm {norm!r}; expected one of {', '.join(VELOCITY_NORMS)}")
    error = torch.diff(pred, dim=time_dim) - torch.diff(target, dim=time_dim)
    if norm == "l1":
        return error.abs().mean()
    return torch.linalg.vector_norm(error, dim=-1).mean()


def link_length_loss(positions: torch.Tensor, offsets: torch.Tensor, parents: Sequence[int]) -> torch.Tensor:
    """Mean |‖p_j - p_parent(j)‖ - ‖offset_j‖| (meters) over non-root joints and frames.

    positions: (..., T, J, 3); offsets: (..., J, 3) the subject's calibrated links; parents: (J,) tree.
    Position models can break bone lengths; angle models decoded by FK keep them, so this is 0 for them.
    """
    parents = torch.as_tensor(tuple(parents), device=positions.device)
    if positions.shape[-2] != parents.numel() or offsets.shape[-2] != parents.numel():
        raise KinpredError(f"link_length_loss: positions {tuple(positions.shape)} and offsets "
                           f"{tuple(offsets.shape)} do not match the {parents.numel()}-joint tree")
    bones = positions[..., 1:, :] - positions.index_select(-2, parents[1:])
    lengths = torch.linalg.vector_norm(bones, dim=-1)
    rest = torch.linalg.vector_norm(offsets[..., 1:, :], dim=-1)[..., None, :]
    return (lengths - rest).abs().mean()


@dataclass(frozen=True)
class LossWeights:
    """Weight of each loss term in the training objective (from the run config's [losses] table).

    diffusion and mean_path weigh a model's own terms: IDD's diffusion loss, and its mean path's "mean_path" and
    "mean_velocity" (siMLPe's per-joint L2 losses on the normalized features); the others the trainer's joint-space
    terms on the decoded estimate (kinpred.training.trainer.window_losses)."""

    diffusion: float = 1.0
    mean_path: float = 1.0
    fk_position: float = 0.0
    fk_velocity: float = 0.0
    root_position: float = 0.0
    geodesic: float = 0.0
    velocity: float = 0.0
    link_length: float = 0.0

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) \
                    or value < 0:
                raise KinpredError(f"loss weight {field.name} must be a finite number >= 0, got {value!r}")
