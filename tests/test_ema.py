"""The exponential moving average of parameters, against hand-computed updates."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from kinpred.training.ema import ParameterAverage, ema_decay_at


def test_the_decay_warms_up_then_stays_at_its_setting():
    assert ema_decay_at(0.99, 1) == pytest.approx(2 / 11)
    assert ema_decay_at(0.99, 8) == pytest.approx(9 / 18)
    assert ema_decay_at(0.99, 10_000) == 0.99


def test_two_updates_average_as_computed_by_hand_and_buffers_stay_the_models():
    layer = nn.BatchNorm1d(1)                      # one weight, one bias, running buffers
    with torch.no_grad():
        layer.weight.fill_(1.0)
        layer.bias.fill_(0.0)
    average = ParameterAverage(layer, decay=0.5)
    with torch.no_grad():
        layer.weight.fill_(3.0)
        layer.running_mean.fill_(7.0)
    average.update(layer, step=1)                  # d = min(0.5, 2/11) = 2/11: 1·2/11 + 3·9/11
    assert average.values[0].item() == pytest.approx(2 / 11 + 27 / 11)
    with torch.no_grad():
        layer.weight.fill_(5.0)
    average.update(layer, step=100)                # d = 0.5
    expected = 0.5 * (2 / 11 + 27 / 11) + 0.5 * 5.0
    state = average.state_dict(layer)
    assert state["weight"].item() == pytest.approx(expected)
    assert state["running_mean"].item() == 7.0
    assert layer.weight.item() == 5.0              # the model keeps its own weights


def test_applied_swaps_the_average_in_and_restores_the_models_weights():
    layer = nn.Linear(2, 1)
    average = ParameterAverage(layer, decay=0.9)
    start = layer.weight.detach().clone()
    with torch.no_grad():
        layer.weight.add_(1.0)
    moved = layer.weight.detach().clone()
    with average.applied(layer):
        assert torch.equal(layer.weight, start)
    assert torch.equal(layer.weight, moved)
    other = ParameterAverage(layer, decay=0.9)
    other.load(average.state_dict(layer))
    assert torch.equal(other.values[0], start)
