"""IDD's mean path: a siMLPe-style nonlinear predictor of the whole window from its observed part.

On the held window (every unobserved frame = the agent's last observed one; B, T, A, D) and the mask:

    [held features, mask] per frame → DCT over the T frames → spatial FC → blocks × siMLPe MLP block
    → spatial FC → inverse DCT → added to a prior: the held window (siMLPe's residual) or Const-Vel

With interaction, the spatial axis holds both agents' features (A·D + A), so each agent's forecast sees its
partner; without (TCD) the agents are folded into the batch. ``width`` multiplies the hidden features (the
spatial FCs' output, what the blocks normalize over; rounded): TCD with width A has the hidden width of IDD over
A agents, the control that separates seeing the partner from having more hidden features; a fraction makes the
path narrower than what it predicts, and cheaper per update (the blocks' cost grows with the hidden width, the
spatial FCs' with its product with the features). With ``gated``, the
input holds an entry's observed value and its held copy in separate channels (x·m, x·(1 − m), m), so the
near-linear mixer can weigh a frame it saw (a partner seen longer under delayed coupling) unlike one it holds.
With ``groups`` G > 1 each block's temporal FC is one per group of hidden features (siMLPe shares one over all),
so that hidden features may extrapolate in time unlike one another (a trunk's rotation unlike a hand's position):
in every ``group_every``-th block (the first included; the others keep siMLPe's one FC), each group's FC with
``common_fc`` a common FC plus its own (kinpred.models.simlpe.GroupedTemporalFC).
It is fitted by siMLPe's published losses (``per_token_l2``: the mean per-joint L2 distance, and its velocity
twin), and IDD's diffusion then models only what the mean misses. Any mask is supported (delayed coupling
included): the mask is an input.
"""

from __future__ import annotations

import torch
from torch import nn

from kinpred.errors import KinpredError
from kinpred.models.dct import dct_matrix
from kinpred.models.simlpe import MLPBlock


class MeanPath(nn.Module):
    """The correction (B, T, A, D) to a prior (the held window, or Const-Vel) from the held window
    (B, T, A, D) and the mask (B, T, A); zero at first."""

    def __init__(self, dim: int, frames: int, agents: int, blocks: int, interaction: bool = True,
                 width: float = 1.0, gated: bool = False, groups: int = 1, group_every: int = 1,
                 common_fc: bool = False):
        super().__init__()
        self.interaction, self.gated = interaction, gated
        seen = agents if interaction else 1
        features = seen * dim
        hidden = round(width * features)
        if hidden < 1:
            raise KinpredError(f"mean path: width {width} leaves no hidden feature of {features}")
        self.register_buffer("dct", dct_matrix(frames), persistent=False)   # (T, T), orthogonal
        self.fc_in = nn.Linear(seen * ((2 if gated else 1) * dim + 1), hidden)
        grouped = [i % group_every == 0 and groups > 1 for i in range(blocks)]
        self.blocks = nn.Sequential(*(MLPBlock(hidden, frames, groups if g else 1, common_fc and g) for g in grouped))
        self.fc_out = nn.Linear(hidden, features)
        nn.init.xavier_uniform_(self.fc_out.weight, gain=1e-8)
        nn.init.zeros_(self.fc_out.bias)

    def forward(self, held: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b, t, a, d = held.shape
        m = mask[..., None].to(held.dtype)
        x = torch.cat([held * m, held * (1 - m), m] if self.gated else [held, m], dim=-1)   # (B, T, A, C)
        if not self.interaction:                                              # TCD: one agent per sequence
            x = x.transpose(1, 2).reshape(b * a, t, 1, x.shape[-1])
        x = self.fc_in(self.dct @ x.flatten(2)).transpose(1, 2)              # (B', S, T)
        x = self.dct.T @ self.fc_out(self.blocks(x).transpose(1, 2))         # (B', T, S)
        if not self.interaction:
            x = x.view(b, a, t, d).transpose(1, 2)
        return x.reshape(b, t, a, d)
