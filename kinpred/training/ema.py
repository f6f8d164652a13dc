"""An exponential moving average (EMA) of a model's parameters, the weights a run predicts with when
``train.ema_decay`` > 0. Buffers (running statistics such as IDD's residual RMS) stay the model's own."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn


def ema_decay_at(decay: float, step: int) -> float:
    """The decay of update ``step`` (1-based): min(decay, (1 + step) / (10 + step)), so that the first updates
    do not keep the initial weights for thousands of steps (TensorFlow's ExponentialMovingAverage warm-up)."""
    return min(decay, (1.0 + step) / (10.0 + step))


class ParameterAverage:
    """avg ← d·avg + (1 − d)·θ after each optimizer step, d = :func:`ema_decay_at` (decay, step)."""

    def __init__(self, model: nn.Module, decay: float):
        self.decay = decay
        self.names = [name for name, _ in model.named_parameters()]
        self.values = [p.detach().clone() for p in model.parameters()]

    @torch.no_grad()
    def update(self, model: nn.Module, step: int) -> None:
        weight = 1.0 - ema_decay_at(self.decay, step)
        torch._foreach_lerp_(self.values, [p.detach() for p in model.parameters()], weight)

    def state_dict(self, model: nn.Module) -> dict[str, torch.Tensor]:
        """``model``'s state dict with the averaged parameters in place of its own."""
        state = model.state_dict()
        state.update({name: value.clone() for name, value in zip(self.names, self.values)})
        return state

    def load(self, state: dict[str, torch.Tensor]) -> None:
        """Take the averaged parameters from a :meth:`state_dict`."""
        for value, name in zip(self.values, self.names):
            value.copy_(state[name])

    @contextmanager
    def applied(self, model: nn.Module) -> Iterator[None]:
        """Run the block with the averaged parameters in ``model``, its own restored after."""
        own = [p.detach().clone() for p in model.parameters()]
        with torch.no_grad():
            for p, value in zip(model.parameters(), self.values):
                p.copy_(value)
        try:
            yield
        finally:
            with torch.no_grad():
                for p, value in zip(model.parameters(), own):
                    p.copy_(value)
