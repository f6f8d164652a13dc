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


def target_agents(observed_mask: torch.Tensor) -> torch.Tensor:
    """(B,) long: each window's target agent, the one observed the fewest frames; -1 where every agent is
    observed alike. observed_mask: (B, T, A) bool."""
    counts = observed_mask.sum(dim=1)                                  # (B, A)
    fewest = counts.argmin(dim=1)
    alike = (counts == counts[:, :1]).all(dim=1)
    return torch.where(alike, torch.full_like(fewest, -1), fewest)


def counted_agents(observed_mask: torch.Tensor) -> torch.Tensor:
    """(B, A) bool: the agents whose future a window's losses count. Under delayed coupling only its target
    (:func:`target_agents`): a prediction takes each agent from the window whose target it is, so the partner's
    remaining frames are never used. Every agent where all are observed alike. observed_mask: (B, T, A) bool."""
    targets = target_agents(observed_mask)
    agents = torch.arange(observed_mask.shape[-1], device=observed_mask.device)
    return (targets[:, None] < 0) | (agents == targets[:, None])
