"""The interface every predictor implements, and the small helpers that several models share.

Features are NORMALIZED pair features ``(B, T, A, D)`` (A agents in the order CG, CR; D features per agent)
with an ``observed_mask (B, T, A)`` (True = observed). One interface covers the plain setting (the first O
frames of both agents observed) and delayed coupling (the partner observed longer).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from torch import nn

from kinpred.errors import KinpredError


@dataclass
class StepOutput:
    """What one training step of a model gives the trainer.

    losses: the model's own loss terms by name (scalars), e.g. {"diffusion": ...}.
    estimate: (B, T, A, D) the model's clean estimate of the whole window, observed entries copied from the
        input, so the trainer can add losses in joint space (FK positions, geodesic).
    """

    losses: dict[str, torch.Tensor]
    estimate: torch.Tensor


class Predictor(nn.Module):
    """A motion predictor on normalized pair features."""

    is_learned: bool = True
    is_stochastic: bool = False
    # buffers that hold a running maximum over the training windows (multi-process training reduces them)
    running_maxima: tuple[str, ...] = ()
    # evaluate --ablate network: predict with the learned network's contribution zeroed (what is left is any
    # linear or skip path; a model without one predicts the held last observed pose)
    ablate_network: bool = False

    def training_step(self, window: torch.Tensor, observed_mask: torch.Tensor) -> StepOutput:
        """window (B, T, A, D) normalized features; observed_mask (B, T, A) bool."""
        raise NotImplementedError

    def predict(self, window: torch.Tensor, observed_mask: torch.Tensor, samples: int = 1,
                steps: int | None = None, sampler: str = "ddim") -> torch.Tensor:
        """(B, N, T, A, D) predictions: observed entries copied from ``window``, unobserved ones predicted.

        Only the observed entries of ``window`` are read. ``steps`` and ``sampler`` matter for diffusion
        models only.
        """
        raise NotImplementedError


def check_window(window: torch.Tensor, observed_mask: torch.Tensor, agents: int, dim: int) -> None:
    """Raise KinpredError unless window is (B, T, agents, dim) and observed_mask (B, T, agents) bool."""
    if window.ndim != 4 or window.shape[2:] != (agents, dim):
        raise KinpredError(f"model input must be (B, T, {agents}, {dim}) features, got {tuple(window.shape)}")
    if observed_mask.shape != window.shape[:3] or observed_mask.dtype != torch.bool:
        raise KinpredError(f"observed_mask must be a bool tensor of shape {tuple(window.shape[:3])}, "
                           f"got {observed_mask.dtype} {tuple(observed_mask.shape)}")


def copy_observed(prediction: torch.Tensor, window: torch.Tensor, observed_mask: torch.Tensor) -> torch.Tensor:
    """prediction (..., T, A, D) with the observed entries of window (..., T, A, D) put back.

    observed_mask: (..., T, A) bool, broadcast against prediction's leading axes (e.g. (B, 1, T, A) masks
    for (B, N, T, A, D) samples).
    """
    return torch.where(observed_mask[..., None], window, prediction)


def last_observed_index(observed_mask: torch.Tensor) -> torch.Tensor:
    """(B, T, A) long: for each frame, the index of the latest observed frame at or before it.

    observed_mask: (B, T, A) bool. Every agent must be observed at frame 0 (there is nothing to hold or
    extrapolate from otherwise).
    """
    if not bool(observed_mask[:, 0].all()):
        raise KinpredError("every agent must be observed at the first frame of the window")
    frames = torch.arange(observed_mask.shape[1], device=observed_mask.device).view(1, -1, 1)
    return torch.where(observed_mask, frames, 0).cummax(dim=1).values


def gather_frames(window: torch.Tensor, frame_index: torch.Tensor) -> torch.Tensor:
    """(B, T, A, D) with out[b, t, a] = window[b, frame_index[b, t, a], a]; frame_index (B, T, A) long.

    Whole D-rows are picked by index_select from the (B·T·A, D) rows: on a CPU about 15x faster than
    torch.gather with an index expanded over D (0.2 against 3 ms at (32, 48, 2, 189), one thread).
    """
    b, t, a, d = window.shape
    batch = torch.arange(b, device=window.device).view(-1, 1, 1)
    agent = torch.arange(a, device=window.device).view(1, 1, -1)
    rows = (batch * t + frame_index) * a + agent
    return window.reshape(b * t * a, d).index_select(0, rows.flatten()).view(b, t, a, d)


def hold_last_observed(window: torch.Tensor, observed_mask: torch.Tensor) -> torch.Tensor:
    """(B, T, A, D): observed entries kept, every unobserved frame replaced by the agent's last observed one."""
    return gather_frames(window, last_observed_index(observed_mask))


@contextmanager
def network_ablated(model: Predictor, ablate: bool = True) -> Iterator[Predictor]:
    """model with ``ablate_network`` set to ``ablate`` inside the block, restored after it."""
    before = model.ablate_network
    model.ablate_network = ablate
    try:
        yield model
    finally:
        model.ablate_network = before
