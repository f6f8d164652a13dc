"""IDD: the interaction-aware CSDI-style conditional diffusion model of HHI-Assist (and TCD, its one-agent twin).

The denoiser works on a grid of K feature tokens × L time positions with `channels` channels each:

    input (observed values masked, noisy unobserved values) → per-token linear → ReLU
    blocks × [ + step embedding → temporal transformer layer (over L) → feature transformer layer (over K)
               → + side information → gated activation sigmoid·tanh → residual (x + r) / √2, skip ]
    Σ skip / √blocks → linear → ReLU → per-token linear (zero-initialized) → ε̂ (or x̂_0, plus the optional
    condition skip: a linear map over the condition's L positions)

Side information per (token, position): sinusoidal frame embedding (frame_embedding), learned token
embedding (feature_embedding) and the observation-mask channel, projected in every block.

Tokens: "scalar" is the paper's model — one token per coordinate of both people (K = A·D), shared input
and output projections. "joint" gives each (agent, joint) one token (K = A·J, J = len(token_slices)), its
slice of features embedded by a linear of its own (the root token may be wider than the others).
interaction=False is TCD: agents are folded into the batch, so the feature attention never sees the partner.

Time: "frames" denoises the L = T frames of the window, the observed entries entering as the condition
(CSDI). "dct" denoises, instead, the first L = dct_coefficients DCT coefficients over the window of the
residual to the held observation (each agent's last observed frame repeated, as siMLPe's residual); the
condition is the DCT of that held observation and of the mask. Every coefficient depends on the unobserved
frames, so all of them are denoised; observed frames are copied back after the inverse DCT.
"future" (kinpred's default) needs the mean path (kinpred.models.mean_path, mean_path_blocks > 0): a
siMLPe-style network predicts the window's mean from the observed frames of both agents, fitted by its own
siMLPe losses; the diffusion denoises the L = dct_coefficients DCT coefficients over the F FUTURE frames
only of what that mean misses (so the first future frames are not smeared by a basis over the observed
ones), conditioned on the mean's own future (same basis) and the mask.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from kinpred.errors import KinpredError
from kinpred.losses import diffusion_mse, per_token_l2, token_matrix
from kinpred.models.base import Predictor, StepOutput, check_window, copy_observed, hold_last_observed
from kinpred.models.baselines import constant_velocity
from kinpred.models.dct import dct_matrix
from kinpred.models.diffusion import SAMPLERS, NoiseSchedule
from kinpred.models.masks import counted_agents
from kinpred.models.mean_path import MeanPath


@dataclass
class IDDConfig:
    """IDD hyper-parameters. The defaults are the paper's model (HHI-Assist and its official code);
    ``IDDConfig.fast()`` is kinpred's default for CPUs (configs/idd.toml).

    tokens: "scalar" (paper) | "joint"; interaction: False = TCD; time_basis: "frames" (paper) | "dct" with
    dct_coefficients; prediction: what the network outputs, "eps" (paper) or "x0" (ε derived from it);
    condition_skip (x0 only): add to x̂_0 a learned linear map over the L positions of the condition, one per
    agent and feature (a linear predictor, like siMLPe's temporal FC), fitted to x_0 by a loss of its own
    ("condition_skip"), so that the network learns only what a linear predictor misses (without it, the
    network learns E[x_0 | condition] slowly: at a CPU budget, its x̂_0 from pure noise was no better than 0).
    Its gradient comes from its own loss only (it is detached in x̂_0).
    mean_path_blocks: siMLPe blocks of the mean path (0 = none; time_basis "future" needs one).
    mean_path_width: the mean path's hidden features per feature it predicts (kinpred.models.mean_path; > 0, a
    fraction narrows it); TCD with 2 has a two-agent IDD's hidden width. mean_path_gated: its input holds
    observed values and held copies in separate channels (for delayed coupling, where a frame is observed for one
    agent and held for the other).
    mean_path_groups: temporal FCs per mean-path block, one per group of its hidden features (1: siMLPe's one
    shared FC; kinpred.models.mean_path); mean_path_group_every (groups > 1): only every k-th block is grouped, the
    first included (the others keep one FC); mean_path_common_fc (groups > 1): each group's FC is a common FC plus
    its own.
    clip_x0: the sampler clips x̂_0 to the training targets' range at every step but the last ("range"),
    or never ("none").
    mean_prior: what the mean path's output is added to: the held observation ("held", siMLPe's residual) or
    the Const-Vel extrapolation of the last two frames ("const_vel"), both from the frames every agent is
    observed (under delayed coupling the partner's extra frames are the mean path's input only).
    prior_velocity_decay (const_vel): the Const-Vel prior's velocity fades by this factor per frame (1 = none;
    kinpred.models.baselines.constant_velocity), so the prior is right in the first frames without running away
    over a second.
    diffusion_windows (with the mean path): the diffusion loss on only this many windows of each (shuffled)
    batch, 0 = all; the mean path trains on all of them (the denoiser costs most of a step on a CPU).
    """

    blocks: int = 4
    channels: int = 64
    heads: int = 8
    ff: int = 64
    step_embedding: int = 128
    frame_embedding: int = 128
    feature_embedding: int = 16
    schedule: str = "cosine"
    steps: int = 50
    tokens: str = "scalar"
    interaction: bool = True
    time_basis: str = "frames"
    dct_coefficients: int = 16
    prediction: str = "eps"
    condition_skip: bool = False
    dropout: float = 0.1
    mean_path_blocks: int = 0
    mean_path_width: float = 1.0
    mean_path_gated: bool = False
    mean_path_groups: int = 1
    mean_path_group_every: int = 1
    mean_path_common_fc: bool = False
    clip_x0: str = "range"
    diffusion_windows: int = 0
    mean_prior: str = "held"
    prior_velocity_decay: float = 1.0

    @classmethod
    def fast(cls, **overrides) -> "IDDConfig":
        """kinpred's default: joint tokens, 1 block, x0-prediction of the residual to an 8-block mean path over
        8 DCT coefficients of the future, no clipping (chosen by measurement; see the README's Models section)."""
        fast = dict(blocks=1, tokens="joint", time_basis="future", dct_coefficients=8, prediction="x0",
                    mean_path_blocks=8, clip_x0="none")
        return cls(**{**fast, **overrides})

    def validate(self, observed: int, future: int) -> None:
        """Refuses values out of range and combinations IDD cannot build for windows of observed + future frames."""
        frames = observed + future
        if self.tokens not in ("joint", "scalar"):
            raise KinpredError(f"idd: tokens must be 'joint' or 'scalar', got {self.tokens!r}")
        if self.time_basis not in ("frames", "dct", "future"):
            raise KinpredError(f"idd: time_basis must be 'frames', 'dct' or 'future', got {self.time_basis!r}")
        if (self.time_basis == "future") != (self.mean_path_blocks > 0):
            raise KinpredError("idd: time_basis = 'future' and mean_path_blocks > 0 go together")
        if self.mean_path_blocks < 0:
            raise KinpredError(f"idd: mean_path_blocks must be >= 0, got {self.mean_path_blocks}")
        if self.mean_path_width <= 0:
            raise KinpredError(f"idd: mean_path_width must be > 0, got {self.mean_path_width}")
        if self.mean_path_groups < 1:
            raise KinpredError(f"idd: mean_path_groups must be >= 1, got {self.mean_path_groups}")
        if self.mean_path_group_every < 1:
            raise KinpredError(f"idd: mean_path_group_every must be >= 1, got {self.mean_path_group_every}")
        if self.mean_path_groups == 1 and (self.mean_path_group_every > 1 or self.mean_path_common_fc):
            raise KinpredError("idd: mean_path_group_every > 1 and mean_path_common_fc need mean_path_groups > 1")
        if self.condition_skip and self.time_basis == "future":
            raise KinpredError("idd: condition_skip and the mean path exclude each other")
        if self.diffusion_windows < 0 or (self.diffusion_windows and not self.mean_path_blocks):
            raise KinpredError("idd: diffusion_windows must be >= 0, and > 0 only with the mean path")
        if self.mean_prior not in ("held", "const_vel"):
            raise KinpredError(f"idd: mean_prior must be 'held' or 'const_vel', got {self.mean_prior!r}")
        if not 0.0 < self.prior_velocity_decay <= 1.0 or (self.prior_velocity_decay < 1.0
                                                            and self.mean_prior != "const_vel"):
            raise KinpredError(f"idd: prior_velocity_decay must be in (0, 1], and < 1 only with mean_prior = "
                               f"'const_vel', got {self.prior_velocity_decay}")
        if self.clip_x0 not in ("range", "none"):
            raise KinpredError(f"idd: clip_x0 must be 'range' or 'none', got {self.clip_x0!r}")
        if self.prediction not in ("eps", "x0"):
            raise KinpredError(f"idd: prediction must be 'eps' or 'x0', got {self.prediction!r}")
        if self.condition_skip and self.prediction != "x0":
            raise KinpredError("idd: condition_skip needs prediction = 'x0' (it adds to x̂_0)")
        if self.channels % self.heads:
            raise KinpredError(f"idd: channels ({self.channels}) must be a multiple of heads ({self.heads})")
        for name in ("blocks", "channels", "heads", "ff", "step_embedding", "frame_embedding",
                     "feature_embedding", "steps"):
            if getattr(self, name) < 1:
                raise KinpredError(f"idd: {name} must be >= 1, got {getattr(self, name)}")
        if self.step_embedding % 2 or self.frame_embedding % 2:
            raise KinpredError("idd: step_embedding and frame_embedding must be even")
        span = future if self.time_basis == "future" else frames   # the frames the DCT runs over
        if self.time_basis != "frames" and not 1 <= self.dct_coefficients <= span:
            raise KinpredError(f"idd: dct_coefficients must be in [1, {span}] with time_basis {self.time_basis!r}, "
                               f"got {self.dct_coefficients}")


def sinusoidal_embedding(positions: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """(..., dim) Transformer position embedding of positions (...): sin at even, cos at odd channels."""
    frequencies = max_period ** (-torch.arange(0, dim, 2, dtype=torch.float32, device=positions.device) / dim)
    angles = positions[..., None].float() * frequencies
    return torch.stack([angles.sin(), angles.cos()], dim=-1).flatten(-2)


class StepEmbedding(nn.Module):
    """CSDI's diffusion-step embedding: 64 log-spaced sin/cos frequencies → 2 × (linear, SiLU)."""

    def __init__(self, dim: int):
        super().__init__()
        half = dim // 2
        self.register_buffer("frequencies", 10.0 ** (torch.arange(half) / max(half - 1, 1) * 4.0),
                             persistent=False)
        self.mlp = nn.Sequential(nn.Linear(dim, dim), nn.SiLU(), nn.Linear(dim, dim), nn.SiLU())

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        """(B, dim) from t (B,) long."""
        angles = t[:, None].float() * self.frequencies
        return self.mlp(torch.cat([angles.sin(), angles.cos()], dim=-1))


class TokenLinear(nn.Module):
    """A linear map per token group: (..., K, W_in) → (..., K, W_out); groups = K, or 1 (shared by all)."""

    def __init__(self, groups: int, width_in: int, width_out: int, zero_init: bool = False):
        super().__init__()
        bound = 1 / math.sqrt(width_in)
        self.weight = nn.Parameter(torch.empty(groups, width_in, width_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(groups, width_out).uniform_(-bound, bound))
        if zero_init:
            nn.init.zeros_(self.weight)
            nn.init.zeros_(self.bias)

    def forward(self, x: torch.Tensor, rows: slice = slice(None), bias: bool = True) -> torch.Tensor:
        """x (..., K, W) times the weight's ``rows`` (x is that part of the input), plus the bias if asked."""
        weight = self.weight[:, rows]
        out = x @ weight[0] if weight.shape[0] == 1 else torch.einsum("...kw,kwo->...ko", x, weight)
        return out + self.bias if bias else out


class ResidualBlock(nn.Module):
    """One CSDI residual block on h (B, K, L, C) with the block's side term (B, K, L, 2C)."""

    def __init__(self, config: IDDConfig):
        super().__init__()
        c = config.channels

        def layer() -> nn.TransformerEncoderLayer:
            return nn.TransformerEncoderLayer(c, config.heads, config.ff, config.dropout, activation="gelu",
                                              batch_first=True)

        self.step_projection = nn.Linear(config.step_embedding, c)
        self.time_layer, self.feature_layer = layer(), layer()
        self.mid_projection = nn.Linear(c, 2 * c)
        self.output_projection = nn.Linear(c, 2 * c)

    def forward(self, h: torch.Tensor, step: torch.Tensor, side: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """h (B, K, L, C), step (B, E_step), side (B, K, L, 2C) → (residual output, skip), both (B, K, L, C)."""
        b, k, l, c = h.shape
        y = h + self.step_projection(step)[:, None, None, :]
        if l > 1:
            y = self.time_layer(y.reshape(b * k, l, c)).reshape(b, k, l, c)
        if k > 1:
            y = self.feature_layer(y.transpose(1, 2).reshape(b * l, k, c)).reshape(b, l, k, c).transpose(1, 2)
        gate, value = (self.mid_projection(y) + side).chunk(2, dim=-1)
        residual, skip = self.output_projection(torch.sigmoid(gate) * torch.tanh(value)).chunk(2, dim=-1)
        return (h + residual) / math.sqrt(2.0), skip


class Denoiser(nn.Module):
    """The network's output (B, L, A, D) from the noisy input (B, L, A, D) and the diffusion step t (B,), given
    the condition (B, L, A, D) and the mask side channel (B, L, A) through ``encode_condition``."""

    def __init__(self, config: IDDConfig, dim: int, token_slices: Sequence[slice], positions: int, agents: int):
        super().__init__()
        self.config, self.agents = config, agents
        slices = [slice(d, d + 1) for d in range(dim)] if config.tokens == "scalar" else list(token_slices)
        covered = sorted(d for s in slices for d in range(dim)[s])
        if covered != list(range(dim)):
            raise KinpredError(f"idd: token_slices must partition the {dim} features, got {slices}")
        width = max(len(range(dim)[s]) for s in slices)
        index = torch.zeros(len(slices), width, dtype=torch.long)
        valid = torch.zeros(len(slices), width, dtype=torch.bool)
        for token, s in enumerate(slices):
            features = list(range(dim)[s])
            index[token, :len(features)] = torch.tensor(features)
            valid[token, :len(features)] = True
        self.register_buffer("token_index", index, persistent=False)        # (K_a, W) feature of each slot
        self.register_buffer("token_valid", valid, persistent=False)        # (K_a, W)
        # feature d sits at flat slot feature_slot[d] of the (K_a * W) token grid
        self.register_buffer("feature_slot", torch.nonzero(valid.flatten())[:, 0][
            torch.argsort(index[valid])], persistent=False)
        tokens, groups = len(slices), 1 if config.tokens == "scalar" else len(slices)
        c = config.channels
        self.input_projection = TokenLinear(groups, 2 * width, c)
        self.step_embedding = StepEmbedding(config.step_embedding)
        self.register_buffer("frame_embedding", sinusoidal_embedding(torch.arange(positions),
                                                                     config.frame_embedding), persistent=False)
        self.token_embedding = nn.Embedding(agents * tokens, config.feature_embedding)
        side = config.frame_embedding + config.feature_embedding + 1
        self.side_projections = nn.ModuleList(nn.Linear(side, 2 * c) for _ in range(config.blocks))
        self.blocks = nn.ModuleList(ResidualBlock(config) for _ in range(config.blocks))
        self.skip_projection = nn.Linear(c, c)
        self.output_projection = TokenLinear(groups, c, width, zero_init=True)
        # config.condition_skip: x̂_0 += a linear map of the condition along the L positions, per agent and
        # feature: weight (A, D, L_in, L_out), bias (L_out, A, D); zero at first
        self.condition_skip_weight = self.condition_skip_bias = None
        if config.condition_skip:
            self.condition_skip_weight = nn.Parameter(torch.zeros(agents, dim, positions, positions))
            self.condition_skip_bias = nn.Parameter(torch.zeros(positions, agents, dim))

    def to_tokens(self, x: torch.Tensor) -> torch.Tensor:
        """(B, L, A, D) → (B, A, K_a, L, W), padding slots zero."""
        tokens = x[..., self.token_index] * self.token_valid
        return tokens.permute(0, 2, 3, 1, 4)

    def from_tokens(self, tokens: torch.Tensor) -> torch.Tensor:
        """(B, A, K_a, L, W) → (B, L, A, D)."""
        b, a, k, l, w = tokens.shape
        return tokens.permute(0, 3, 1, 2, 4).reshape(b, l, a, k * w)[..., self.feature_slot]

    def side_terms(self, side_mask: torch.Tensor) -> list[torch.Tensor]:
        """Per block (B, A·K_a, L, 2C): the block's projection of [frame emb, token emb, mask], computed as
        the sum of its three parts (identical to projecting the concatenation, without building it)."""
        e_frame, e_token = self.config.frame_embedding, self.config.feature_embedding
        mask = side_mask.permute(0, 2, 1)[:, :, None, :, None]              # (B, A, 1, L, 1)
        terms = []
        for projection in self.side_projections:
            w_frame, w_token, w_mask = projection.weight.split([e_frame, e_token, 1], dim=1)
            frame = self.frame_embedding @ w_frame.T                          # (L, 2C)
            token = (self.token_embedding.weight @ w_token.T + projection.bias).view(self.agents, -1, 1,
                                                                                     frame.shape[-1])
            term = token + frame + mask * w_mask[:, 0]                        # (B, A, K_a, L, 2C)
            terms.append(term.flatten(1, 2))
        return terms

    def encode_condition(self, condition: torch.Tensor, side_mask: torch.Tensor):
        """What stays fixed over the sampling steps: the condition's share of the input projection
        (B, A, K_a, L, C), bias included, the per-block side terms, and the condition skip (B, L, A, D) or None."""
        width = self.token_index.shape[1]
        tokens = self.to_tokens(condition).transpose(-2, -3)
        share = self.input_projection(tokens, rows=slice(0, width)).transpose(-2, -3)
        skip = None
        if self.condition_skip_weight is not None:
            skip = torch.einsum("adlm,blad->bmad", self.condition_skip_weight, condition) + self.condition_skip_bias
        return share, self.side_terms(side_mask), skip

    def forward(self, noisy: torch.Tensor, t: torch.Tensor, encoded) -> torch.Tensor:
        """ε̂ or x̂_0 (B, L, A, D) from noisy (B, L, A, D), t (B,) and ``encode_condition``'s output."""
        b, l, a, _ = noisy.shape
        condition_share, sides, condition_skip = encoded
        width = self.token_index.shape[1]
        tokens = self.to_tokens(noisy).transpose(-2, -3)
        noisy_share = self.input_projection(tokens, rows=slice(width, None), bias=False).transpose(-2, -3)
        h = torch.relu(condition_share + noisy_share)                        # (B, A, K_a, L, C)
        k = h.shape[2]
        step = self.step_embedding(t)
        if self.config.interaction:
            h = h.flatten(1, 2)                                               # (B, A·K_a, L, C)
        else:                                                                 # TCD: one agent per sequence
            h = h.flatten(0, 1)                                               # (B·A, K_a, L, C)
            step = step.repeat_interleave(a, dim=0)
            sides = [s.reshape(b * a, k, l, -1) for s in sides]
        skip = 0
        for block, side in zip(self.blocks, sides):
            h, s = block(h, step, side)
            skip = skip + s
        h = torch.relu(self.skip_projection(skip / math.sqrt(len(self.blocks))))
        h = h.reshape(b, a, k, l, -1)
        out = self.output_projection(h.transpose(-2, -3)).transpose(-2, -3)  # (B, A, K_a, L, W)
        out = self.from_tokens(out)
        # detached: the skip is fitted by its own loss, the network learns what it misses
        return out if condition_skip is None else out + condition_skip.detach()


class IDD(Predictor):
    """IDD (interaction=True) or TCD (interaction=False) on normalized pair features (B, T, A, D)."""

    is_learned = True
    is_stochastic = True
    running_maxima = ("x0_bound",)

    def __init__(self, config: IDDConfig, dim: int, token_slices: Sequence[slice], observed: int, future: int,
                 agents: int = 2):
        super().__init__()
        frames = observed + future
        config.validate(observed, future)
        self.config, self.dim, self.agents, self.frames, self.observed = config, dim, agents, frames, observed
        self.schedule = NoiseSchedule(config.schedule, config.steps)
        positions = frames if config.time_basis == "frames" else config.dct_coefficients
        if config.time_basis != "frames":
            span = future if config.time_basis == "future" else frames
            self.register_buffer("dct", dct_matrix(span, positions), persistent=False)  # (L, span)
        self.mean_path = None
        if config.mean_path_blocks:
            self.mean_path = MeanPath(dim, frames, agents, config.mean_path_blocks, config.interaction,
                                      config.mean_path_width, config.mean_path_gated, config.mean_path_groups,
                                      config.mean_path_group_every, config.mean_path_common_fc)
            self.register_buffer("tokens", token_matrix(token_slices, dim), persistent=False)  # (D, K)
        self.denoiser = Denoiser(config, dim, token_slices, positions, agents)
        # largest |x_0| per entry of the diffusion space seen in training: the sampler may clip x̂_0 to it
        self.register_buffer("x0_bound", torch.full((positions, agents, dim), -math.inf))
        if self.mean_path is not None:
            # RMS of the mean's error per future frame and feature (a running average over training batches):
            # the diffusion denoises the residual divided by it, unit-scaled, and small where the mean is
            # sure (the first frames), so that its errors are not spread onto them by the DCT
            self.register_buffer("residual_rms", torch.ones(future, agents, dim))

    def _span(self, x: torch.Tensor) -> torch.Tensor:
        """The frames the DCT runs over: the future ("future") or the whole window ("dct")."""
        return x[:, self.observed:] if self.config.time_basis == "future" else x

    def _prepare(self, window: torch.Tensor, observed_mask: torch.Tensor):
        """The denoiser's condition (B, L, A, D) and mask channel (B, L, A), and the base the diffusion's
        residual is added to: None ("frames"), the held observation ("dct") or the mean path's window."""
        mask = observed_mask.to(window.dtype)
        if self.config.time_basis == "frames":
            return window * mask[..., None], mask, None
        held = hold_last_observed(window, observed_mask)
        side_mask = torch.einsum("lt,bta->bla", self.dct, self._span(mask))
        if self.mean_path is None:
            return self._dct(held), side_mask, held
        # The prior runs from the frames every agent is observed (the plain mask: each agent's own); a partner's
        # extra frames (delayed coupling) reach the mean path only as input. So one near-linear map serves every
        # mask: more observations add to its input, the reference its output is added to does not move.
        common = observed_mask.all(dim=-1, keepdim=True).expand_as(observed_mask)
        prior = (hold_last_observed(window, common) if self.config.mean_prior == "held"
                 else constant_velocity(window, common, self.config.prior_velocity_decay))
        base = prior if self.ablate_network else prior + self.mean_path(held, observed_mask)
        return self._dct((base - held).detach()), side_mask, base

    def _dct(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("lt,btad->blad", self.dct, self._span(x))

    def _denoise(self, x_t, t, encoded, observed_mask) -> tuple[torch.Tensor, torch.Tensor]:
        """(ε̂, x̂_0) at step t (B,), whichever of the two the network predicts."""
        noisy = x_t * (~observed_mask)[..., None] if self.config.time_basis == "frames" else x_t
        out = self.denoiser(noisy, t, encoded)
        if self.config.prediction == "eps":
            return out, self.schedule.x0_from_eps(x_t, t, out)
        return self.schedule.eps_from_x0(x_t, t, out), out

    def _to_window(self, z: torch.Tensor, window: torch.Tensor, observed_mask: torch.Tensor, base) -> torch.Tensor:
        """(B, T, A, D) window from a clean value z in the diffusion space, observed entries copied."""
        if self.config.time_basis != "frames":
            residual = torch.einsum("lt,blad->btad", self.dct, z)
            if self.config.time_basis == "future":
                residual = torch.cat([torch.zeros_like(base[:, :self.observed]), self.residual_rms * residual],
                                     dim=1)
            z = base + residual
        return copy_observed(z, window, observed_mask)

    def _mean_path_losses(self, base: torch.Tensor, window: torch.Tensor, observed_mask: torch.Tensor,
                          counted: torch.Tensor) -> dict:
        """siMLPe's losses on the mean: per-joint (token) L2 on the unobserved entries ("mean_path") and
        the per-joint L2 of the velocity error from the last observed frame on ("mean_velocity"), each on the
        agents the window counts, counted (B, A) (:func:`kinpred.models.masks.counted_agents`)."""
        estimate = copy_observed(base, window, observed_mask)
        unobserved = ((~observed_mask) & counted[:, None]).to(window.dtype)
        error = per_token_l2(estimate - window, self.tokens).mean(-1)                 # (B, T, A)
        velocity = per_token_l2(torch.diff(estimate[:, self.observed - 1:] - window[:, self.observed - 1:], dim=1),
                                self.tokens)                                          # (B, T', A, K)
        if not bool(counted.all()):
            velocity = velocity[counted[:, None].expand(velocity.shape[:3])]
        return {"mean_path": (error * unobserved).sum() / unobserved.sum().clamp_min(1),
                "mean_velocity": velocity.mean()}

    def training_step(self, window: torch.Tensor, observed_mask: torch.Tensor) -> StepOutput:
        """The "diffusion" loss at a random step: MSE of ε̂ (prediction="eps") or of x̂_0 ("x0") on the
        unobserved entries ("frames") or on all DCT coefficients ("dct", "future"), of the agents the window
        counts (:func:`kinpred.models.masks.counted_agents`; the others' residual is 0); with condition_skip, also
        the "condition_skip" loss, the MSE of the skip alone against x_0 on the same entries; with the mean
        path, its own losses (``_mean_path_losses``), the diffusion's x_0 being the residual to the
        (detached) mean. The estimate for joint-space losses is x̂_0 decoded; under ε-prediction its error
        is scaled by √ᾱ_t (x_0 + √ᾱ_t (x̂_0 − x_0) = x_0 − √(1−ᾱ_t)(ε̂ − ε)), so that an FK loss is not
        amplified by 1/√ᾱ_t (about 1000 at the last step of the cosine schedule)."""
        check_window(window, observed_mask, self.agents, self.dim)
        condition, side_mask, base = self._prepare(window, observed_mask)
        # the agents whose future counts (under delayed coupling the target: counted_agents); the others'
        # residual is 0, as an observed entry's
        counted = counted_agents(observed_mask)
        losses = {} if self.mean_path is None else self._mean_path_losses(base, window, observed_mask, counted)
        # the windows the diffusion loss sees (all, or the first diffusion_windows); the estimate of the
        # others is the mean
        full = window, observed_mask, base
        n = self.config.diffusion_windows or window.shape[0]
        window, observed_mask, condition, side_mask, base, counted = (
            None if x is None else x[:n] for x in (window, observed_mask, condition, side_mask, base, counted))
        if self.mean_path is None:
            x0 = window if base is None else self._dct((window - base.detach()) * counted[:, None, :, None])
        else:
            # observed entries (a partner seen longer under delayed coupling) are copied, not predicted: their
            # residual is 0, so that neither the RMS nor the denoiser spends itself on them
            unobserved = ((~observed_mask) & counted[:, None])[:, self.observed:, :, None].to(window.dtype)
            residual = (window - base.detach())[:, self.observed:] * unobserved
            if self.training:
                with torch.no_grad():   # entries observed in every window of the batch keep their RMS
                    count = unobserved.sum(dim=0)
                    square = (residual ** 2).sum(dim=0) / count.clamp_min(1)
                    updated = (0.99 * self.residual_rms ** 2 + 0.01 * square).sqrt().clamp_min(1e-3)
                    self.residual_rms = torch.where(count > 0, updated, self.residual_rms)
            x0 = torch.einsum("lt,btad->blad", self.dct, residual / self.residual_rms)
        with torch.no_grad():
            self.x0_bound = torch.maximum(self.x0_bound, x0.abs().amax(dim=0))
        t = torch.randint(0, self.schedule.steps, (window.shape[0],), device=window.device)
        noise = torch.randn_like(x0)
        x_t = self.schedule.add_noise(x0, t, noise)
        encoded = self.denoiser.encode_condition(condition, side_mask)
        eps, x0_hat = self._denoise(x_t, t, encoded, observed_mask)
        if base is None:
            loss_mask = ((~observed_mask) & counted[:, None])[..., None].expand_as(x0)
        else:
            loss_mask = torch.ones_like(x0, dtype=torch.bool)
        if self.config.prediction == "eps":
            losses["diffusion"] = diffusion_mse(eps, noise, loss_mask)
            scale = self.schedule.alpha_bar(t).sqrt().view(-1, *[1] * (x0.ndim - 1))
            x0_hat = x0 + scale * (x0_hat - x0)
        else:
            losses["diffusion"] = diffusion_mse(x0_hat, x0, loss_mask)
        condition_skip = encoded[2]
        if condition_skip is not None:
            # fitted on its own, the skip is a linear estimate of E[x_0 | condition] at every step t
            losses["condition_skip"] = diffusion_mse(condition_skip, x0, loss_mask)
        estimate = self._to_window(x0_hat, window, observed_mask, base)
        if n < full[0].shape[0]:
            estimate = torch.cat([estimate, copy_observed(full[2][n:], full[0][n:], full[1][n:])])
        return StepOutput(losses=losses, estimate=estimate)

    @torch.no_grad()
    def predict(self, window: torch.Tensor, observed_mask: torch.Tensor, samples: int = 1,
                steps: int | None = None, sampler: str = "ddim",
                generator: torch.Generator | None = None) -> torch.Tensor:
        """(B, N, T, A, D): N samples per window, drawn together as one batch of B·N. With ablate_network,
        the network's output is zeroed: what is left is the mean path's (fixed) prior, the condition skip,
        or else the held observation."""
        check_window(window, observed_mask, self.agents, self.dim)
        if sampler not in SAMPLERS:
            raise KinpredError(f"sampler must be one of {', '.join(SAMPLERS)}, got {sampler!r}")
        if samples < 1:
            raise KinpredError(f"samples must be >= 1, got {samples}")
        b = window.shape[0]
        condition, side_mask, base = self._prepare(window, observed_mask)   # the mean path once per window
        repeat = lambda x: None if x is None else x.repeat_interleave(samples, dim=0)  # noqa: E731
        window, observed_mask, condition, side_mask, base = map(repeat, (window, observed_mask, condition,
                                                                         side_mask, base))
        encoded = self.denoiser.encode_condition(condition, side_mask)       # once for all steps
        if self.ablate_network:   # the mean path's prior, the condition skip, or else the held observation
            if self.mean_path is not None:
                z = torch.zeros_like(condition)
            elif encoded[2] is not None:
                z = encoded[2]
            else:
                return hold_last_observed(window, observed_mask).view(b, samples, *window.shape[1:])
        else:
            x_T = torch.randn(condition.shape, generator=generator, device=window.device, dtype=window.dtype)
            clip = None
            if self.config.clip_x0 == "range":
                bound = torch.where(torch.isfinite(self.x0_bound), self.x0_bound, math.inf)  # untrained: none
                clip = lambda x0: x0.clamp(-bound, bound)  # noqa: E731
            z = SAMPLERS[sampler](lambda x, t: self._denoise(x, t, encoded, observed_mask)[0],
                                  self.schedule, x_T, steps=steps, generator=generator, clip_x0=clip)
        return self._to_window(z, window, observed_mask, base).view(b, samples, *window.shape[1:])
