"""Guards: no model sees the future, and the divergence guard covers non-finite gradients of a finite loss.

No peeking: every model (IDD in its variants, one IDD per target agent, TCD, siMLPe, Zero-Vel, Const-Vel), under
the plain and the
delayed-coupling masks, predicts exactly the same when the unobserved entries of its input are replaced by
noise; in training, what the model reads of the window besides the noised target (the diffusion condition,
or siMLPe's whole estimate) does not change either.
"""

from __future__ import annotations

import pytest
import torch

from kinpred.models import IDDConfig, PerAgentModels, SiMLPeConfig, build_model, delayed_masks, observed_mask
from kinpred.representations import get_representation
from kinpred.skeleton.hhi import HHI_PARENTS

OBSERVED, FUTURE, AGENTS, BATCH = 8, 8, 2, 3
SMALL = dict(blocks=1, channels=16, heads=2, ff=16, step_embedding=16, frame_embedding=16, feature_embedding=4,
             dct_coefficients=8, steps=10)
MODELS = {
    "idd (paper)": ("idd", IDDConfig(**SMALL)),
    "idd (fast: dct, x0, condition skip)": ("idd", IDDConfig.fast(**SMALL)),
    "idd (joint tokens, eps, frames)": ("idd", IDDConfig(**SMALL, tokens="joint")),
    "tcd": ("idd", IDDConfig(**SMALL, interaction=False)),
    "idd per target agent (fast)": ("idd per agent", IDDConfig.fast(**SMALL)),
    "simlpe": ("simlpe", SiMLPeConfig(blocks=2)),
    "zero_vel": ("zero_vel", None),
    "const_vel": ("const_vel", None),
}
MASKS = {
    "plain": observed_mask(OBSERVED + FUTURE, OBSERVED, AGENTS)[None],
    "delayed": delayed_masks(OBSERVED + FUTURE, OBSERVED, 3, AGENTS),
}


def cases(models) -> list:
    """(model, mask) pairs; siMLPe supports only the plain setting (it refuses delayed masks)."""
    return [(n, m) for n in models for m in MASKS if not (MODELS[n][0] == "simlpe" and m == "delayed")]


def training_cases() -> list:
    """cases() of the learned models; one network per target agent trains under delayed masks only."""
    return [(n, m) for n, m in cases(n for n in MODELS if build_model_is_learned(n))
            if not (MODELS[n][0] == "idd per agent" and m == "plain")]


def make(name: str):
    kind, config = MODELS[name]
    representation = get_representation("position", parents=HHI_PARENTS)
    torch.manual_seed(0)

    def build(kind=kind):
        return build_model(kind, config, representation.dim, representation.token_slices, OBSERVED, FUTURE, AGENTS)

    model = PerAgentModels(lambda: build("idd"), AGENTS) if kind == "idd per agent" else build()
    with torch.no_grad():  # away from the zero-initialized output layers, so that every input matters
        for parameter in model.parameters():
            parameter.add_(0.1 * torch.randn_like(parameter))
    return model


def build_model_is_learned(name: str) -> bool:
    return MODELS[name][0] not in ("zero_vel", "const_vel")


def window_and_peek(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(window (B, T, A, D), the same window with every unobserved entry replaced by noise, masks (B, T, A))."""
    generator = torch.Generator().manual_seed(1)
    dim = get_representation("position", parents=HHI_PARENTS).dim
    window = torch.randn(BATCH, OBSERVED + FUTURE, AGENTS, dim, generator=generator)
    masks = mask[torch.arange(BATCH) % mask.shape[0]]
    noise = 100 * torch.randn(window.shape, generator=generator)
    peeked = torch.where(masks[..., None], window, noise)
    assert not torch.equal(peeked, window)
    return window, peeked, masks


@pytest.mark.parametrize("name, mask_name", cases(MODELS))
def test_prediction_ignores_the_unobserved_entries(name, mask_name):
    model = make(name).eval()
    window, peeked, masks = window_and_peek(MASKS[mask_name])
    outputs = []
    for given in (window, peeked):
        torch.manual_seed(2)
        outputs.append(model.predict(given, masks, samples=2, steps=3))
    # Observed entries are copied from the input (the same in both); predicted ones must not move at all.
    assert torch.equal(outputs[0], outputs[1])
    assert torch.isfinite(outputs[0]).all()
    # ... while they do depend on what the model observes (the check above is not vacuous).
    torch.manual_seed(2)
    moved = model.predict(torch.where(masks[..., None], window + 1, window), masks, samples=2, steps=3)
    future = ~masks[:, None, ..., None].expand_as(moved)
    assert not torch.equal(moved[future], outputs[0][future])


@pytest.mark.parametrize("name, mask_name", training_cases())
def test_training_reads_the_future_only_as_its_target(name, mask_name):
    model = make(name).train()
    window, peeked, masks = window_and_peek(MASKS[mask_name])
    seen = []
    diffusion = MODELS[name][0] != "simlpe"
    for part in getattr(model, "agent_models", (model,)) if diffusion else ():
        # The diffusion condition: the model's only input besides the noised target x_t.
        def recording(condition, side_mask, encode=part.denoiser.encode_condition):
            seen.append((condition.detach().clone(), side_mask.detach().clone()))
            return encode(condition, side_mask)

        part.denoiser.encode_condition = recording
    outputs = []
    for given in (window, peeked):
        torch.manual_seed(2)
        outputs.append(model.training_step(given, masks))
    if diffusion:
        half = len(seen) // 2
        assert half >= 1
        for first, second in zip(seen[:half], seen[half:]):
            assert torch.equal(first[0], second[0]) and torch.equal(first[1], second[1])
    else:  # siMLPe has no noised target: its whole estimate is a function of the observed entries
        assert torch.equal(outputs[0].estimate, outputs[1].estimate)
    # The losses do see the future (it is their target): the check above is not vacuous.
    assert any(not torch.equal(outputs[0].losses[k], outputs[1].losses[k]) for k in outputs[0].losses)


class _InfiniteGradient(torch.autograd.Function):
    """Value 0 (the loss stays finite), gradient inf."""

    @staticmethod
    def forward(ctx, x):
        return x * 0

    @staticmethod
    def backward(ctx, grad):
        return grad * torch.inf


def test_a_finite_loss_with_an_infinite_gradient_stops_the_run(tmp_path, monkeypatch):
    from test_training import smooth_windows, tiny_config

    from kinpred.models.idd import IDD
    from kinpred.training import CHECKPOINT_NAME, TrainingDiverged, load_checkpoint
    from kinpred.training.trainer import train_on_windows

    original = IDD.training_step
    calls = []

    def poisoned(self, window, mask):
        output = original(self, window, mask)
        calls.append(1)
        if len(calls) > 5:  # epoch 1 has 4 steps; the second step of epoch 2 gets an infinite gradient
            loss = output.losses["diffusion"]
            output.losses["diffusion"] = loss + _InfiniteGradient.apply(loss)
            assert torch.isfinite(output.losses["diffusion"])
        return output

    monkeypatch.setattr(IDD, "training_step", poisoned)
    with pytest.raises(TrainingDiverged, match=r"diverged at epoch 2, step 6: loss [0-9.e-]+, gradient norm "
                                               r"(inf|nan).*after epoch 1\) is kept"):
        train_on_windows(tiny_config(), smooth_windows(), None, tmp_path / "run", device="cpu", progress=False)
    state = load_checkpoint(tmp_path / "run" / CHECKPOINT_NAME)
    assert state["epoch"] == 1 and all(bool(torch.isfinite(v).all()) for v in state["model"].values())
