"""Projection of arbitrary 3x3 matrices onto SO(3), the 6D rotation encoding, and rotation distances.

Every rotation a network outputs goes through :func:`project_to_so3`, so decoded rotations are valid
(det = +1, RᵀR = I) whatever the features are, including zero or rank-deficient matrices.
"""

from __future__ import annotations

import roma
import torch

from kinpred.errors import KinpredError

PROJECTIONS = ("svd", "gram_schmidt")

# Below this norm a column is treated as degenerate (zero, or parallel to the previous one).
_DEGENERATE_NORM = 1e-8


def check_projection(method: str) -> str:
    """Return ``method`` if it is one of :data:`PROJECTIONS`, else raise KinpredError."""
    if method not in PROJECTIONS:
        raise KinpredError(f"unknown SO(3) projection {method!r}; expected one of {', '.join(PROJECTIONS)}")
    return method


def _safe_normalize(vectors: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit vectors (..., 3) and a (..., 1) bool flag for vectors too short to normalize (returned as is)."""
    norm = torch.linalg.vector_norm(vectors, dim=-1, keepdim=True)
    degenerate = norm < _DEGENERATE_NORM
    return vectors / norm.clamp_min(_DEGENERATE_NORM), degenerate


def _gram_schmidt(matrices: torch.Tensor) -> torch.Tensor:
    """Gram–Schmidt on the first two columns of (..., 3, N) matrices -> rotations (..., 3, 3).

    roma.special_gramschmidt does the maths for well-posed input; a zero first column or a second column
    parallel to it has no unique answer, so a fixed fallback axis keeps the result a rotation there.
    """
    first, first_degenerate = _safe_normalize(matrices[..., :, 0])
    x_axis = torch.zeros_like(first)
    x_axis[..., 0] = 1.0
    first = torch.where(first_degenerate, x_axis, first)
    second = matrices[..., :, 1]
    second = second - (first * second).sum(-1, keepdim=True) * first
    second, second_degenerate = _safe_normalize(second)
    # Fallback: the coordinate axis least aligned with the first column, made orthogonal to it.
    axis = torch.nn.functional.one_hot(first.detach().abs().argmin(-1), 3).to(first.dtype)
    fallback = axis - (first * axis).sum(-1, keepdim=True) * first
    fallback = fallback / torch.linalg.vector_norm(fallback, dim=-1, keepdim=True)
    second = torch.where(second_degenerate, fallback, second)
    return roma.special_gramschmidt(torch.stack((first, second), dim=-1))


def project_to_so3(matrices: torch.Tensor, method: str = "svd") -> torch.Tensor:
    """The rotation (..., 3, 3) closest to each matrix (..., 3, 3).

    method "svd": special orthogonalization U diag(1, 1, det(UVᵀ)) Vᵀ, the Frobenius-nearest rotation
        (Levinson et al., NeurIPS 2020), via roma.special_procrustes with damped gradients where singular
        values coincide, so degenerate inputs still give finite gradients.
    method "gram_schmidt": orthonormalize the first two columns, third = their cross product (Zhou et al.,
        CVPR 2019); the third input column is ignored.
    """
    if matrices.shape[-2:] != (3, 3):
        raise KinpredError(f"project_to_so3 expects (..., 3, 3) matrices, got {tuple(matrices.shape)}")
    if check_projection(method) == "svd":
        return roma.special_procrustes(matrices, method="svd")
    return _gram_schmidt(matrices)


def rotmat_to_rot6d(rotmats: torch.Tensor) -> torch.Tensor:
    """Rotations (..., 3, 3) -> 6D features (..., 6): the first column, then the second (Zhou et al.)."""
    return rotmats[..., :, :2].transpose(-1, -2).reshape(*rotmats.shape[:-2], 6)


def rot6d_to_rotmat(features: torch.Tensor, method: str = "gram_schmidt") -> torch.Tensor:
    """6D features (..., 6) (two columns a, b) -> rotations (..., 3, 3).

    "gram_schmidt" is Zhou et al.'s map. "svd" projects [a, b, 0]: since ‖R - [a b 0]‖² = ‖R[:, :2] - [a b]‖² + 1,
    that is the rotation whose first two columns fit (a, b) best, treating both columns alike.
    """
    columns = features.reshape(*features.shape[:-1], 2, 3).transpose(-1, -2)
    return project_to_so3(torch.cat((columns, torch.zeros_like(columns[..., :1])), dim=-1), method)


def geodesic_distance(rotmats_a: torch.Tensor, rotmats_b: torch.Tensor) -> torch.Tensor:
    """Angle (...) in [0, π] radians of the relative rotation aᵀb between rotations (..., 3, 3).

    atan2(‖axis part‖, cos part) instead of arccos((tr - 1) / 2): arccos has infinite slope at 0 and π,
    atan2 has bounded gradients everywhere (its two arguments never vanish together for a rotation).
    """
    relative = rotmats_a.transpose(-1, -2) @ rotmats_b
    skew = relative - relative.transpose(-1, -2)
    sin_part = torch.linalg.vector_norm(torch.stack((skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]), -1),
                                        dim=-1) / 2
    cos_part = (relative.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    return torch.atan2(sin_part, cos_part)
