"""SO(3) projection, the 6D map and the geodesic distance against numpy / scipy references."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinpred.errors import KinpredError
from kinpred.representations import geodesic_distance, project_to_so3, rot6d_to_rotmat, rotmat_to_rot6d

METHODS = ("svd", "gram_schmidt")


def assert_rotations(rotmats: torch.Tensor, tolerance: float = 1e-5) -> None:
    """det = +1 and RᵀR = I within ``tolerance``, and no NaN."""
    identity = torch.eye(3, dtype=rotmats.dtype)
    assert torch.isfinite(rotmats).all()
    assert (rotmats.transpose(-1, -2) @ rotmats - identity).abs().max() < tolerance
    assert (torch.linalg.det(rotmats) - 1).abs().max() < tolerance


def degenerate_matrices(dtype=torch.float64) -> torch.Tensor:
    """Zero, rank-1, rank-2, -I, a reflection, and ones with a zero or repeated first two columns."""
    rng = np.random.default_rng(3)
    u, v = rng.normal(size=3), rng.normal(size=3)
    matrices = [np.zeros((3, 3)), np.outer(u, v), np.diag([1.0, 1.0, 0.0]), -np.eye(3), np.diag([1.0, 1.0, -1.0]),
                np.stack([np.zeros(3), u, v], axis=1), np.stack([u, 2 * u, v], axis=1),
                np.stack([u, -u, np.zeros(3)], axis=1), np.full((3, 3), 1e-12)]
    return torch.tensor(np.stack(matrices), dtype=dtype)


def noisy_rotations(count: int, noise: float, seed: int = 0) -> np.ndarray:
    return Rotation.random(count, random_state=seed).as_matrix() + noise * np.random.default_rng(seed).normal(
        size=(count, 3, 3))


def test_svd_projection_is_the_nearest_rotation_by_numpy_svd_and_scipy_kabsch():
    matrices = noisy_rotations(64, 0.3)
    projected = project_to_so3(torch.tensor(matrices), "svd").numpy()
    u, _, vt = np.linalg.svd(matrices)
    flip = np.ones((64, 3))
    flip[:, 2] = np.linalg.det(u @ vt)
    np.testing.assert_allclose(projected, (u * flip[:, None, :]) @ vt, atol=1e-10)
    # Kabsch: the rotation minimizing sum_i |M e_i - R e_i|^2 is the nearest rotation to M.
    for matrix, rotation in zip(matrices[:8], projected[:8]):
        reference, _ = Rotation.align_vectors(matrix.T, np.eye(3))
        np.testing.assert_allclose(rotation, reference.as_matrix(), atol=1e-8)


def test_gram_schmidt_keeps_the_first_column_direction_and_the_plane_of_the_first_two():
    matrices = noisy_rotations(32, 0.3, seed=1)
    projected = project_to_so3(torch.tensor(matrices), "gram_schmidt").numpy()
    first = matrices[:, :, 0] / np.linalg.norm(matrices[:, :, 0], axis=-1, keepdims=True)
    np.testing.assert_allclose(projected[:, :, 0], first, atol=1e-12)
    normal = np.cross(matrices[:, :, 0], matrices[:, :, 1])
    np.testing.assert_allclose(projected[:, :, 2], normal / np.linalg.norm(normal, axis=-1, keepdims=True),
                               atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("dtype", (torch.float32, torch.float64))
def test_projection_is_valid_for_noisy_and_degenerate_inputs(method, dtype):
    matrices = torch.cat((torch.tensor(noisy_rotations(128, 2.0, seed=2), dtype=dtype), degenerate_matrices(dtype)))
    assert_rotations(project_to_so3(matrices, method))


@pytest.mark.parametrize("method", METHODS)
def test_projection_leaves_rotations_unchanged(method):
    rotations = torch.tensor(Rotation.random(16, random_state=4).as_matrix())
    torch.testing.assert_close(project_to_so3(rotations, method), rotations, atol=1e-12, rtol=0)


@pytest.mark.parametrize("method", METHODS)
def test_projection_gradients_pass_gradcheck_and_stay_finite_on_degenerate_input(method):
    well_conditioned = torch.tensor(noisy_rotations(4, 0.1, seed=5), requires_grad=True)
    assert torch.autograd.gradcheck(lambda m: project_to_so3(m, method), (well_conditioned,))
    degenerate = degenerate_matrices().requires_grad_(True)
    (project_to_so3(degenerate, method) * torch.randn(3, 3, dtype=torch.float64)).sum().backward()
    assert torch.isfinite(degenerate.grad).all()


@pytest.mark.parametrize("method", METHODS)
def test_rot6d_round_trip_layout_and_gradients(method):
    rotations = torch.tensor(Rotation.random(16, random_state=6).as_matrix())
    features = rotmat_to_rot6d(rotations)
    # Layout: first column, then second column.
    torch.testing.assert_close(features[:, :3], rotations[:, :, 0])
    torch.testing.assert_close(features[:, 3:], rotations[:, :, 1])
    torch.testing.assert_close(rot6d_to_rotmat(features, method), rotations, atol=1e-12, rtol=0)
    noisy = (features[:4] + 0.1 * torch.randn(4, 6, dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: rot6d_to_rotmat(x, method), (noisy,))
    zero = torch.zeros(2, 6, dtype=torch.float64, requires_grad=True)
    decoded = rot6d_to_rotmat(zero, method)
    assert_rotations(decoded)
    decoded.sum().backward()
    assert torch.isfinite(zero.grad).all()


def test_svd_rot6d_fits_both_columns_best():
    """SVD on [a, b, 0] gives the rotation whose first two columns are closest to (a, b) (scipy's Kabsch)."""
    features = torch.tensor(np.random.default_rng(7).normal(size=(8, 6)))
    decoded = rot6d_to_rotmat(features, "svd").numpy()
    for row, rotation in zip(features.numpy(), decoded):
        reference, _ = Rotation.align_vectors(row.reshape(2, 3), np.eye(3)[:2])
        np.testing.assert_allclose(rotation, reference.as_matrix(), atol=1e-8)


def test_geodesic_distance_matches_scipy_magnitude_including_near_zero_and_pi():
    a = Rotation.random(64, random_state=8)
    b = Rotation.random(64, random_state=9)
    axis = np.random.default_rng(10).normal(size=(4, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    near = Rotation.from_rotvec(axis * np.array([[1e-7], [1e-4], [np.pi - 1e-4], [np.pi - 1e-7]]))
    b = Rotation.concatenate([b, a[:4] * near])
    a = Rotation.concatenate([a, a[:4]])
    angles = geodesic_distance(torch.tensor(a.as_matrix()), torch.tensor(b.as_matrix())).numpy()
    np.testing.assert_allclose(angles, (a.inv() * b).magnitude(), atol=1e-8)


def test_geodesic_distance_gradients_are_finite_at_zero_and_pi():
    base = torch.tensor(Rotation.random(3, random_state=11).as_matrix())
    flip = torch.tensor(Rotation.from_rotvec([0.0, np.pi, 0.0]).as_matrix())
    targets = torch.stack((base[0], base[1] @ flip, base[2]))
    predictions = base.clone().requires_grad_(True)
    geodesic_distance(predictions, targets).sum().backward()
    assert torch.isfinite(predictions.grad).all()
    near = torch.tensor(Rotation.random(4, random_state=12).as_matrix(), requires_grad=True)
    assert torch.autograd.gradcheck(lambda r: geodesic_distance(r, targets[:1].expand(4, 3, 3)), (near,))


def test_bad_projection_name_and_shape_raise_kinpred_error():
    with pytest.raises(KinpredError, match="projection"):
        project_to_so3(torch.eye(3), "qr")
    with pytest.raises(KinpredError, match=r"\(\.\.\., 3, 3\)"):
        project_to_so3(torch.zeros(3, 2))
