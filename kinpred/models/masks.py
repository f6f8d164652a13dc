"""Observation masks over a window: which (frame, agent) entries a model sees.

A mask is (T, A) bool (True = observed). The trainer and the evaluator expand them to (B, T, A).
"""

from __future__ import annotations

import torch

from kinpred.errors import KinpredError


def observed_mask(frames: int, observed: int, agents: int = 2) -> torch.Tensor:
    """(T, A) bool: the first ``observed`` frames of every agent are observed (the plain setting)."""
    if not 0 < observed < frames:
        raise KinpredError(f"observed frames must be in [1, {frames - 1}] for a {frames}-frame window, "
                           f"got {observed}")
    mask = torch.zeros(frames, agents, dtype=torch.bool)
    mask[:observed] = True
    return mask


def delayed_masks(frames: int, observed: int, delay: int, agents: int = 2) -> torch.Tensor:
    """(A, T, A) bool: mask a predicts agent a with its partners observed ``delay`` frames longer.

    For target agent a, agent a is observed over [0, observed) and every other agent over
    [0, observed + delay) (delayed coupling: the partner's input is shifted into the future).
    """
    if delay < 0 or observed + delay > frames:
        raise KinpredError(f"delay must be in [0, {frames - observed}] frames for a {frames}-frame window "
                           f"with {observed} observed, got {delay}")
    masks = observed_mask(frames, observed, agents).expand(agents, frames, agents).clone()
    for target in range(agents):
        partners = [a for a in range(agents) if a != target]
        masks[target, :observed + delay, partners] = True
    return masks
