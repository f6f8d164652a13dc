"""Representations, canonical frame, pair codec and normalizer, against a numpy FK and scipy rotations."""


import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinpred.errors import KinpredError
from kinpred.representations import (Normalizer, PairCodec, RigidTransform, canonical_transform, get_representation,
                                     heading_yaw)
from kinpred.skeleton import AgentState
from kinpred.skeleton.bvh import read_bvh
from kinpred.skeleton.hhi import HHI_PARENTS
from fixture_files import MOCAPBANK_WALK

FIXTURE = MOCAPBANK_WALK
NAMES = ("position", "rotmat", "rot6d", "quat")
ANGLE_NAMES = NAMES[1:]
PROJECTIONS = ("svd", "gram_schmidt")
TOLERANCE_M = 1e-6


def numpy_global_rotations(parents, local_rotations: np.ndarray) -> np.ndarray:
    """Reference global rotations, one joint at a time: (..., J, 3, 3) -> (..., J, 3, 3)."""
    glob = [local_rotations[..., 0, :, :]]
    for joint in range(1, len(parents)):
        glob.append(glob[parents[joint]] @ local_rotations[..., joint, :, :])
    return np.stack(glob, axis=-3)


def numpy_fk(parents, local_rotations: np.ndarray, offsets: np.ndarray, root_translation: np.ndarray) -> np.ndarray:
    """Reference FK, one joint at a time: (..., J, 3, 3), (J, 3), (..., 3) -> positions (..., J, 3)."""
    glob = numpy_global_rotations(parents, local_rotations)
    positions = [root_translation + offsets[0]]
    for joint in range(1, len(parents)):
        parent = parents[joint]
        positions.append(positions[parent] + np.einsum("...ij,j->...i", glob[..., parent, :, :], offsets[joint]))
    return np.stack(positions, axis=-2)


def make_state(parents, rotations: np.ndarray, offsets: np.ndarray, root_translation: np.ndarray) -> AgentState:
    """AgentState (float64) with positions from the reference FK; offsets broadcast to the batch dims."""
    positions = numpy_fk(parents, rotations, offsets, root_translation)
    batch = rotations.shape[:-4]
    return AgentState(torch.tensor(positions), torch.tensor(root_translation), torch.tensor(rotations),
                      torch.tensor(np.broadcast_to(offsets, (*batch, *offsets.shape)).copy()))


def random_state(rng: np.random.Generator, batch=(3,), frames=5, parents=HHI_PARENTS, gimbal_lock=False):
    """Random HHI-like poses: scipy-random rotations (or ZXY gimbal-lock ones), offsets ~ 15 cm."""
    joints = len(parents)
    count = int(np.prod((*batch, frames, joints)))
    if gimbal_lock:
        eulers = rng.uniform(-np.pi, np.pi, size=(count, 3))
        eulers[:, 1] = rng.choice([-1.0, 1.0], size=count) * np.pi / 2
        rotations = Rotation.from_euler("ZXY", eulers).as_matrix()
    else:
        rotations = Rotation.random(count, random_state=rng.integers(1 << 30)).as_matrix()
    rotations = rotations.reshape(*batch, frames, joints, 3, 3)
    offsets = rng.normal(size=(joints, 3)) * 0.15
    offsets[0] = 0.0
    root = rng.normal(size=(*batch, frames, 3)) + np.array([0.0, 1.0, 0.0])
    return make_state(parents, rotations, offsets, root)


def assert_same_state(actual: AgentState, expected: AgentState, rotations: bool = True) -> None:
    torch.testing.assert_close(actual.positions, expected.positions, atol=TOLERANCE_M, rtol=0)
    torch.testing.assert_close(actual.root_translation, expected.root_translation, atol=TOLERANCE_M, rtol=0)
    if rotations:
        torch.testing.assert_close(actual.local_rotations, expected.local_rotations, atol=1e-9, rtol=0)


