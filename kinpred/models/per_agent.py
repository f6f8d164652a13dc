"""Delayed coupling with one network per target agent.

Under delayed coupling each window predicts one target agent, its partners observed longer (a mask of
:func:`kinpred.models.masks.delayed_masks`). One shared network must then switch, with the mask, which agent's
extra frames it reads and whose future it writes; :class:`PerAgentModels` gives each target agent a network of
its own instead, so that each learns one mapping. A window goes to the network of its target, the agent observed
the fewest frames; a window that has none (every agent observed alike) takes each agent's prediction from that
agent's network.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from kinpred.errors import KinpredError
from kinpred.models.base import Predictor, StepOutput
from kinpred.models.masks import target_agents


class PerAgentModels(Predictor):
    """One predictor per target agent (each made by ``build()``), each trained on the windows that predict
    its agent; the same interface as one predictor."""

    def __init__(self, build: Callable[[], Predictor], agents: int):
        super().__init__()
        self.agent_models = nn.ModuleList(build() for _ in range(agents))
        first = self.agent_models[0]
        self.is_learned, self.is_stochastic = first.is_learned, first.is_stochastic
        self.running_maxima = tuple(f"agent_models.{agent}.{name}" for agent in range(agents)
                                    for name in first.running_maxima)

    @property
    def ablate_network(self) -> bool:
        return bool(self.agent_models[0].ablate_network)

    @ablate_network.setter
    def ablate_network(self, ablate: bool) -> None:
        for model in self.agent_models:
            model.ablate_network = ablate

    def training_step(self, window: torch.Tensor, observed_mask: torch.Tensor) -> StepOutput:
        """Each agent's network on the windows that predict it; loss terms weighted by their share of windows,
        the estimate (B, T, A, D) in the batch's order."""
        targets = target_agents(observed_mask)
        if bool((targets < 0).any()):
            raise KinpredError("one network per target agent trains under delayed coupling only "
                               "(data.delayed = true with data.delay_s > 0)")
        losses: dict[str, torch.Tensor] = {}
        estimate = torch.empty_like(window)
        for agent, model in enumerate(self.agent_models):
            chosen = torch.nonzero(targets == agent).flatten()
            if len(chosen) == 0:
                continue
            step = model.training_step(window[chosen], observed_mask[chosen])
            share = len(chosen) / len(window)
            for name, value in step.losses.items():
                losses[name] = losses.get(name, 0.0) + share * value
            estimate[chosen] = step.estimate
        return StepOutput(losses=losses, estimate=estimate)

    @torch.no_grad()
    def predict(self, window: torch.Tensor, observed_mask: torch.Tensor, samples: int = 1,
                steps: int | None = None, sampler: str = "ddim", **options) -> torch.Tensor:
        """(B, N, T, A, D): a window with a target from its target's network; one without, each agent from
        its own network."""
        targets = target_agents(observed_mask)
        out = None
        for agent, model in enumerate(self.agent_models):
            chosen = torch.nonzero((targets == agent) | (targets < 0)).flatten()
            if len(chosen) == 0:
                continue
            part = model.predict(window[chosen], observed_mask[chosen], samples, steps, sampler, **options)
            if out is None:
                out = part.new_empty((len(window), *part.shape[1:]))
            whole = targets[chosen] == agent
            out[chosen[whole]] = part[whole]                                  # windows that predict this agent
            out[chosen[~whole], :, :, agent] = part[~whole, :, :, agent]      # this agent of windows without a target
        return out
