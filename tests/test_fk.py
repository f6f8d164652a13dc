"""Our batched FK against an independent per-joint reference built on scipy rotations."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinpred.skeleton import HHI_PARENTS, ForwardKinematics, fk_positions


def reference_fk(parents, local_rotations, offsets, root_translation):
    """Textbook FK, one joint and one pose at a time, numpy float64."""
    positions = np.zeros((len(parents), 3))
    globals_ = [None] * len(parents)
    for joint, parent in enumerate(parents):
        if parent < 0:
            globals_[joint] = local_rotations[joint]
            positions[joint] = root_translation + offsets[joint]
        else:
            globals_[joint] = globals_[parent] @ local_rotations[joint]
            positions[joint] = positions[parent] + globals_[parent] @ offsets[joint]
    return np.stack(globals_), positions


def random_pose(rng, batch, joints):
    eulers = rng.uniform(-np.pi, np.pi, size=(batch, joints, 3))
    rotations = Rotation.from_euler("ZXY", eulers.reshape(-1, 3)).as_matrix().reshape(batch, joints, 3, 3)
    return rotations, rng.normal(size=(joints, 3)) * 0.2, rng.normal(size=(batch, 3))


def test_fk_matches_reference_on_hhi_tree():
    rng = np.random.default_rng(0)
    rotations, offsets, root = random_pose(rng, 8, len(HHI_PARENTS))
    fk = ForwardKinematics(HHI_PARENTS)
    global_rot, positions = fk.transforms(torch.from_numpy(rotations), torch.from_numpy(offsets),
                                          torch.from_numpy(root))
    for b in range(8):
        ref_rot, ref_pos = reference_fk(HHI_PARENTS, rotations[b], offsets, root[b])
        np.testing.assert_allclose(positions[b].numpy(), ref_pos, atol=1e-12)
        np.testing.assert_allclose(global_rot[b].numpy(), ref_rot, atol=1e-12)


def test_global_rotations_alone_and_positions_from_global_rotations_match_the_reference():
    rng = np.random.default_rng(3)
    rotations, offsets, root = random_pose(rng, 5, len(HHI_PARENTS))
    fk = ForwardKinematics(HHI_PARENTS)
    global_rot = fk.global_rotations(torch.from_numpy(rotations))
    references = [reference_fk(HHI_PARENTS, rotations[b], offsets, root[b]) for b in range(5)]
    np.testing.assert_allclose(global_rot.numpy(), np.stack([rot for rot, _ in references]), atol=1e-12)
    # from the reference's global rotations (not ours), per-subject offsets broadcast over two frames each
    subject_offsets = np.stack([offsets, 1.5 * offsets])[:, None]                       # (2, 1, J, 3)
    ref_global = np.stack([rot for rot, _ in references])
    tiled = np.concatenate([ref_global, ref_global[:1]]).reshape(2, 3, *ref_global.shape[1:])
    roots = np.concatenate([root, root[:1]]).reshape(2, 3, 3)
    positions = fk.positions_from_global(torch.from_numpy(tiled), torch.from_numpy(subject_offsets),
                                         torch.from_numpy(roots))
    assert positions.shape == (2, 3, len(HHI_PARENTS), 3)
    local = np.concatenate([rotations, rotations[:1]]).reshape(2, 3, *rotations.shape[1:])
    for s in range(2):
        for f in range(3):
            _, expected = reference_fk(HHI_PARENTS, local[s, f], subject_offsets[s, 0], roots[s, f])
            np.testing.assert_allclose(positions[s, f].numpy(), expected, atol=1e-12)


def test_fk_keeps_link_lengths_and_broadcasts_per_subject_offsets():
    rng = np.random.default_rng(1)
    rotations, _, root = random_pose(rng, 6, len(HHI_PARENTS))
    offsets = rng.normal(size=(2, 1, len(HHI_PARENTS), 3)) * 0.3  # two subjects, three frames each
    positions = fk_positions(HHI_PARENTS, torch.from_numpy(rotations).reshape(2, 3, -1, 3, 3),
                             torch.from_numpy(offsets), torch.from_numpy(root).reshape(2, 3, 3))
    assert positions.shape == (2, 3, len(HHI_PARENTS), 3)
    parents = np.array(HHI_PARENTS[1:])
    bones = np.linalg.norm(positions[..., 1:, :].numpy() - positions[..., parents, :].numpy(), axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(np.linalg.norm(offsets[..., 1:, :], axis=-1), bones.shape),
                               atol=1e-12)


def test_fk_hand_computed_two_link_arm():
    # Root at (1, 0, 0); a 90 degree turn about Z at the root sends the x-offset of 0.5 m along +y.
    parents = (-1, 0, 1)
    rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    rotations = torch.stack([rz, torch.eye(3, dtype=torch.float64), torch.eye(3, dtype=torch.float64)])
    offsets = torch.tensor([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.25]], dtype=torch.float64)
    positions = fk_positions(parents, rotations, offsets, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))
    expected = torch.tensor([[1.0, 0.0, 0.0], [1.0, 0.5, 0.0], [1.0, 0.5, 0.25]], dtype=torch.float64)
    torch.testing.assert_close(positions, expected)


def test_fk_is_differentiable_in_rotations_and_offsets():
    rng = np.random.default_rng(2)
    rotations, offsets, root = random_pose(rng, 2, 5)
    parents = (-1, 0, 1, 1, 3)
    rot = torch.from_numpy(rotations).requires_grad_()
    off = torch.from_numpy(offsets).requires_grad_()
    fk = ForwardKinematics(parents)
    assert torch.autograd.gradcheck(lambda r, o: fk.positions(r, o, torch.from_numpy(root)), (rot, off))
    assert torch.autograd.gradcheck(lambda r, o: fk.positions_from_global(r, o, torch.from_numpy(root)), (rot, off))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fk_keeps_dtype(dtype):
    fk = ForwardKinematics(HHI_PARENTS)
    eye = torch.eye(3, dtype=dtype).expand(4, len(HHI_PARENTS), 3, 3)
    out = fk.positions(eye, torch.zeros(len(HHI_PARENTS), 3, dtype=dtype), torch.zeros(4, 3, dtype=dtype))
    assert out.dtype == dtype and out.shape == (4, len(HHI_PARENTS), 3)