@pytest.fixture(scope="module")
def walk() -> tuple[tuple[int, ...], AgentState]:
    """The tree and 60 frames of the real mocapbank walk (19 joints, not the HHI tree), FK by the reference."""
    motion = read_bvh(FIXTURE, unit="cm")
    parents = motion.skeleton.parents
    return parents, make_state(parents, motion.local_rotations[:60], motion.skeleton.offsets,
                               motion.root_translation[:60])


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("projection", PROJECTIONS)
@pytest.mark.parametrize("gimbal_lock", (False, True))
def test_round_trip_on_random_hhi_poses(name, projection, gimbal_lock):
    state = random_state(np.random.default_rng(0), gimbal_lock=gimbal_lock)
    representation = get_representation(name, projection=projection)
    features = representation.encode(state)
    assert features.shape == (3, 5, representation.dim)
    decoded = representation.decode(features, state.offsets)
    assert_same_state(decoded, state, rotations=representation.is_angle)
    assert (decoded.local_rotations is None) == (name == "position")


@pytest.mark.parametrize("name", NAMES)
def test_round_trip_on_the_real_walk_with_its_own_tree(name, walk):
    parents, state = walk
    representation = get_representation(name, parents)
    decoded = representation.decode(representation.encode(state), state.offsets)
    assert_same_state(decoded, state, rotations=representation.is_angle)


@pytest.mark.parametrize("name", ANGLE_NAMES)
def test_global_rotations_round_trip_and_are_the_composed_rotations(name, walk):
    """rotations = "global": features are each joint's rotation composed down the tree (the reference, one
    joint at a time), the decode returns the original local rotations and positions; on random HHI poses and
    on the real walk with its own tree."""
    for parents, state in ((HHI_PARENTS, random_state(np.random.default_rng(2))), walk):
        representation = get_representation(name, parents, rotations="global")
        features = representation.encode(state)
        decoded = representation.decode(features, state.offsets)
        assert_same_state(decoded, state)
        if name == "rotmat":
            expected = numpy_global_rotations(parents, state.local_rotations.numpy())
            np.testing.assert_allclose(features[..., 3:].unflatten(-1, (len(parents), 3, 3)).numpy(), expected,
                                       atol=1e-12)
            local = get_representation(name, parents).encode(state)
            np.testing.assert_allclose(features[..., :12].numpy(), local[..., :12].numpy())  # root token alike


def test_global_rotations_are_refused_for_positions():
    with pytest.raises(KinpredError, match="no rotations"):
        get_representation("position", rotations="global")
    with pytest.raises(KinpredError, match="unknown rotations"):
        get_representation("rot6d", rotations="world")


def test_feature_sizes_and_token_slices():
    """Sizes by hand: position 3J; angle 3 + kJ with k = 9, 6, 4; J = 21 (HHI) and 19 (mocapbank)."""
    walk_parents = (-1, 0, 1, 2, 3, 4, 5, 2, 7, 8, 9, 2, 11, 0, 13, 14, 0, 16, 17)
    expected = {"position": (63, 57), "rotmat": (192, 174), "rot6d": (129, 117), "quat": (87, 79)}
    for name, dims in expected.items():
        for parents, dim in zip((HHI_PARENTS, walk_parents), dims):
            representation = get_representation(name, parents)
            assert representation.dim == dim
            slices = representation.token_slices
            assert len(slices) == len(parents)
            assert [s.start for s in slices] == [0] + [s.stop for s in slices[:-1]] and slices[-1].stop == dim
            k = {"position": 0, "rotmat": 9, "rot6d": 6, "quat": 4}[name]
            assert slices[0] == slice(0, 3 + k)  # root token: translation (+ root rotation)


