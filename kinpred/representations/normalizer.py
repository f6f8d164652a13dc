"""Per-feature standardization of pair features, fitted on the training split and saved with a run."""

from __future__ import annotations

import torch

from kinpred.errors import KinpredError

DEFAULT_MIN_STD = 1e-4


class Normalizer:
    """x -> (x - mean) / std, with mean and std (A, D): one value per agent and feature.

    Features that are constant on the training data (e.g. the caregiver's root x at the canonical frame)
    get std = ``min_std`` instead of 0.
    """

    def __init__(self, mean: torch.Tensor, std: torch.Tensor):
        if mean.shape != std.shape:
            raise KinpredError(f"normalizer mean {tuple(mean.shape)} and std {tuple(std.shape)} differ in shape")
        if not bool(torch.all(std > 0)):
            raise KinpredError("normalizer std must be positive")
        self.mean = mean
        self.std = std

    @classmethod
    def fit(cls, features: torch.Tensor, min_std: float = DEFAULT_MIN_STD) -> "Normalizer":
        """Statistics over windows and frames of training features (N, T, A, D), computed in float64."""
        if features.dim() != 4 or features.shape[0] * features.shape[1] == 0:
            raise KinpredError(f"normalizer needs non-empty features (N, T, A, D), got {tuple(features.shape)}")
        if not bool(torch.isfinite(features).all()):
            raise KinpredError("normalizer features contain NaN or infinite values")
        flat = features.reshape(-1, *features.shape[2:]).double()
        mean = flat.mean(0)
        std = flat.std(0, unbiased=False).clamp_min(min_std)
        return cls(mean.to(features.dtype), std.to(features.dtype))

    def normalize(self, features: torch.Tensor) -> torch.Tensor:
        """(..., A, D) -> normalized (..., A, D)."""
        return (features - self.mean.to(features)) / self.std.to(features)

    def denormalize(self, features: torch.Tensor) -> torch.Tensor:
        """Normalized (..., A, D) -> features (..., A, D)."""
        return features * self.std.to(features) + self.mean.to(features)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"mean": self.mean.detach().cpu().clone(), "std": self.std.detach().cpu().clone()}

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> "Normalizer":
        missing = {"mean", "std"} - set(state)
        if missing:
            raise KinpredError(f"normalizer state lacks {', '.join(sorted(missing))}")
        return cls(torch.as_tensor(state["mean"]), torch.as_tensor(state["std"]))
