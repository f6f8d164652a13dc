"""Projection of arbitrary 3x3 matrices onto SO(3), the 6D rotation encoding, and rotation distances.

Every rotation a network outputs goes through :func:`project_to_so3`, so decoded rotations are valid
(det = +1, RᵀR = I) whatever the features are, including zero or rank-deficient matrices.
"""

from __future__ import annotations

import roma
import torch

from kinpred.errors import KinpredError

PROJECTIONS = ("svd", "gram_schmidt")

# Below this norm a vector counts as zero (it has no direction to normalize).
_DEGENERATE_NORM = 1e-8


def check_projection(method: str) -> str:
    """Return ``method`` if it is one of :data:`PROJECTIONS`, else raise KinpredError."""
    if method not in PROJECTIONS:
        raise KinpredError(f"unknown SO(3) projection {method!r}; expected one of {', '.join(PROJECTIONS)}")
    return method


def _normalize(vectors: torch.Tensor) -> torch.Tensor:
    """Unit vectors (..., 3); vectors shorter than the degenerate norm are divided by it (no NaN)."""
    return vectors / torch.linalg.vector_norm(vectors, dim=-1, keepdim=True).clamp_min(_DEGENERATE_NORM)


def _orthogonal_part(vectors: torch.Tensor, units: torch.Tensor) -> torch.Tensor:
    """Components (..., 3) of ``vectors`` orthogonal to the unit vectors ``units`` (..., 3)."""
    return vectors - (units * vectors).sum(-1, keepdim=True) * units


def _gram_schmidt(matrices: torch.Tensor) -> torch.Tensor:
    """Gram–Schmidt on the first two columns of (..., 3, N) matrices -> rotations (..., 3, 3).

    As roma.special_gramschmidt for well-posed input. A zero first column, or a second column (nearly)
    parallel to it, has no unique answer: a fixed axis replaces it there, so the result stays a rotation.
    """
    # Contiguous copies: reductions over a strided size-3 dim are many times slower on a CPU.
    columns = matrices[..., :, 0].contiguous(), matrices[..., :, 1].contiguous()
    norms = [torch.linalg.vector_norm(c, dim=-1, keepdim=True) for c in columns]
    x_axis = torch.zeros_like(columns[0])
    x_axis[..., 0] = 1.0
    first = torch.where(norms[0] < _DEGENERATE_NORM, x_axis, _normalize(columns[0]))
    # Relative to its length, rounding leaves ~eps of a parallel second column: treat sqrt(eps) as parallel.
    tolerance = torch.finfo(matrices.dtype).eps ** 0.5 * norms[1] + _DEGENERATE_NORM
    parallel = torch.linalg.vector_norm(_orthogonal_part(columns[1], first), dim=-1, keepdim=True) < tolerance
    # Fallback: first × e_x, or first × e_y where first is close to e_x (both at least 0.43 long).
    zero = torch.zeros_like(first[..., 0])
    cross_x = torch.stack((zero, first[..., 2], -first[..., 1]), dim=-1)
    cross_y = torch.stack((-first[..., 2], zero, first[..., 0]), dim=-1)
    fallback = torch.where(first[..., :1].abs() < 0.9, cross_x, cross_y)
    second = torch.where(parallel, fallback, columns[1])
    # Orthogonalizing twice keeps the result orthogonal to rounding even for nearly parallel columns.
    second = _normalize(_orthogonal_part(_normalize(_orthogonal_part(second, first)), first))
    return torch.stack((first, second, torch.linalg.cross(first, second, dim=-1)), dim=-1)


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
