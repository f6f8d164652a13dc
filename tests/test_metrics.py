"""Metrics against hand-computed values and an independent numpy computation."""

import numpy as np
import pytest
import torch

from kinpred.errors import KinpredError
from kinpred.evaluation.aggregate import best_of_n
from kinpred.evaluation.metrics import (HORIZONS_MS, calibrated_link_lengths, horizon_frames, link_length_deviation,
                                        link_lengths, link_names, mpjpe_at_horizons, mpjpe_per_frame)
from kinpred.skeleton import HHI_JOINT_NAMES, HHI_PARENTS, AgentState

TOY_PARENTS = (-1, 0)


def test_horizons_at_24_fps_are_future_frames_2_8_14_18_24():
    assert HORIZONS_MS == (85, 330, 580, 750, 1000)
    assert horizon_frames(24.0) == (2, 8, 14, 18, 24)
    # 12 fps: 1.02, 3.96, 6.96, 9, 12 frames.
    assert horizon_frames(12.0) == (1, 4, 7, 9, 12)


def test_mpjpe_at_horizons_reads_those_frames_and_averages_all():
    per_frame = [float(k) for k in range(1, 25)]  # frame k has error k mm
    summary = mpjpe_at_horizons(per_frame, 24.0)
    assert summary == {"85": 2.0, "330": 8.0, "580": 14.0, "750": 18.0, "1000": 24.0, "avg": 12.5}
    with pytest.raises(KinpredError):
        mpjpe_at_horizons(per_frame[:10], 24.0)


def test_two_joint_toy_mpjpe_and_link_lengths():
    # Pelvis anywhere; the child 0.5 m away along (0.6, 0.8, 0).
    target = torch.tensor([[[1.0, 2.0, 3.0], [1.3, 2.4, 3.0]]])                  # (F=1, J=2, 3)
    pred = torch.tensor([[[-5.0, 0.0, 7.0], [-4.7, 0.4, 7.12]]])                  # child off by 0.12 m in z
    assert mpjpe_per_frame(pred, target).tolist() == pytest.approx([120.0], abs=1e-3)
    np.testing.assert_allclose(link_lengths(target, TOY_PARENTS).numpy(), [[0.5]], atol=1e-7)
    offsets = torch.tensor([[0.0, 0.0, 0.0], [0.3, 0.4, 0.0]])
    assert calibrated_link_lengths(offsets).tolist() == pytest.approx([0.5], abs=1e-7)
    # Predicted child at twice the distance: 1.0 m instead of 0.5 m -> 500 mm.
    stretched = torch.tensor([[[0.0, 0.0, 0.0], [0.6, 0.8, 0.0]]])
    deviation = link_length_deviation(stretched, calibrated_link_lengths(offsets), TOY_PARENTS)
    np.testing.assert_allclose(deviation.numpy(), [[500.0]], atol=1e-3)


def test_pelvis_alignment_removes_a_global_shift_per_frame():
    generator = torch.Generator().manual_seed(0)
    target = torch.randn(3, 5, 21, 3, generator=generator, dtype=torch.float64)
    shift = torch.randn(3, 5, 1, 3, generator=generator, dtype=torch.float64)  # a different shift in every frame
    assert mpjpe_per_frame(target + shift, target).abs().max() < 1e-9


def test_pelvis_error_is_not_averaged_in():
    # Three joints; after alignment joint 1 is off by 3 cm, joint 2 by 0: mean over the 2 non-pelvis = 15 mm.
    target = torch.zeros(1, 3, 3)
    target[0, 1] = torch.tensor([0.1, 0.0, 0.0])
    target[0, 2] = torch.tensor([0.0, 0.1, 0.0])
    pred = target.clone()
    pred[0, 1, 0] += 0.03
    assert mpjpe_per_frame(pred, target).tolist() == pytest.approx([15.0], abs=1e-3)


def test_mpjpe_matches_numpy_on_random_poses():
    rng = np.random.default_rng(1)
    pred, target = rng.normal(size=(2, 4, 24, 21, 3))
    expected = np.linalg.norm((pred - pred[..., :1, :]) - (target - target[..., :1, :]), axis=-1)[..., 1:]
    expected = expected.mean(axis=(0, 2)) * 1000.0
    got = mpjpe_per_frame(torch.from_numpy(pred), torch.from_numpy(target)).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-10)


def test_link_lengths_of_hhi_tree_match_numpy():
    rng = np.random.default_rng(2)
    positions = rng.normal(size=(6, 21, 3))
    expected = np.stack([np.linalg.norm(positions[:, j] - positions[:, HHI_PARENTS[j]], axis=-1)
                         for j in range(1, 21)], axis=-1)
    np.testing.assert_allclose(link_lengths(torch.from_numpy(positions), HHI_PARENTS).numpy(), expected)
    names = link_names(HHI_JOINT_NAMES, HHI_PARENTS)
    assert names[0] == "Hips-Spine" and "LeftForeArm-LeftHand" in names and "Neck-Head" in names


def _state(positions: torch.Tensor) -> AgentState:
    return AgentState(positions, positions[..., 0, :], None, torch.zeros(positions.shape[0], 2, 3))


def test_best_of_n_picks_the_sample_closest_to_the_truth_per_window():
    target = torch.zeros(2, 1, 2, 3)
    target[:, :, 1, 0] = 1.0
    samples = target[:, None].repeat(1, 3, 1, 1, 1)
    samples[:, :, :, 1, 1] = torch.tensor([[0.3, 0.1, 0.2], [0.0, 0.5, 0.4]])[..., None]
    chosen = best_of_n(_state(samples), _state(target))
    assert chosen.positions.shape == target.shape
    assert chosen.positions[:, 0, 1, 1].tolist() == pytest.approx([0.1, 0.0])
