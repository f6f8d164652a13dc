"""One network per target agent under delayed coupling (kinpred.models.per_agent): each window reaches the
network of the agent it predicts, the loss terms are weighted by each network's share of the windows, every
window trains under every mask, and the config refuses the option without delayed coupling. (A trained run:
test_training's ``one_epoch_run``.)"""

from __future__ import annotations

import pytest
import torch

from kinpred.errors import KinpredError
from kinpred.models import PerAgentModels, delayed_masks, observed_mask
from kinpred.models.base import Predictor, StepOutput, copy_observed, network_ablated
from kinpred.models.masks import target_agents
from kinpred.training.config import config_from_dict
from kinpred.skeleton.skeleton import AgentState
from kinpred.training.trainer import batch_masks, training_pairs

T, O, DELAY, A, D = 8, 4, 2, 2, 3


class Constant(Predictor):
    """Predicts ``value`` on every unobserved entry; its training step records the windows it gets, its loss is
    ``value`` and its estimate the window plus ``value``."""

    def __init__(self, value: float):
        super().__init__()
        self.value, self.windows = value, []

    def training_step(self, window, observed_mask):
        self.windows.append(window)
        return StepOutput({"loss": torch.tensor(self.value)}, window + self.value)

    def predict(self, window, observed_mask, samples=1, steps=None, sampler="ddim"):
        out = copy_observed(torch.full_like(window, self.value), window, observed_mask)
        return out[:, None].expand(-1, samples, -1, -1, -1)


def two_constants() -> PerAgentModels:
    values = iter((1.0, 2.0))
    return PerAgentModels(lambda: Constant(next(values)), A)


def test_the_target_is_the_agent_observed_the_fewest_frames():
    masks = delayed_masks(T, O, DELAY, A)           # mask a: agent a observed O frames, its partner O + DELAY
    both = torch.cat([masks, observed_mask(T, O, A)[None]])
    assert target_agents(both).tolist() == [0, 1, -1]


def test_each_window_trains_the_network_of_its_target_agent():
    model = two_constants()
    window = torch.randn(5, T, A, D)
    masks = batch_masks(delayed_masks(T, O, DELAY, A), 5)   # targets 0, 1, 0, 1, 0
    step = model.training_step(window, masks)
    first, second = model.agent_models
    assert torch.equal(first.windows[0], window[[0, 2, 4]]) and torch.equal(second.windows[0], window[[1, 3]])
    assert float(step.losses["loss"]) == pytest.approx(3 / 5 * 1.0 + 2 / 5 * 2.0)
    assert torch.equal(step.estimate, window + torch.tensor([1.0, 2.0, 1.0, 2.0, 1.0]).view(5, 1, 1, 1))
    with pytest.raises(KinpredError, match="delayed coupling only"):
        model.training_step(window, observed_mask(T, O, A).expand(5, T, A))


def test_with_one_network_per_agent_every_window_trains_under_every_mask():
    masks = delayed_masks(T, O, DELAY, A)
    states = tuple(AgentState(torch.randn(3, T, 4, 3), torch.randn(3, T, 3), None, torch.randn(3, 4, 3))
                   for _ in range(A))
    pairs, mask = training_pairs(states, masks, every_mask=True)
    for state, pair in zip(states, pairs):     # windows 0, 1, 2 under mask 0, then again under mask 1
        assert torch.equal(pair.positions, torch.cat([state.positions] * A))
        assert torch.equal(pair.offsets, torch.cat([state.offsets] * A))
    assert target_agents(mask).tolist() == [0, 0, 0, 1, 1, 1]
    same, alternating = training_pairs(states, masks, every_mask=False)
    assert same is states and target_agents(alternating).tolist() == [0, 1, 0]


def test_prediction_comes_from_the_target_network_or_each_agents_own():
    model = two_constants()
    window = torch.zeros(3, T, A, D)
    masks = torch.stack([*delayed_masks(T, O, DELAY, A), observed_mask(T, O, A)])
    out = model.predict(window, masks, samples=2)
    assert out.shape == (3, 2, T, A, D)
    future = slice(O + DELAY, None)                     # unobserved for both agents under every mask
    assert (out[0, :, future] == 1.0).all() and (out[1, :, future] == 2.0).all()
    assert (out[2, :, future, 0] == 1.0).all() and (out[2, :, future, 1] == 2.0).all()
    assert (out[0, :, :O] == 0.0).all()                 # observed entries copied


def test_ablating_the_network_reaches_every_agents_network():
    model = two_constants()
    with network_ablated(model):
        assert all(part.ablate_network for part in model.agent_models)
    assert not any(part.ablate_network for part in model.agent_models)


def test_the_config_refuses_per_agent_networks_without_delayed_coupling():
    with pytest.raises(KinpredError, match="data.delayed_networks"):
        config_from_dict({"data": {"delayed_networks": "per_agent"}})
    with pytest.raises(KinpredError, match="data.delayed_networks"):
        config_from_dict({"data": {"delayed": True, "delay_s": 0.0, "delayed_networks": "per_agent"}})
    config = config_from_dict({"data": {"delayed": True, "delayed_networks": "per_agent"}})
    assert config.data.delayed_networks == "per_agent"
