"""kinpred.skeleton.rotations against scipy's Rotation (an independent implementation)."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinpred.errors import KinpredError
from kinpred.skeleton.rotations import (EULER_ORDERS, axis_rotmat, euler_to_rotmat, quat_to_rotmat,
                                        rotation_about_y, rotmat_to_euler, rotmat_to_quat, rotmat_to_rotvec,
                                        rotvec_to_rotmat)

RNG = np.random.default_rng(7)


def random_angles(count: int) -> np.ndarray:
    """(count, 3) radians away from gimbal lock: outer angles in (-pi, pi), middle in (-1.4, 1.4)."""
    return np.stack([RNG.uniform(-np.pi, np.pi, count), RNG.uniform(-1.4, 1.4, count),
                     RNG.uniform(-np.pi, np.pi, count)], axis=-1)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_euler_to_rotmat_matches_scipy_intrinsic(order):
    angles = random_angles(200)
    ours = euler_to_rotmat(torch.from_numpy(angles), order).numpy()
    np.testing.assert_allclose(ours, Rotation.from_euler(order, angles).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_rotmat_to_euler_matches_scipy_away_from_gimbal_lock(order):
    matrices = Rotation.from_euler(order, random_angles(200)).as_matrix()
    ours = rotmat_to_euler(torch.from_numpy(matrices), order).numpy()
    np.testing.assert_allclose(ours, Rotation.from_matrix(matrices).as_euler(order), atol=1e-9)


@pytest.mark.parametrize("order", EULER_ORDERS)
@pytest.mark.parametrize("middle_deg", [90.0, -90.0, 89.9999, -89.9999])
def test_gimbal_lock_round_trip_reproduces_the_matrix(order, middle_deg):
    count = 50
    angles = np.stack([RNG.uniform(-np.pi, np.pi, count), np.full(count, np.deg2rad(middle_deg)),
                       RNG.uniform(-np.pi, np.pi, count)], axis=-1)
    matrices = Rotation.from_euler(order, angles).as_matrix()
    recovered = rotmat_to_euler(torch.from_numpy(matrices), order)
    np.testing.assert_allclose(recovered[:, 1].numpy(), np.deg2rad(middle_deg), atol=1e-6)
    np.testing.assert_allclose(Rotation.from_euler(order, recovered.numpy()).as_matrix(), matrices, atol=1e-9)


def test_single_axis_and_heading_rotations_match_scipy():
    angles = RNG.uniform(-np.pi, np.pi, 20)
    for axis in "XYZ":
        np.testing.assert_allclose(axis_rotmat(torch.from_numpy(angles), axis).numpy(),
                                   Rotation.from_euler(axis, angles[:, None]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rotation_about_y(torch.from_numpy(angles)).numpy(),
                               Rotation.from_euler("Y", angles[:, None]).as_matrix(), atol=1e-12)


def test_quaternions_are_xyzw_like_scipy():
    rotations = Rotation.random(100, random_state=3)
    ours = rotmat_to_quat(torch.from_numpy(rotations.as_matrix())).numpy()
    reference = rotations.as_quat()  # (x, y, z, w)
    sign = np.sign(np.sum(ours * reference, axis=-1, keepdims=True))  # q and -q are the same rotation
    np.testing.assert_allclose(ours * sign, reference, atol=1e-9)
    unnormalized = torch.from_numpy(reference * 3.0)
    np.testing.assert_allclose(quat_to_rotmat(unnormalized).numpy(), rotations.as_matrix(), atol=1e-12)


def test_rotation_vectors_match_scipy():
    rotations = Rotation.random(100, random_state=4)
    np.testing.assert_allclose(rotmat_to_rotvec(torch.from_numpy(rotations.as_matrix())).numpy(),
                               rotations.as_rotvec(), atol=1e-9)
    np.testing.assert_allclose(rotvec_to_rotmat(torch.from_numpy(rotations.as_rotvec())).numpy(),
                               rotations.as_matrix(), atol=1e-12)


def test_unknown_order_is_a_kinpred_error():
    with pytest.raises(KinpredError, match="unknown rotation order 'XYX'"):
        euler_to_rotmat(torch.zeros(3), "XYX")
