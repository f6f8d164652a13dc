"""Device names as users give them (``auto``, ``cpu``, ``cuda``, ``cuda:1``), resolved in one place."""

from __future__ import annotations

import torch

from kinpred.errors import KinpredError


def resolve_device(requested: str | torch.device) -> torch.device:
    """``auto`` -> CUDA when torch sees a GPU, else CPU; any other name must be a device torch knows.

    Raises KinpredError for an unknown name, or for CUDA asked for where torch sees no GPU.
    """
    if isinstance(requested, torch.device):
        return requested
    if requested == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(requested)
    except (RuntimeError, TypeError):
        raise KinpredError(f"unknown device {requested!r}; expected auto, cpu, cuda or cuda:N") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise KinpredError(f"device {requested!r} asked for, but torch sees no CUDA GPU")
    return device


def set_torch_threads(threads: int | None) -> None:
    """Set torch's CPU intra-op threads (``None`` keeps torch's choice); raises KinpredError below 1."""
    if threads is None:
        return
    if threads < 1:
        raise KinpredError(f"--threads must be at least 1, got {threads}")
    torch.set_num_threads(threads)
