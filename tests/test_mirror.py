"""Left-right mirroring: joint pairs from the names of real trees, mirrored states against scipy and a
hand-built pose, and the trainer's train.mirror."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinpred.training import trainer
from kinpred.errors import KinpredError
from kinpred.skeleton import HHI_JOINT_NAMES, HHI_PARENTS, AgentState
from kinpred.skeleton.bvh import read_bvh
from kinpred.skeleton.mirror import mirror_permutation, mirror_some, mirror_state
from fixture_files import BANDAI_WALK, CMU_WALK, MOCAPBANK_WALK
from test_representations import numpy_fk
from test_training import smooth_windows, tiny_config


def pairs(names, partner):
    return {(names[j], names[p]) for j, p in enumerate(partner) if j < p}


def test_pairs_of_the_hhi_tree_by_hand():
    partner = mirror_permutation(HHI_JOINT_NAMES, HHI_PARENTS)
    sides = ("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot", "ToeBase")
    assert pairs(HHI_JOINT_NAMES, partner) == {(f"Left{s}", f"Right{s}") for s in sides}
    for name in ("Hips", "Spine", "Spine1", "Neck", "Head"):
        assert partner[HHI_JOINT_NAMES.index(name)] == HHI_JOINT_NAMES.index(name)


@pytest.mark.parametrize("path, count, examples", [
    (BANDAI_WALK, 8, {("Hand_L", "Hand_R"), ("Toes_L", "Toes_R")}),
    (CMU_WALK, 12, {("LHipJoint", "RHipJoint"), ("lhand", "rhand"), ("LeftWrist", "RightWrist")}),
    (MOCAPBANK_WALK, 7, {("LeftCollar", "RightCollar"), ("LeftAnkle", "RightAnkle")}),
])
def test_pairs_of_real_trees_by_their_naming_styles(path, count, examples):
    skeleton = read_bvh(path, unit="cm").skeleton
    found = pairs(skeleton.names, mirror_permutation(skeleton.names, skeleton.parents))
    assert len(found) == count and examples <= found
    assert ("lowerback", "rowerback") not in found   # a midline joint whose name starts with "l"


def test_names_without_pairs_or_pairs_that_do_not_mirror_the_tree_are_refused():
    with pytest.raises(KinpredError, match="no left/right joint pairs"):
        mirror_permutation(("Hips", "Spine", "Head"), (-1, 0, 1))
    # RightArm hangs from the spine, LeftArm from its shoulder
    names = ("Hips", "Spine", "LeftShoulder", "LeftArm", "RightShoulder", "RightArm")
    with pytest.raises(KinpredError, match="LeftArm / RightArm does not mirror the tree"):
        mirror_permutation(names, (-1, 0, 1, 2, 1, 1))


def random_state(rng, batch=(2, 3)) -> AgentState:
    joints = len(HHI_PARENTS)
    rotations = Rotation.random(int(np.prod(batch)) * joints, random_state=rng.integers(1 << 30)).as_matrix()
    rotations = rotations.reshape(*batch, joints, 3, 3)
    offsets = rng.normal(size=(batch[0], joints, 3)) * 0.15
    root = rng.normal(size=(*batch, 3))
    positions = np.stack([numpy_fk(HHI_PARENTS, rotations[b], offsets[b], root[b]) for b in range(batch[0])])
    return AgentState(*(torch.tensor(x) for x in (positions, root, rotations, offsets)))


def test_mirrored_rotations_and_offsets_give_the_mirrored_positions_by_the_reference_fk():
    state = random_state(np.random.default_rng(0))
    partner = mirror_permutation(HHI_JOINT_NAMES, HHI_PARENTS)
    mirrored = mirror_state(state, partner)
    expected = state.positions.numpy()[..., list(partner), :] * [-1.0, 1.0, 1.0]
    np.testing.assert_allclose(mirrored.positions.numpy(), expected)
    for b in range(2):
        np.testing.assert_allclose(numpy_fk(HHI_PARENTS, mirrored.local_rotations[b].numpy(),
                                            mirrored.offsets[b].numpy(), mirrored.root_translation[b].numpy()),
                                   expected[b], atol=1e-12)
    # M R M turns by the same angle about the mirrored axis: rotvec (x, y, z) -> (x, -y, -z) (scipy)
    rotvec = Rotation.from_matrix(state.local_rotations.numpy().reshape(-1, 3, 3)).as_rotvec()
    swapped = Rotation.from_matrix(mirrored.local_rotations.numpy()[..., list(partner), :, :].reshape(-1, 3, 3))
    np.testing.assert_allclose(swapped.as_rotvec(), rotvec * [1.0, -1.0, -1.0], atol=1e-9)
    twice = mirror_state(mirrored, partner)
    for a, b in zip(dataclasses.astuple(twice), dataclasses.astuple(state)):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_a_raised_left_arm_becomes_a_raised_right_arm():
    """By hand: T-pose offsets (left = +x), LeftArm turned 90° about z lifts the left hand; in the mirror image
    the right hand is up, at the left hand's place with x negated, and the left arm is level."""
    names, parents = HHI_JOINT_NAMES, HHI_PARENTS
    offsets = torch.zeros(len(names), 3, dtype=torch.float64)
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        for joint, length in (("Shoulder", 0.2), ("Arm", 0.1), ("ForeArm", 0.3), ("Hand", 0.25)):
            offsets[names.index(side + joint)] = torch.tensor([sign * length, 0.0, 0.0])
    offsets[names.index("LeftShoulder"), 1] = offsets[names.index("RightShoulder"), 1] = 0.5
    rotations = torch.eye(3, dtype=torch.float64).repeat(len(names), 1, 1)
    rotations[names.index("LeftArm")] = torch.tensor(Rotation.from_euler("z", 90, degrees=True).as_matrix())
    root = torch.tensor([0.3, 1.0, 0.0], dtype=torch.float64)
    positions = torch.tensor(numpy_fk(parents, rotations.numpy(), offsets.numpy(), root.numpy()))
    left_hand, right_hand = names.index("LeftHand"), names.index("RightHand")
    np.testing.assert_allclose(positions[left_hand].numpy(), [0.3 + 0.2 + 0.1, 1.0 + 0.5 + 0.55, 0.0], atol=1e-12)
    mirrored = mirror_state(AgentState(positions, root, rotations, offsets), mirror_permutation(names, parents))
    np.testing.assert_allclose(mirrored.positions[right_hand].numpy(), [-0.6, 2.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(mirrored.positions[left_hand].numpy(), [-0.3 + 0.2 + 0.1 + 0.3 + 0.25, 1.5, 0.0],
                               atol=1e-12)
    np.testing.assert_allclose(numpy_fk(parents, mirrored.local_rotations.numpy(), mirrored.offsets.numpy(),
                                        mirrored.root_translation.numpy())[right_hand], [-0.6, 2.05, 0.0], atol=1e-12)


def test_mirror_some_mirrors_the_chosen_windows_of_every_agent_and_nothing_else():
    rng = np.random.default_rng(1)
    states = (random_state(rng), random_state(rng))
    partner = mirror_permutation(HHI_JOINT_NAMES, HHI_PARENTS)
    out = mirror_some(states, partner, torch.tensor([True, False]))
    for state, result in zip(states, out):
        mirrored = mirror_state(state, partner)
        for a, b, c in zip(dataclasses.astuple(result), dataclasses.astuple(mirrored), dataclasses.astuple(state)):
            torch.testing.assert_close(a[0], b[0], rtol=0, atol=0)
            torch.testing.assert_close(a[1], c[1], rtol=0, atol=0)


def test_training_mirrors_the_configured_share_of_windows(tmp_path, monkeypatch):
    chosen = []
    real = trainer.mirror_some

    def spy(states, partner, picked):
        chosen.append(picked.clone())
        return real(states, partner, picked)

    monkeypatch.setattr(trainer, "mirror_some", spy)
    windows = smooth_windows(takes=4, frames=60)
    trainer.train_on_windows(tiny_config(epochs=2, mirror=0.5), windows, None, tmp_path / "run", device="cpu",
                             progress=False)
    picked = torch.cat(chosen)
    assert len(picked) == 2 * len(windows) and 0.35 < picked.float().mean() < 0.65


def test_mirror_on_a_tree_without_pairs_names_the_key(tmp_path):
    windows = smooth_windows()
    windows = dataclasses.replace(windows, joint_names=tuple(f"j{j}" for j in range(len(HHI_PARENTS))))
    with pytest.raises(KinpredError, match=r"train.mirror = 0.5: no left/right joint pairs"):
        trainer.train_on_windows(tiny_config(epochs=1, mirror=0.5), windows, None, tmp_path / "run",
                                 device="cpu", progress=False)
