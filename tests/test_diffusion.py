"""Noise schedules and samplers, checked against formulas written out here (not against the code itself)."""

import math

import numpy as np
import pytest
import torch

from kinpred.errors import KinpredError
from kinpred.models.diffusion import NoiseSchedule, aggregate_samples, ddim_sample, ddpm_sample


def cosine_alpha_bars(T, s=0.008):
    f = lambda t: math.cos((t / T + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
    return np.array([f(t + 1) / f(0) for t in range(T)])


class DummyEps:
    """A deterministic ε model that records its last call."""

    def __call__(self, x, t):
        self.last = (x.clone(), t.clone())
        eps = 0.5 * torch.tanh(x) + 0.01 * t.view(-1, *[1] * (x.ndim - 1)).float()
        self.last_eps = eps.clone()
        return eps


def test_cosine_schedule_follows_nichol_dhariwal():
    schedule = NoiseSchedule("cosine", 50)
    reference = cosine_alpha_bars(50)
    # the last β is clipped at 0.999 in both, so compare where the clip is inactive
    np.testing.assert_allclose(schedule.alpha_bars[:-1].numpy(), reference[:-1], rtol=1e-9)
    assert float(schedule.betas.max()) <= 0.999


def test_quad_and_linear_schedules_follow_csdi():
    quad = np.linspace(1e-4 ** 0.5, 0.5 ** 0.5, 50) ** 2
    np.testing.assert_allclose(NoiseSchedule("quad", 50).alpha_bars.numpy(), np.cumprod(1 - quad), rtol=1e-9)
    linear = np.linspace(1e-4, 0.5, 50)
    np.testing.assert_allclose(NoiseSchedule("linear", 50).alpha_bars.numpy(), np.cumprod(1 - linear), rtol=1e-9)


def test_bad_schedule_and_step_counts_raise():
    with pytest.raises(KinpredError):
        NoiseSchedule("sigmoid", 50)
    with pytest.raises(KinpredError):
        NoiseSchedule("cosine", 50).timesteps(51)


def test_timesteps_are_an_evenly_spaced_descending_subsequence_ending_at_zero():
    steps = NoiseSchedule("cosine", 50).timesteps(10)
    assert len(steps) == 10 and steps[0] == 49 and steps[-1] == 0
    assert all(a > b for a, b in zip(steps, steps[1:]))
    gaps = np.diff(steps)
    assert gaps.min() >= -6 and gaps.max() <= -5   # 49 / 9 = 5.44
    assert NoiseSchedule("cosine", 50).timesteps() == list(range(49, -1, -1))


@pytest.mark.parametrize("kind", ["quad", "cosine"])
@pytest.mark.parametrize("steps", [50, 10, 1])
def test_no_nan_through_ddpm_and_ddim(kind, steps):
    schedule = NoiseSchedule(kind, 50)
    x_T = torch.randn(3, 5, 4, generator=torch.Generator().manual_seed(0))
    for sample in (ddim_sample(DummyEps(), schedule, x_T, steps),
                   ddpm_sample(DummyEps(), schedule, x_T, steps, generator=torch.Generator().manual_seed(1))):
        assert torch.isfinite(sample).all()


def test_ddim_with_all_steps_matches_the_ddim_update_written_out():
    T = 50
    alpha_bars = cosine_alpha_bars(T)
    alpha_bars[-1] = NoiseSchedule("cosine", T).alpha_bars[-1].item()  # same clipped last entry
    x_T = torch.randn(2, 6, 3, generator=torch.Generator().manual_seed(3))
    model = DummyEps()
    # Song et al. (2021), eq. 12 with σ = 0, in float64 numpy, ᾱ before the first step = 1
    x = x_T.double().numpy()
    for t in range(T - 1, -1, -1):
        eps = model(torch.from_numpy(x).float(), torch.full((2,), t)).double().numpy()
        a_t, a_prev = alpha_bars[t], (alpha_bars[t - 1] if t > 0 else 1.0)
        x0 = (x - np.sqrt(1 - a_t) * eps) / np.sqrt(a_t)
        x = np.sqrt(a_prev) * x0 + np.sqrt(1 - a_prev) * eps
    sample = ddim_sample(DummyEps(), NoiseSchedule("cosine", T), x_T)
    np.testing.assert_allclose(sample.numpy(), x, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("kind", ["quad", "cosine", "linear"])
@pytest.mark.parametrize("sampler", ["ddim", "ddpm"])
def test_last_step_returns_the_x0_prediction(kind, sampler):
    """ᾱ_{-1} = 1: after the step at t = 0 nothing is added, neither ε (DDIM) nor fresh noise (DDPM)."""
    schedule = NoiseSchedule(kind, 50)
    model = DummyEps()
    x_T = torch.randn(2, 7, generator=torch.Generator().manual_seed(5))
    if sampler == "ddim":
        sample = ddim_sample(model, schedule, x_T, steps=10)
    else:
        sample = ddpm_sample(model, schedule, x_T, steps=10, generator=torch.Generator().manual_seed(6))
    x, t = model.last
    assert int(t[0]) == 0
    a0 = float(np.cumprod(1 - schedule.betas.numpy())[0])
    expected = (x - math.sqrt(1 - a0) * model.last_eps) / math.sqrt(a0)
    torch.testing.assert_close(sample, expected, rtol=1e-5, atol=1e-5)


def test_ddpm_draws_different_samples_and_ddim_is_deterministic():
    schedule = NoiseSchedule("cosine", 50)
    x_T = torch.randn(2, 7, generator=torch.Generator().manual_seed(5))
    a = ddpm_sample(DummyEps(), schedule, x_T, generator=torch.Generator().manual_seed(1))
    b = ddpm_sample(DummyEps(), schedule, x_T, generator=torch.Generator().manual_seed(2))
    assert (a - b).abs().max() > 1e-2
    torch.testing.assert_close(ddim_sample(DummyEps(), schedule, x_T), ddim_sample(DummyEps(), schedule, x_T))


def test_aggregate_samples_against_numpy():
    samples = torch.randn(4, 5, 3, 2, generator=torch.Generator().manual_seed(0))
    np.testing.assert_allclose(aggregate_samples(samples, "mean").numpy(), samples.numpy().mean(axis=1), rtol=1e-5)
    np.testing.assert_allclose(aggregate_samples(samples, "median").numpy(), np.median(samples.numpy(), axis=1))
    with pytest.raises(KinpredError):
        aggregate_samples(samples, "best")


def test_clip_x0_bounds_every_estimate_but_the_last():
    schedule = NoiseSchedule("cosine", 50)
    x_T = torch.randn(2, 7, generator=torch.Generator().manual_seed(5))
    seen = []

    def clip(x0):
        seen.append(x0.abs().max().item())
        return x0.clamp(-0.5, 0.5)

    wild = lambda x, t: 3.0 * torch.ones_like(x)  # noqa: E731  (an ε model far off: x̂_0 ≈ -3000 at t = 49)
    sample = ddim_sample(wild, schedule, x_T, steps=10, clip_x0=clip)
    assert len(seen) == 9 and max(seen) > 100 and sample.abs().max() < 1.0   # kept from blowing up
    # a model whose x̂_0 is 2 everywhere (ε derived from it): the last step's x̂_0 is the sample, unclipped
    def constant_x0(x, t):
        ab = schedule.alpha_bar(t).view(-1, 1)
        return (x - ab.sqrt() * 2.0) / (1 - ab).sqrt()

    torch.testing.assert_close(ddim_sample(constant_x0, schedule, x_T, steps=10, clip_x0=clip),
                               torch.full_like(x_T, 2.0))
    identity = ddim_sample(DummyEps(), schedule, x_T, steps=10, clip_x0=lambda x0: x0)
    torch.testing.assert_close(identity, ddim_sample(DummyEps(), schedule, x_T, steps=10))


def test_the_command_line_and_the_config_offer_every_sampler_the_model_has():
    # kinpred.choices lists the samplers without importing torch (for --help), the config's [sample] types them for
    # its checks: both must name the model's own
    import typing

    from kinpred.choices import SAMPLER_NAMES
    from kinpred.models.diffusion import SAMPLERS
    from kinpred.training.config import SampleConfig

    config_names = typing.get_args(typing.get_type_hints(SampleConfig)["sampler"])
    assert sorted(SAMPLER_NAMES) == sorted(SAMPLERS) == sorted(config_names)
