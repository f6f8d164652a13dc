"""Optional speed-ups of the training step on GPUs: bf16 autocast of the denoiser, and torch.compile.

Both are off by default (``[train] bf16 = false``, ``compile = false``). With ``bf16`` only the denoiser's
forward runs under ``torch.autocast(dtype=torch.bfloat16)``, its output cast back to float32: the noise
schedule, the SO(3) projection, the forward kinematics and the losses stay in float32. Both act in
place (a wrapped ``forward``, ``nn.Module.compile``), so the state_dict (and the checkpoint) is unchanged.
"""

from __future__ import annotations

import torch
from torch import nn

from kinpred.errors import KinpredError


def _float32(value):
    """``value`` with every floating tensor in it cast to float32 (tensors, tuples, lists)."""
    if isinstance(value, torch.Tensor):
        return value.float() if value.is_floating_point() else value
    if isinstance(value, (tuple, list)):
        return type(value)(_float32(v) for v in value)
    return value


def autocast_bf16(module: nn.Module, device: torch.device) -> None:
    """Run ``module``'s forward under bf16 autocast on ``device``'s type; its outputs come back as float32.
    (A wrapped forward, not hooks: a forward that raises must not leave autocast switched on.)"""
    forward = module.forward

    def autocast_forward(*args, **kwargs):
        with torch.autocast(device.type, dtype=torch.bfloat16):
            output = forward(*args, **kwargs)
        return _float32(output)

    module.forward = autocast_forward


def denoiser_of(model: nn.Module) -> nn.Module:
    """The network a diffusion model evaluates at every step (``model.denoiser``); KinpredError for others."""
    denoiser = getattr(model, "denoiser", None)
    if not isinstance(denoiser, nn.Module):
        raise KinpredError(f"train.bf16 and train.compile apply to a diffusion model's denoiser; "
                           f"{type(model).__name__} has none")
    return denoiser


def apply_speedups(model: nn.Module, device: torch.device, bf16: bool, compile: bool) -> None:
    """bf16 autocast and/or torch.compile of the model's denoiser, in place (nothing when both are off)."""
    if not (bf16 or compile):
        return
    for part in getattr(model, "agent_models", (model,)):   # kinpred.models.per_agent: each agent's network
        denoiser = denoiser_of(part)
        if bf16:
            autocast_bf16(denoiser, device)
        if compile:
            denoiser.compile()
