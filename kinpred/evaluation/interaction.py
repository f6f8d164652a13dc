"""Interaction metrics: where the two bodies are and whether the first agent's hands stay on the second's body.

MPJPE is pelvis-aligned, so it ignores both. These metrics work on global (world-frame) positions, the
frame ``Run.predict`` returns (a model predicting in a canonical frame is decoded back to the world):

- ``root_mm`` (per agent): ``||p̂_pelvis(t) − p_pelvis(t)||``, the global pelvis trajectory error;
- ``relative_pelvis_mm``: ``||(p̂_2 − p̂_1)(t) − (p_2 − p_1)(t)||`` with the agents' pelvis positions, where
  the second agent is relative to the first;
- ``contact_mm``: over the future frames and the first agent's hands where the ground truth has contact (the
  hand joint within CONTACT_THRESHOLD_M of the second agent's body), ``|d̂ − d|`` with d the distance from
  the hand to the nearest body point of the second agent (the joints and the midpoints of the links).

All in mm, averaged per future frame over windows (root and relative pelvis: reported at the MPJPE
horizons and averaged over the future frames, like MPJPE); contact averaged over the contact frames
and hands, with the number of windows that have contact.

Any two-agent dataset, in the dataset's role order (HHI-Assist: the caregiver first, the care receiver
second); the hands are the joints whose names end in "hand" (HHI-Assist: LeftHand, RightHand); a tree
without such joints gets no contact figure.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from kinpred.evaluation.metrics import MM_PER_M, mpjpe_at_horizons

# A hand of the first agent this close (m) to the second's body is in contact (hands hold a surface point a few
# centimetres from the nearest joint or link midpoint).
CONTACT_THRESHOLD_M = 0.2
INTERACTION_KEYS = ("root_mm", "relative_pelvis_mm", "contact_mm")


def root_errors_mm(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(..., F) global pelvis (joint 0) position error in mm; pred, target (..., F, J, 3) meters."""
    return torch.linalg.vector_norm(pred[..., 0, :] - target[..., 0, :], dim=-1) * MM_PER_M


def relative_pelvis_errors_mm(pred_first: torch.Tensor, pred_second: torch.Tensor, first: torch.Tensor,
                              second: torch.Tensor) -> torch.Tensor:
    """(..., F) error of the second agent's pelvis relative to the first's, mm; all (..., F, J, 3) meters."""
    predicted = pred_second[..., 0, :] - pred_first[..., 0, :]
    true = second[..., 0, :] - first[..., 0, :]
    return torch.linalg.vector_norm(predicted - true, dim=-1) * MM_PER_M


def body_points(positions: torch.Tensor, parents: Sequence[int]) -> torch.Tensor:
    """(..., 2J-1, 3) the joints (..., J, 3) and the midpoints of the J-1 links."""
    children = list(range(1, len(parents)))
    midpoints = 0.5 * (positions[..., children, :] + positions[..., [parents[j] for j in children], :])
    return torch.cat([positions, midpoints], dim=-2)


def hand_joints(names: Sequence[str]) -> tuple[int, ...]:
    """Indices of the joints whose names end in "hand" (any case)."""
    return tuple(index for index, name in enumerate(names) if name.lower().endswith("hand"))


def hand_body_distances(first: torch.Tensor, second: torch.Tensor, parents: Sequence[int],
                        hands: Sequence[int]) -> torch.Tensor:
    """(..., H) distance (m) from each hand of the first agent to the nearest body point of the second;
    first, second (..., J, 3)."""
    points = body_points(second, parents)
    return torch.cdist(first[..., list(hands), :], points).amin(dim=-1)


def contact_errors_mm(pred_first: torch.Tensor, pred_second: torch.Tensor, first: torch.Tensor,
                      second: torch.Tensor,
                      parents: Sequence[int], hands: Sequence[int],
                      threshold: float = CONTACT_THRESHOLD_M) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., F, H) |predicted − true hand-to-body distance| in mm and the (..., F, H) contact mask of the truth."""
    true = hand_body_distances(first, second, parents, hands)
    predicted = hand_body_distances(pred_first, pred_second, parents, hands)
    return (predicted - true).abs() * MM_PER_M, true < threshold


class InteractionAccumulator:
    """Sums of the interaction metrics over batches of windows (float64 on the CPU); roles: the two agents'
    names, the one whose hands count first (HHI-Assist: CG, CR); joint_names: the tree's, for its hands."""

    def __init__(self, future: int, parents: Sequence[int], roles: Sequence[str], joint_names: Sequence[str] = ()):
        self.parents, self.roles, self.hands = tuple(parents), tuple(roles), hand_joints(joint_names)
        self.root = {role: torch.zeros(future, dtype=torch.float64) for role in self.roles}
        self.relative = torch.zeros(future, dtype=torch.float64)
        self.windows = 0
        self.contact_sum, self.contact_count, self.contact_windows = 0.0, 0, 0

    def add(self, predicted: tuple, truth: tuple, observed: int) -> None:
        """predicted: both agents' future states (B, F, ...), in role order; truth: their whole windows (B, T, ...)."""
        pred_first, pred_second = (state.positions.detach().to("cpu", torch.float64) for state in predicted)
        future = pred_first.shape[-3]
        first, second = (state.positions[:, observed:observed + future].to("cpu", torch.float64) for state in truth)
        for role, pred, target in zip(self.roles, (pred_first, pred_second), (first, second)):
            self.root[role] += root_errors_mm(pred, target).sum(dim=0)
        self.relative += relative_pelvis_errors_mm(pred_first, pred_second, first, second).sum(dim=0)
        self.windows += pred_first.shape[0]
        if not self.hands:
            return
        errors, contact = contact_errors_mm(pred_first, pred_second, first, second, self.parents, self.hands)
        self.contact_sum += float(errors[contact].sum())
        self.contact_count += int(contact.sum())
        self.contact_windows += int(contact.flatten(1).any(dim=1).sum())

    def summary(self, fps: float) -> dict:
        """The three JSON entries of :data:`INTERACTION_KEYS` (contact: None when no window has contact)."""
        per_frame = lambda total: mpjpe_at_horizons((total / self.windows).tolist(), fps)  # noqa: E731
        return {
            "root_mm": {name: per_frame(total) for name, total in self.root.items()},
            "relative_pelvis_mm": per_frame(self.relative),
            "contact_mm": {"avg": self.contact_sum / self.contact_count if self.contact_count else None,
                           "windows": self.contact_windows, "threshold_m": CONTACT_THRESHOLD_M},
        }
