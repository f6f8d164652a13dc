"""Zero-Vel and Const-Vel: parameter-free baselines on pair features.

With the position representation these are exactly the paper's baselines (repeat the last observed pose;
extrapolate the last observed displacement). On angle representations they hold / extrapolate the features.
"""

from __future__ import annotations

import torch

from kinpred.errors import KinpredError
from kinpred.models.base import Predictor, StepOutput, check_window, gather_frames, last_observed_index


class _Baseline(Predictor):
    is_learned = False
    is_stochastic = False

    def __init__(self, dim: int, agents: int = 2):
        super().__init__()
        self.dim, self.agents = dim, agents

    def training_step(self, window: torch.Tensor, observed_mask: torch.Tensor) -> StepOutput:
        raise KinpredError(f"{self.name} has no parameters: there is nothing to train")

    def predict(self, window: torch.Tensor, observed_mask: torch.Tensor, samples: int = 1,
                steps: int | None = None, sampler: str = "ddim") -> torch.Tensor:
        check_window(window, observed_mask, self.agents, self.dim)
        prediction = self.extrapolate(window, observed_mask)
        return prediction[:, None].expand(-1, samples, -1, -1, -1)

    def extrapolate(self, window: torch.Tensor, observed_mask: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError


class ZeroVelocity(_Baseline):
    """Every unobserved frame repeats the agent's last observed frame."""

    name = "zero_vel"

    def extrapolate(self, window: torch.Tensor, observed_mask: torch.Tensor) -> torch.Tensor:
        return gather_frames(window, last_observed_index(observed_mask))


class ConstantVelocity(_Baseline):
    """x[t] = x[s] + (t - s) * (x[s] - x[s - 1]), s = the agent's last observed frame before t."""

    name = "const_vel"

    def extrapolate(self, window: torch.Tensor, observed_mask: torch.Tensor) -> torch.Tensor:
        return constant_velocity(window, observed_mask)


def constant_velocity(window: torch.Tensor, observed_mask: torch.Tensor, decay: float = 1.0) -> torch.Tensor:
    """(B, T, A, D) Const-Vel of window (B, T, A, D) under observed_mask (B, T, A): observed frames kept,
    x[t] = x[s] + (t - s) * (x[s] - x[s - 1]) after them, s = the agent's last observed frame before t.

    With decay γ < 1 the velocity fades by γ per frame: x[t] = x[s] + (γ + γ² + … + γ^(t-s)) (x[s] - x[s-1]),
    which stops after about γ / (1 - γ) frames' worth of the last velocity."""
    if not 0.0 < decay <= 1.0:
        raise KinpredError(f"const_vel: decay must be in (0, 1], got {decay}")
    last = last_observed_index(observed_mask)
    previous = (last - 1).clamp(min=0)
    if not bool(torch.gather(observed_mask, 1, previous).all()):
        raise KinpredError("const_vel needs two consecutive observed frames before each predicted span")
    frames = torch.arange(window.shape[1], device=window.device).view(1, -1, 1)
    elapsed = (frames - last).to(window.dtype)[..., None]
    if decay < 1.0:
        elapsed = decay * (1.0 - decay ** elapsed) / (1.0 - decay)
    held = gather_frames(window, last)
    return held + elapsed * (held - gather_frames(window, previous))
