"""The orthonormal DCT-II basis over time, used by siMLPe and by IDD's compressed time axis."""

from __future__ import annotations

import math

import torch


def dct_matrix(frames: int, coefficients: int | None = None, device=None,
               dtype=torch.float32) -> torch.Tensor:
    """(C, frames) orthonormal DCT-II matrix M: coefficients = M @ signal, signal ≈ M.T @ coefficients.

    M[k, n] = sqrt(2 / N) * c_k * cos(pi * (2n + 1) * k / (2N)), c_0 = 1 / sqrt(2), c_k = 1 otherwise.
    With C = frames (the default) M is orthogonal, so M.T inverts it exactly; with C < frames M.T @ M
    projects onto the C lowest frequencies.
    """
    coefficients = frames if coefficients is None else coefficients
    n = torch.arange(frames, dtype=torch.float64)
    k = torch.arange(coefficients, dtype=torch.float64)[:, None]
    matrix = math.sqrt(2.0 / frames) * torch.cos(math.pi * (2 * n + 1) * k / (2 * frames))
    matrix[0] /= math.sqrt(2.0)
    return matrix.to(device=device, dtype=dtype)
