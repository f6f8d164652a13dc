"""Loss terms against hand-computed values, numpy and scipy; the FK loss's gradient reaching rotation features."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinpred.errors import KinpredError
from kinpred.losses import (LossWeights, diffusion_mse, fk_position_loss, fk_velocity_loss, geodesic_loss,
                            link_length_loss, root_position_loss, velocity_loss)
from kinpred.representations import get_representation
from kinpred.skeleton import AgentState, ForwardKinematics
from kinpred.skeleton.hhi import HHI_PARENTS

LEFT_HAND = 8  # a leaf of the HHI tree: moving it changes only its own bone


def fk_state(seed: int, batch=(2,), frames=4) -> AgentState:
    """Random HHI state (float64) whose positions come from the FK (checked against pinocchio elsewhere)."""
    rng = np.random.default_rng(seed)
    rotations = torch.tensor(Rotation.random(int(np.prod((*batch, frames, 21))), random_state=seed).as_matrix())
    rotations = rotations.reshape(*batch, frames, 21, 3, 3)
    offsets = torch.tensor(rng.normal(size=(21, 3)) * 0.15).expand(*batch, 21, 3)
    root = torch.tensor(rng.normal(size=(*batch, frames, 3)))
    positions = ForwardKinematics(HHI_PARENTS).positions(rotations, offsets[..., None, :, :], root)
    return AgentState(positions, root, rotations, offsets)


def test_diffusion_mse_averages_only_masked_entries():
    rng = np.random.default_rng(0)
    pred, target = rng.normal(size=(3, 6, 2, 5)), rng.normal(size=(3, 6, 2, 5))
    mask = rng.random(size=(3, 6, 2)) < 0.5
    expected = ((pred - target) ** 2)[mask].mean()
    loss = diffusion_mse(torch.tensor(pred), torch.tensor(target), torch.tensor(mask))
    assert loss.item() == pytest.approx(expected, rel=1e-12)
    full_mask = np.broadcast_to(mask[..., None], pred.shape)
    assert diffusion_mse(torch.tensor(pred), torch.tensor(target), torch.tensor(full_mask)).item() == \
        pytest.approx(expected, rel=1e-12)
    empty = diffusion_mse(torch.tensor(pred), torch.tensor(target), torch.zeros(3, 6, 2, dtype=torch.bool))
    assert empty.item() == 0.0


def test_fk_position_loss_is_pelvis_aligned_mean_distance_in_meters():
    target = fk_state(1)
    moved = target.positions.clone()
    moved[..., LEFT_HAND, :] += torch.tensor([0.0, 0.3, 0.4], dtype=moved.dtype)  # 0.5 m at one joint of 20
    moved = moved + torch.tensor([5.0, -1.0, 2.0], dtype=moved.dtype)  # a global shift does not count
    pred = AgentState(moved, target.root_translation, None, target.offsets)
    assert fk_position_loss(pred, target).item() == pytest.approx(0.5 / 20, rel=1e-12)


def test_root_position_loss_is_the_pelvis_distance_by_hand_and_blind_to_the_other_joints():
    target = fk_state(1, frames=2)
    moved = target.positions.clone()
    moved[..., 0, 0, :] += torch.tensor([0.3, 0.0, 0.4], dtype=moved.dtype)   # the pelvis 0.5 m off at frame 0
    moved[..., LEFT_HAND, :] += 1.0                                           # a hand off at every frame: unseen
    pred = AgentState(moved, target.root_translation, None, target.offsets)
    assert root_position_loss(pred, target).item() == pytest.approx(0.5 / 2, rel=1e-12)   # mean over 2 frames
    assert root_position_loss(target, target).item() == 0.0


def test_fk_velocity_loss_is_the_pelvis_aligned_displacement_error_by_hand():
    target = fk_state(1, frames=3)
    moved = target.positions.clone()
    moved[..., 1, LEFT_HAND, 0] += 0.2           # the hand 0.2 m off at the middle frame only:
    moved = moved + torch.tensor([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [-4.0, 0.0, 1.0]],  # pelvis-aligned: no effect
                                 dtype=moved.dtype)[:, None, :]
    pred = AgentState(moved, target.root_translation, None, target.offsets)
    # displacements 0→1 and 1→2 are both 0.2 m off at one joint of 20: mean over 2 steps × 20 joints
    assert fk_velocity_loss(pred, target).item() == pytest.approx(2 * 0.2 / (2 * 20), rel=1e-12)


@pytest.mark.parametrize("name,projection", [("rotmat", "svd"), ("rot6d", "svd"), ("rot6d", "gram_schmidt"),
                                             ("quat", "svd")])
def test_fk_position_loss_gradient_reaches_the_rotation_features(name, projection):
    target = fk_state(2)
    representation = get_representation(name, projection=projection)
    features = representation.encode(target)
    noisy = (features + 0.05 * torch.randn_like(features)).requires_grad_(True)
    fk_position_loss(representation.decode(noisy, target.offsets), target).backward()
    grad = noisy.grad
    assert torch.isfinite(grad).all()
    spine_token = representation.token_slices[1]
    assert grad[..., spine_token].abs().sum() > 0  # a joint's rotation moves its descendants
    assert grad[..., 3:representation.token_slices[0].stop].abs().sum() > 0  # the root rotation too
    # Pelvis alignment: the root translation does not change the loss.
    assert grad[..., :3].abs().max() < 1e-12


def test_geodesic_loss_is_the_mean_of_scipys_relative_rotation_magnitude():
    a, b = Rotation.random(50, random_state=3), Rotation.random(50, random_state=4)
    loss = geodesic_loss(torch.tensor(a.as_matrix()), torch.tensor(b.as_matrix()))
    assert loss.item() == pytest.approx((a.inv() * b).magnitude().mean(), rel=1e-10)


def test_velocity_loss_l1_and_l2_of_frame_differences():
    rng = np.random.default_rng(5)
    pred, target = rng.normal(size=(2, 7, 4, 3)), rng.normal(size=(2, 7, 4, 3))
    error = np.diff(pred, axis=1) - np.diff(target, axis=1)
    p, t = torch.tensor(pred), torch.tensor(target)
    assert velocity_loss(p, t, "l2", time_dim=-3).item() == pytest.approx(np.linalg.norm(error, axis=-1).mean())
    assert velocity_loss(p, t, "l1", time_dim=-3).item() == pytest.approx(np.abs(error).mean())
    flat_error = np.diff(pred.reshape(2, 7, 12), axis=1) - np.diff(target.reshape(2, 7, 12), axis=1)
    assert velocity_loss(p.flatten(-2), t.flatten(-2)).item() == pytest.approx(
        np.linalg.norm(flat_error, axis=-1).mean())
    # A constant offset between the sequences has zero velocity error.
    assert velocity_loss(p, p + 3.0, time_dim=-3).item() == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(KinpredError, match="norm"):
        velocity_loss(p, t, "huber")


def test_link_length_loss_is_zero_for_fk_positions_and_measures_a_stretched_bone():
    state = fk_state(6, frames=3)
    assert link_length_loss(state.positions, state.offsets, HHI_PARENTS).item() == pytest.approx(0.0, abs=1e-12)
    stretched = state.positions.clone()
    bone = stretched[0, 1, LEFT_HAND] - stretched[0, 1, HHI_PARENTS[LEFT_HAND]]
    stretched[0, 1, LEFT_HAND] += 0.06 * bone / bone.norm()  # 6 cm longer, in one of 2 x 3 frames
    assert link_length_loss(stretched, state.offsets, HHI_PARENTS).item() == pytest.approx(0.06 / (20 * 6),
                                                                                          rel=1e-9)
    with pytest.raises(KinpredError, match="21-joint"):
        link_length_loss(stretched[..., :20, :], state.offsets, HHI_PARENTS)


def test_loss_weights_defaults_and_validation():
    assert LossWeights() == LossWeights(diffusion=1.0, mean_path=1.0, fk_position=0.0, fk_velocity=0.0,
                                        root_position=0.0, geodesic=0.0, velocity=0.0, link_length=0.0)
    with pytest.raises(KinpredError, match="fk_position"):
        LossWeights(fk_position=-1.0)
    with pytest.raises(KinpredError, match="velocity"):
        LossWeights(velocity="a lot")


def test_gradients_are_finite_where_prediction_equals_target():
    """Observed frames are copied into estimates, so zero errors (and zero-length bones) must not give NaN."""
    state = fk_state(7)
    positions = state.positions.clone().requires_grad_(True)
    pred = AgentState(positions, state.root_translation, None, state.offsets)
    collapsed = torch.zeros_like(positions, requires_grad=True)
    total = (fk_position_loss(pred, state) + velocity_loss(positions, state.positions, time_dim=-3)
             + link_length_loss(collapsed, state.offsets, HHI_PARENTS))
    total.backward()
    assert torch.isfinite(positions.grad).all() and torch.isfinite(collapsed.grad).all()
