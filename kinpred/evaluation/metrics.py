"""Evaluation metrics: pelvis-aligned MPJPE per future frame and link-length consistency.

All inputs are meters (torch tensors, any float dtype); all outputs are millimeters.

MPJPE follows the official HHI-Assist code: each agent's joints are taken relative to its own pelvis
(joint 0) in every frame, and the error is averaged over the J-1 non-pelvis joints (the pelvis itself
would always contribute zero). Link-length consistency is the paper's: |length at a predicted frame -
length at the last observed frame|; kinpred also reports it against the subject's calibrated lengths.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from kinpred.errors import KinpredError

MM_PER_M = 1000.0
# The horizons of the paper's tables, in milliseconds.
HORIZONS_MS: tuple[int, ...] = (85, 330, 580, 750, 1000)


def horizon_frames(fps: float, horizons_ms: Sequence[float] = HORIZONS_MS) -> tuple[int, ...]:
    """The 1-based future frame numbers of ``horizons_ms`` at ``fps``: (2, 8, 14, 18, 24) at 24 fps.

    Future frame k (1-based) lies k / fps seconds after the last observed frame; each horizon maps to
    the nearest such frame (halves round up).
    """
    if fps <= 0:
        raise KinpredError(f"fps must be positive, got {fps}")
    return tuple(max(1, int(ms * fps / 1000.0 + 0.5)) for ms in horizons_ms)


def pelvis_aligned(positions: torch.Tensor) -> torch.Tensor:
    """(..., J, 3) joint positions relative to joint 0 (the pelvis) of the same frame."""
    return positions - positions[..., :1, :]


def pose_errors_mm(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(...,) pelvis-aligned mean per-joint position error of each pose in mm.

    pred, target: (..., J, 3) meters; the mean runs over the J-1 non-pelvis joints.
    """
    if pred.shape != target.shape:
        raise KinpredError(f"prediction shape {tuple(pred.shape)} differs from target {tuple(target.shape)}")
    distances = torch.linalg.vector_norm(pelvis_aligned(pred) - pelvis_aligned(target), dim=-1)
    return distances[..., 1:].mean(dim=-1) * MM_PER_M


def mpjpe_per_frame(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(F,) pelvis-aligned MPJPE in mm per future frame, averaged over joints and all batch axes.

    pred, target: (..., F, J, 3) meters.
    """
    errors = pose_errors_mm(pred, target)
    return errors.reshape(-1, errors.shape[-1]).mean(dim=0)


def mpjpe_at_horizons(per_frame_mm: Sequence[float], fps: float,
                      horizons_ms: Sequence[float] = HORIZONS_MS) -> dict[str, float]:
    """{"85": ..., "330": ..., ..., "avg": ...} from a (F,) per-future-frame MPJPE; "avg" is the mean over F."""
    values = [float(v) for v in per_frame_mm]
    frames = horizon_frames(fps, horizons_ms)
    if frames[-1] > len(values):
        raise KinpredError(f"horizon {horizons_ms[-1]} ms is future frame {frames[-1]} at {fps:g} fps, "
                           f"but only {len(values)} future frames were predicted")
    summary = {f"{ms:g}": values[frame - 1] for ms, frame in zip(horizons_ms, frames)}
    summary["avg"] = sum(values) / len(values)
    return summary


def link_lengths(positions: torch.Tensor, parents: Sequence[int]) -> torch.Tensor:
    """(..., J-1) length of each link parent(j) -> j for the non-root joints j = 1..J-1, same unit as input.

    positions: (..., J, 3).
    """
    if positions.shape[-2] != len(parents):
        raise KinpredError(f"positions have {positions.shape[-2]} joints but the tree has {len(parents)}")
    children = torch.arange(1, len(parents), device=positions.device)
    parent_index = torch.tensor(parents[1:], dtype=torch.long, device=positions.device)
    vectors = positions.index_select(-2, children) - positions.index_select(-2, parent_index)
    return torch.linalg.vector_norm(vectors, dim=-1)


def calibrated_link_lengths(offsets: torch.Tensor) -> torch.Tensor:
    """(..., J-1) the subject's calibrated link lengths: the norms of the rest offsets of joints 1..J-1.

    offsets: (..., J, 3).
    """
    return torch.linalg.vector_norm(offsets[..., 1:, :], dim=-1)


def link_length_deviation(positions: torch.Tensor, reference_lengths: torch.Tensor,
                          parents: Sequence[int]) -> torch.Tensor:
    """(..., F, J-1) |link length - reference| in mm for every frame and link.

    positions: (..., F, J, 3) meters; reference_lengths: (..., J-1) meters, one per window (e.g. the
    lengths at the last observed frame, or :func:`calibrated_link_lengths` of the subject's offsets).
    """
    lengths = link_lengths(positions, parents)
    return (lengths - reference_lengths[..., None, :]).abs() * MM_PER_M


def link_names(joint_names: Sequence[str], parents: Sequence[int]) -> tuple[str, ...]:
    """("Hips-Spine", ...): a name per link of :func:`link_lengths`, parent then child joint."""
    return tuple(f"{joint_names[parents[j]]}-{joint_names[j]}" for j in range(1, len(parents)))