@pytest.mark.parametrize("name", ANGLE_NAMES)
@pytest.mark.parametrize("rotations", ("local", "global"))
def test_joint_positions_join_each_token_and_decoding_reads_the_rotations(name, rotations, walk):
    """joint_positions: token j (j > 0) is the token without them followed by p_j − p_pelvis (from the state's
    positions, the reference FK's on the walk); sizes by hand (HHI rot6d: 3 + 6 + 20 × 9 = 189); decoding gives
    the state back, and position features set to noise change nothing."""
    for parents, state in ((HHI_PARENTS, random_state(np.random.default_rng(4))), walk):
        plain = get_representation(name, parents, rotations=rotations)
        representation = get_representation(name, parents, rotations=rotations, joint_positions=True)
        k, joints = {"rotmat": 9, "rot6d": 6, "quat": 4}[name], len(parents)
        assert representation.dim == 3 + k + (joints - 1) * (k + 3)
        if parents == HHI_PARENTS and name == "rot6d":
            assert representation.dim == 189
        features, expected = representation.encode(state), plain.encode(state)
        relative = (state.positions[..., 1:, :] - state.positions[..., :1, :]).numpy()
        assert representation.token_slices[0] == plain.token_slices[0] == slice(0, 3 + k)
        for j, (token, plain_token) in enumerate(zip(representation.token_slices, plain.token_slices)):
            np.testing.assert_array_equal(features[..., token][..., :plain_token.stop - plain_token.start].numpy(),
                                          expected[..., plain_token].numpy())
            if j:
                assert token.stop - token.start == k + 3
                np.testing.assert_allclose(features[..., token][..., k:].numpy(), relative[..., j - 1, :],
                                           atol=1e-12)
        noisy = features.clone()
        for token in representation.token_slices[1:]:
            noisy[..., token.stop - 3:token.stop] = torch.randn_like(noisy[..., token.stop - 3:token.stop])
        assert_same_state(representation.decode(noisy, state.offsets), state)
        floor = representation.feature_floor
        assert floor[:3].eq(1e-3).all() and floor[3:3 + k].eq(1e-2).all()
        np.testing.assert_allclose(floor[representation.token_slices[1]].numpy(), [1e-2] * k + [1e-3] * 3)


def test_joint_positions_are_refused_for_positions():
    with pytest.raises(KinpredError, match="joint_positions: the position representation"):
        get_representation("position", joint_positions=True)


@pytest.mark.parametrize("name", ANGLE_NAMES)
@pytest.mark.parametrize("projection", PROJECTIONS)
@pytest.mark.parametrize("rotations", ("local", "global"))
def test_noisy_and_zero_features_decode_to_rotations_with_exact_link_lengths(name, projection, rotations):
    state = random_state(np.random.default_rng(1))
    representation = get_representation(name, projection=projection, rotations=rotations)
    features = representation.encode(state)
    for corrupted in (features + torch.randn_like(features), torch.zeros_like(features)):
        decoded = representation.decode(corrupted, state.offsets)
        rotations = decoded.local_rotations
        assert (rotations.transpose(-1, -2) @ rotations - torch.eye(3, dtype=rotations.dtype)).abs().max() < 1e-5
        assert (torch.linalg.det(rotations) - 1).abs().max() < 1e-5
        parents = torch.tensor(HHI_PARENTS[1:])
        bones = decoded.positions[..., 1:, :] - decoded.positions[..., parents, :]
        lengths = np.linalg.norm(state.offsets.numpy()[:, 1:], axis=-1)[:, None, :]
        np.testing.assert_allclose(bones.norm(dim=-1).numpy(), np.broadcast_to(lengths, bones.shape[:-1]),
                                   atol=TOLERANCE_M)


def test_quaternion_sign_is_canonical_and_both_signs_decode_alike():
    state = random_state(np.random.default_rng(2))
    representation = get_representation("quat")
    features = representation.encode(state)
    quats = features[..., 3:].unflatten(-1, (21, 4))
    assert (quats[..., 3] >= 0).all()
    reference = Rotation.from_matrix(state.local_rotations.reshape(-1, 3, 3).numpy()).as_quat()
    np.testing.assert_allclose(quats.reshape(-1, 4).numpy(), reference * np.sign(reference[:, 3:]), atol=1e-12)
    flip = torch.ones(21, 4, dtype=features.dtype)
    flip[::2] = -1.0  # negate every other joint's quaternion, the root's included
    flipped = torch.cat((features[..., :3], (quats * flip).flatten(-2)), dim=-1)
    scaled = torch.cat((features[..., :3], (quats * 3.0).flatten(-2)), dim=-1)
    for other in (flipped, scaled):
        assert_same_state(representation.decode(other, state.offsets), state)


def test_encode_needs_rotations_and_decode_checks_sizes():
    state = random_state(np.random.default_rng(3))
    positions_only = AgentState(state.positions, state.root_translation, None, state.offsets)
    with pytest.raises(KinpredError, match="local rotations"):
        get_representation("rot6d").encode(positions_only)
    with pytest.raises(KinpredError, match="129 features"):
        get_representation("rot6d").decode(torch.zeros(2, 5, 128), state.offsets)
    with pytest.raises(KinpredError, match="unknown representation"):
        get_representation("euler")
    with pytest.raises(KinpredError, match="projection"):
        get_representation("rotmat", projection="qr")


