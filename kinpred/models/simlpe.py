"""siMLPe (Guo et al., WACV 2023; dulucas/siMLPe) on pair features: both agents' D features per frame form
the spatial axis (A·D), the observed frames the temporal axis.

    DCT over the O observed frames → spatial FC → blocks × [x + LN_spatial(temporal FC(x))] → spatial FC
    → inverse DCT → first F frames + the last observed frame (residual)
Losses, as published: the mean per-joint L2 distance of the predicted future ("prediction"; loss = "mse"
takes the mean squared error instead, as kinpred did before) and the velocity loss ("velocity": the same
per-joint L2 of the error of frame-to-frame differences). A joint is a token of the representation.
All three of DCT, residual and velocity loss are on, as published (the HHI-Assist repository's copy had them
off). Only the plain mask (the first O frames of every agent observed) is supported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from kinpred.errors import KinpredError
from kinpred.losses import per_token_l2, token_matrix, velocity_loss
from kinpred.models.base import Predictor, StepOutput, check_window, copy_observed
from kinpred.models.dct import dct_matrix
from kinpred.models.masks import observed_mask as plain_mask


@dataclass
class SiMLPeConfig:
    """siMLPe hyper-parameters; defaults are the published Human3.6M configuration."""

    blocks: int = 48
    dct: bool = True
    residual: bool = True
    velocity: bool = True
    loss: str = "joint_l2"

    def validate(self, observed: int, future: int) -> None:
        """Refuses values out of range and windows siMLPe cannot predict (more future than observed frames)."""
        if future > observed:
            raise KinpredError(f"simlpe predicts at most as many frames as it observes: future {future} > "
                               f"observed {observed}")
        if self.blocks < 1:
            raise KinpredError(f"simlpe: blocks must be >= 1, got {self.blocks}")
        if self.loss not in ("joint_l2", "mse"):
            raise KinpredError(f"simlpe: loss must be 'joint_l2' or 'mse', got {self.loss!r}")


class SpatialLayerNorm(nn.Module):
    """siMLPe's LN: normalizes x (B, S, T) over the spatial axis S, with a learned scale and shift per S.

    Computed by torch's fused layer_norm on the transposed tensor (the values of siMLPe's mean / variance form to
    1e-6; forward and backward 2.8x as fast on the CPU, a siMLPe training update about 30% faster)."""

    def __init__(self, features: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.scale = nn.Parameter(torch.ones(1, features, 1))
        self.shift = nn.Parameter(torch.zeros(1, features, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        normalized = nn.functional.layer_norm(x.transpose(1, 2), (x.shape[1],), self.scale.view(-1),
                                              self.shift.view(-1), self.eps)
        return normalized.transpose(1, 2)


class GroupedTemporalFC(nn.Module):
    """One temporal FC (T, T) per group of consecutive spatial features of x (B, S, T): ``groups`` groups whose
    sizes differ by at most one (feature s is in group ⌊s·G / S⌋), each initialized as siMLPe's FC. With
    ``common``, group g's matrix is a common one plus its own (W + W_g, both starting at about 0): what the groups
    share is learned from every feature's gradient, what sets a group apart from its own.

    The groups are padded with a zero feature to one size m and mapped by one batched matrix product over the G
    groups (a training update of IDD with 16 groups took 1.5x as long with a (T, T) matrix gathered per feature);
    features are picked by index_select, whose backward adds where advanced indexing's sorts (the module's forward
    and backward about 20% faster)."""

    def __init__(self, features: int, frames: int, groups: int, common: bool = False):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(groups, frames, frames))
        for weight in self.weight.data:
            nn.init.xavier_uniform_(weight, gain=1e-8)
        self.bias = nn.Parameter(torch.zeros(groups, frames))
        self.common = nn.Parameter(torch.zeros(frames, frames)) if common else None
        group_of = torch.arange(features) * groups // features
        sizes = torch.bincount(group_of, minlength=groups)
        slot = torch.arange(features) - (torch.cumsum(sizes, 0) - sizes)[group_of]   # its place in its group
        members = torch.full((groups, int(sizes.max())), features)                   # `features`: the zero one
        members[group_of, slot] = torch.arange(features)
        self.register_buffer("members", members, persistent=False)                   # (G, m) feature indices
        self.register_buffer("place", group_of * members.shape[1] + slot, persistent=False)   # (S,) into G·m

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        (b, _, t), (groups, size) = x.shape, self.members.shape
        padded = torch.cat([x, x.new_zeros(b, 1, t)], dim=1)
        grouped = padded.index_select(1, self.members.view(-1)).view(b, groups, size, t)
        grouped = grouped.transpose(0, 1).reshape(groups, b * size, t)
        weight = self.weight if self.common is None else self.weight + self.common
        out = torch.baddbmm(self.bias[:, None], grouped, weight.transpose(1, 2))       # (G, B·m, T)
        return out.view(groups, b, size, t).transpose(0, 1).reshape(b, groups * size, t).index_select(1, self.place)


class MLPBlock(nn.Module):
    """x + LN_spatial(temporal FC(x)) on x (B, S, T); the FC starts near zero (xavier gain 1e-8).

    groups: 1 is siMLPe's block, one temporal FC shared by every spatial feature; G > 1 gives each of G groups
    of features its own (:class:`GroupedTemporalFC`, with ``common`` a common FC plus its own), so that features
    may extrapolate in time unlike others."""

    def __init__(self, features: int, frames: int, groups: int = 1, common: bool = False):
        super().__init__()
        if not 1 <= groups <= features:
            raise KinpredError(f"temporal groups must be in [1, {features}] (the spatial features), got {groups}")
        if common and groups == 1:
            raise KinpredError("a common temporal FC needs groups > 1 (one FC is already common to every feature)")
        if groups == 1:
            self.temporal_fc = nn.Linear(frames, frames)
            nn.init.xavier_uniform_(self.temporal_fc.weight, gain=1e-8)
            nn.init.zeros_(self.temporal_fc.bias)
        else:
            self.temporal_fc = GroupedTemporalFC(features, frames, groups, common)
        self.norm = SpatialLayerNorm(features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.norm(self.temporal_fc(x))


class SiMLPe(Predictor):
    """siMLPe predicting F future frames of all agents from O observed frames, (B, T = O + F, A, D)."""

    is_learned = True
    is_stochastic = False

    def __init__(self, config: SiMLPeConfig, dim: int, observed: int, future: int, agents: int = 2,
                 token_slices: Sequence[slice] | None = None):
        super().__init__()
        config.validate(observed, future)
        self.config, self.dim, self.agents = config, dim, agents
        self.observed, self.future = observed, future
        features = agents * dim
        self.register_buffer("dct", dct_matrix(observed), persistent=False)   # (O, O), orthogonal
        self.register_buffer("plain_mask", plain_mask(observed + future, observed, agents), persistent=False)
        slices = token_slices or [slice(d, d + 1) for d in range(dim)]
        self.register_buffer("tokens", token_matrix(slices, dim), persistent=False)   # (D, K) joints
        self.fc_in = nn.Linear(features, features)
        self.blocks = nn.Sequential(*(MLPBlock(features, observed) for _ in range(config.blocks)))
        self.fc_out = nn.Linear(features, features)
        nn.init.xavier_uniform_(self.fc_out.weight, gain=1e-8)
        nn.init.zeros_(self.fc_out.bias)

    def _check(self, window: torch.Tensor, observed_mask: torch.Tensor) -> None:
        check_window(window, observed_mask, self.agents, self.dim)
        if window.shape[1] != self.observed + self.future or not bool((observed_mask == self.plain_mask).all()):
            raise KinpredError(f"simlpe supports only the plain setting: {self.observed} observed frames of "
                               f"every agent in a {self.observed + self.future}-frame window")

    def forecast(self, history: torch.Tensor) -> torch.Tensor:
        """(B, F, A, D) future from the observed history (B, O, A, D)."""
        b = history.shape[0]
        if self.ablate_network:
            return history[:, -1:].expand(-1, self.future, -1, -1)
        x = history.flatten(2)                                                # (B, O, S)
        if self.config.dct:
            x = self.dct @ x
        x = self.fc_in(x).transpose(1, 2)                                     # (B, S, O)
        x = self.fc_out(self.blocks(x).transpose(1, 2))                       # (B, O, S)
        if self.config.dct:
            x = self.dct.T @ x
        x = x[:, :self.future]
        if self.config.residual:
            x = x + history[:, -1:].flatten(2)
        return x.view(b, self.future, self.agents, self.dim)

    def _window(self, window: torch.Tensor) -> torch.Tensor:
        history = window[:, :self.observed]
        return torch.cat([history, self.forecast(history)], dim=1)

    def training_step(self, window: torch.Tensor, observed_mask: torch.Tensor) -> StepOutput:
        self._check(window, observed_mask)
        estimate = self._window(window)
        future, target = estimate[:, self.observed:], window[:, self.observed:]
        if self.config.loss == "mse":
            losses = {"prediction": ((future - target) ** 2).mean()}
        else:
            losses = {"prediction": per_token_l2(future - target, self.tokens).mean()}
        if self.config.velocity:
            # the velocity includes the step from the last observed frame into the first predicted one
            pred, true = estimate[:, self.observed - 1:], window[:, self.observed - 1:]
            if self.config.loss == "mse":   # the former loss: L2 over all of an agent's features
                losses["velocity"] = velocity_loss(pred, true, time_dim=-3)
            else:
                losses["velocity"] = per_token_l2(torch.diff(pred - true, dim=1), self.tokens).mean()
        return StepOutput(losses=losses, estimate=estimate)

    @torch.no_grad()
    def predict(self, window: torch.Tensor, observed_mask: torch.Tensor, samples: int = 1,
                steps: int | None = None, sampler: str = "ddim") -> torch.Tensor:
        self._check(window, observed_mask)
        prediction = copy_observed(self._window(window), window, observed_mask)
        return prediction[:, None].expand(-1, samples, -1, -1, -1)
