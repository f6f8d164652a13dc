"""Per-feature standardization of pair features, fitted on the training split and saved with a run."""

from __future__ import annotations

from collections.abc import Iterable

import torch

from kinpred.errors import KinpredError

DEFAULT_MIN_STD = 1e-4


class Normalizer:
    """x -> (x - mean) / std, with mean and std (A, D): one value per agent and feature.

    Features that are constant on the training data (e.g. the first agent's root x at the canonical frame)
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
    def fit(cls, features: torch.Tensor | Iterable[torch.Tensor],
            min_std: float | torch.Tensor = DEFAULT_MIN_STD) -> "Normalizer":
        """Statistics over windows and frames of training features (N, T, A, D); std is at least ``min_std``
        (a number, or one per feature (D,): a representation's ``feature_floor``).

        ``features`` is one tensor or an iterable of batches (n, T, A, D), so a whole training split need not
        be in memory at once; sums are accumulated in float64.
        """
        batches = [features] if isinstance(features, torch.Tensor) else features
        count, total, total_sq, dtype = 0, None, None, None
        for batch in batches:
            if batch.dim() != 4:
                raise KinpredError(f"normalizer needs features (N, T, A, D), got {tuple(batch.shape)}")
            if not bool(torch.isfinite(batch).all()):
                raise KinpredError("normalizer features contain NaN or infinite values")
            flat = batch.reshape(-1, *batch.shape[2:]).double()
            if total is None:
                total, total_sq, dtype = flat.new_zeros(flat.shape[1:]), flat.new_zeros(flat.shape[1:]), batch.dtype
            elif flat.shape[1:] != total.shape:
                raise KinpredError(f"normalizer batches differ in shape: {tuple(batch.shape[2:])} vs "
                                   f"{tuple(total.shape)}")
            count += flat.shape[0]
            total, total_sq = total + flat.sum(0), total_sq + (flat ** 2).sum(0)
        if count == 0:
            raise KinpredError("normalizer needs at least one frame of training features")
        mean = total / count
        floor = torch.as_tensor(min_std, dtype=torch.float64)
        std = torch.maximum((total_sq / count - mean ** 2).clamp_min(0).sqrt(), floor)
        return cls(mean.to(dtype), std.to(dtype))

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