def test_heading_yaw_is_scipys_intrinsic_yxz_first_angle():
    rotations = Rotation.random(200, random_state=4)
    yaw = heading_yaw(torch.tensor(rotations.as_matrix())).numpy()
    np.testing.assert_allclose(yaw, rotations.as_euler("YXZ")[:, 0], atol=1e-9)
    # A pelvis pitched 90 degrees forward: the forward axis is vertical, the lateral axis gives the heading.
    pitched = Rotation.from_euler("YXZ", [[0.7, np.pi / 2, 0.0], [-2.0, -np.pi / 2, 0.0]]).as_matrix()
    np.testing.assert_allclose(heading_yaw(torch.tensor(pitched)).numpy(), [0.7, -2.0], atol=1e-9)


def test_canonical_frame_puts_the_cg_pelvis_at_the_origin_facing_z_and_inverts_exactly():
    state = random_state(np.random.default_rng(5), batch=(4,), frames=6)
    transform = canonical_transform(state, 3)
    canonical = transform.apply(state)
    pelvis = canonical.positions[:, 3, 0].numpy()
    np.testing.assert_allclose(pelvis[:, [0, 2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(pelvis[:, 1], state.positions[:, 3, 0, 1].numpy(), atol=1e-12)  # floor stays y = 0
    root = Rotation.from_matrix(canonical.local_rotations[:, 3, 0].numpy())
    np.testing.assert_allclose(root.as_euler("YXZ")[:, 0], 0.0, atol=1e-9)
    # The moved state is still one skeleton: its positions are the FK of its rotations.
    fk = numpy_fk(HHI_PARENTS, canonical.local_rotations.numpy(), state.offsets[0].numpy(),
                  canonical.root_translation.numpy())
    np.testing.assert_allclose(canonical.positions.numpy(), fk, atol=1e-12)
    torch.testing.assert_close(canonical.local_rotations[..., 1:, :, :], state.local_rotations[..., 1:, :, :])
    assert_same_state(transform.inverse().apply(canonical), state)


def test_rigid_transform_keeps_root_offset_invariant():
    """With a nonzero root offset, positions[0] = root_translation + offsets[0] still holds after a move."""
    rng = np.random.default_rng(6)
    state = random_state(rng)
    offsets = state.offsets.clone()
    offsets[:, 0] = torch.tensor([0.1, -0.2, 0.3], dtype=offsets.dtype)
    state = make_state(HHI_PARENTS, state.local_rotations.numpy(), offsets[0].numpy(), state.root_translation.numpy())
    transform = RigidTransform(torch.tensor(Rotation.random(3, random_state=7).as_matrix()),
                               torch.tensor(rng.normal(size=(3, 3))))
    moved = transform.apply(state)
    torch.testing.assert_close(moved.positions[..., 0, :], moved.root_translation + state.offsets[:, None, 0, :])


@pytest.mark.parametrize("name", NAMES)
def test_pair_codec_round_trip_and_invariance_to_a_world_move(name):
    rng = np.random.default_rng(8)
    cg, cr = random_state(rng, frames=8), random_state(rng, frames=8)
    codec = PairCodec(get_representation(name), observed=5)
    features, transform = codec.encode(cg, cr)
    assert features.shape == (3, 8, 2, codec.representation.dim)
    cg_back, cr_back = codec.decode(features, cg.offsets, cr.offsets, transform)
    assert_same_state(cg_back, cg, rotations=codec.representation.is_angle)
    assert_same_state(cr_back, cr, rotations=codec.representation.is_angle)
    # The same scene turned about Y and shifted on the floor gives the same features.
    yaw = Rotation.from_euler("y", rng.uniform(-np.pi, np.pi, size=(3, 1))).as_matrix()
    world_move = RigidTransform(torch.tensor(yaw), torch.tensor(rng.normal(size=(3, 3)) * [1.0, 0.0, 1.0]))
    moved, _ = codec.encode(world_move.apply(cg), world_move.apply(cr))
    torch.testing.assert_close(moved, features, atol=1e-9, rtol=0)


def test_pair_codec_decodes_sample_dims_with_unsqueezed_transform_and_offsets():
    rng = np.random.default_rng(9)
    cg, cr = random_state(rng, frames=6), random_state(rng, frames=6)
    codec = PairCodec(get_representation("rot6d"), observed=3)
    features, transform = codec.encode(cg, cr)
    samples = features[:, None].expand(3, 2, *features.shape[1:])
    per_sample = RigidTransform(transform.rotation[:, None], transform.translation[:, None])
    cg_back, _ = codec.decode(samples, cg.offsets[:, None], cr.offsets[:, None], per_sample)
    torch.testing.assert_close(cg_back.positions[:, 1], cg.positions, atol=TOLERANCE_M, rtol=0)


def test_pair_codec_rejects_short_windows():
    state = random_state(np.random.default_rng(10), frames=4)
    with pytest.raises(KinpredError, match="shorter"):
        PairCodec(get_representation("position"), observed=5).encode(state, state)


def test_normalizer_standardizes_per_agent_and_feature_and_round_trips_through_state_dict():
    rng = np.random.default_rng(11)
    data = rng.normal(loc=rng.normal(size=(2, 7)) * 5, scale=rng.uniform(0.1, 3.0, size=(2, 7)), size=(50, 4, 2, 7))
    data[..., 0, 3] = 2.5  # a constant feature
    features = torch.tensor(data)
    normalizer = Normalizer.fit(features, min_std=1e-3)
    flat = data.reshape(-1, 2, 7)
    np.testing.assert_allclose(normalizer.mean.numpy(), flat.mean(0), atol=1e-12)
    expected_std = np.maximum(flat.std(0), 1e-3)
    np.testing.assert_allclose(normalizer.std.numpy(), expected_std, atol=1e-12)
    assert normalizer.std[0, 3] == 1e-3
    normalized = normalizer.normalize(features).numpy().reshape(-1, 2, 7)
    np.testing.assert_allclose(normalized.mean(0), 0.0, atol=1e-9)
    np.testing.assert_allclose(normalized.std(0)[expected_std > 1e-3], 1.0, atol=1e-9)
    batched = Normalizer.fit((features[:20], features[20:]), min_std=1e-3)
    torch.testing.assert_close(batched.mean, normalizer.mean)
    torch.testing.assert_close(batched.std, normalizer.std)
    restored = Normalizer.from_state_dict(normalizer.state_dict())
    torch.testing.assert_close(restored.denormalize(normalizer.normalize(features)), features)
    with pytest.raises(KinpredError, match="NaN"):
        Normalizer.fit(torch.full((2, 3, 2, 4), float("nan")))


def test_feature_floor_keeps_a_locked_joint_from_being_blown_up_to_unit_variance():
    """A joint locked up to 1e-3 rad of jitter (a hand, a toe of a generated or fitted skeleton): with the
    representation's floor its normalized 6D entries stay near 0.1; with the plain 1e-4 floor they would be
    noise of unit variance that every loss must chase."""
    rng = np.random.default_rng(12)
    state = random_state(rng, batch=(40,), frames=6)
    rotations = state.local_rotations.numpy().copy()
    jitter = Rotation.from_rotvec(rng.normal(size=(40 * 6, 3)) * 1e-3).as_matrix().reshape(40, 6, 3, 3)
    rotations[..., 5, :, :] = jitter
    locked = make_state(HHI_PARENTS, rotations, state.offsets.numpy()[0], state.root_translation.numpy())
    representation = get_representation("rot6d", HHI_PARENTS)
    floor = representation.feature_floor
    assert floor.shape == (representation.dim,)
    assert torch.all(floor[:3] == 1e-3) and torch.all(floor[3:] == 1e-2)   # meters, then rotation entries
    assert torch.all(get_representation("position", HHI_PARENTS).feature_floor == 1e-3)
    features = representation.encode(locked)[..., None, :]                  # (40, 6, 1, D)
    token = representation.token_slices[5]
    floored = Normalizer.fit(features, min_std=floor).normalize(features)[..., token]
    plain = Normalizer.fit(features).normalize(features)[..., token]
    assert floored.std() < 0.2
    assert plain.std() > 0.5
