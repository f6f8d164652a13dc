"""Windows: counts by the protocol formula, content against scipy FK of the written angles, the cache."""

import dataclasses
import os
import time

import numpy as np
import pytest
import torch
from data_builders import reference_positions, write_person, write_take
from scipy.spatial.transform import Rotation

import kinpred.data.windows as windows_module
from kinpred.data.bench import bench_windows
from kinpred.data.index import index_dataset
from kinpred.data.manifest import write_manifest
from kinpred.data.protocol import Protocol
from kinpred.data.windows import load_take, load_windows
from kinpred.errors import KinpredError


@pytest.fixture
def dataset(tmp_path):
    """Two train takes (AA-RM 300 frames, BC-CC 250), one test take (GR-JW 265), indexed."""
    rng = np.random.default_rng(5)
    written = {"AA-RM": write_take(tmp_path, "AA-RM", "AA", "RM", "ChairLever", 1, rng, frames=300),
               "BC-CC": write_take(tmp_path, "BC-CC", "BC", "CC", "BedSideAssist", 1, rng, frames=250),
               "GR-JW": write_take(tmp_path, "GR-JW", "GR", "JW", "ChairHug", 1, rng, frames=265)}
    write_manifest(tmp_path / "manifest.csv", index_dataset(tmp_path).takes)
    return tmp_path, written


@pytest.fixture
def count_builds(monkeypatch):
    """Count how often a take is built from its BVH files (a cache miss)."""
    calls = []
    build = windows_module.read_take_arrays

    def counting(root, take, protocol, description):
        calls.append(take.pair)
        return build(root, take, protocol, description)

    monkeypatch.setattr(windows_module, "read_take_arrays", counting)
    return calls


def test_window_count_follows_the_protocol(dataset):
    root, _ = dataset
    train = load_windows(root, "train", progress=False)
    # AA-RM: 300 frames -> 60 at 24 fps -> starts 0, 3, 6, 9, 12; BC-CC: 250 -> 50 -> start 0 only.
    assert len(train) == 6
    assert [take.pair for take in train.takes] == ["AA-RM", "BC-CC"]
    assert train.window_take.tolist() == [0, 0, 0, 0, 0, 1]
    assert train.window_start.tolist() == [0, 3, 6, 9, 12, 0]
    # O = 10, F = 5, stride 4 at 30 fps (step 4): 300 -> 75 frames, starts 0..60 -> 16; 250 -> 63 -> 13.
    other = load_windows(root, "train", Protocol(fps=30.0, observed=10, future=5, stride=4), progress=False)
    assert len(other) == 16 + 13
    assert len(load_windows(root, "test", progress=False)) == 2  # 265 -> 53 frames -> starts 0, 3


def _reference_window(written, start: int, frames: int, step: int = 5) -> np.ndarray:
    source = (start + np.arange(frames)) * step
    return reference_positions(written)[source]


def test_window_content_is_the_downsampled_take(dataset):
    root, written = dataset
    train = load_windows(root, "train", progress=False)
    cg, cr = train.get(torch.tensor([3, 5]))  # AA-RM from frame 9, BC-CC from frame 0
    assert cg.positions.shape == (2, 48, 21, 3) and cg.local_rotations.shape == (2, 48, 21, 3, 3)
    assert cg.root_translation.shape == (2, 48, 3) and cg.offsets.shape == (2, 21, 3)
    assert cg.positions.dtype == torch.float32
    aa_cg, aa_cr = written["AA-RM"]
    bc_cg, _ = written["BC-CC"]
    np.testing.assert_allclose(cg.positions[0].numpy(), _reference_window(aa_cg, 9, 48), atol=2e-5)
    np.testing.assert_allclose(cr.positions[0].numpy(), _reference_window(aa_cr, 9, 48), atol=2e-5)
    np.testing.assert_allclose(cg.positions[1].numpy(), _reference_window(bc_cg, 0, 48), atol=2e-5)
    source = (9 + np.arange(48)) * 5
    np.testing.assert_allclose(cg.root_translation[0].numpy(), aa_cg.root_translation[source], atol=1e-6)
    np.testing.assert_allclose(cr.offsets[0].numpy(), aa_cr.offsets, atol=1e-6)
    expected = Rotation.from_euler("ZXY", aa_cr.angles_deg[source].reshape(-1, 3), degrees=True).as_matrix()
    np.testing.assert_allclose(cr.local_rotations[0].numpy().reshape(-1, 3, 3), expected, atol=1e-5)


def test_load_take_is_the_whole_take(dataset):
    root, written = dataset
    take = load_windows(root, "test", progress=False).takes[0]
    cg, cr = load_take(root, take)
    assert cg.positions.shape == (53, 21, 3) and cr.offsets.shape == (21, 3)
    np.testing.assert_allclose(cr.positions.numpy(), _reference_window(written["GR-JW"][1], 0, 53), atol=2e-5)


def test_cache_is_reused_and_rebuilt_when_a_file_or_the_rate_changes(dataset, count_builds):
    root, written = dataset
    for path in root.rglob("*.bvh"):  # files that look settled, so that their hashes are remembered
        os.utime(path, (time.time() - 3600, time.time() - 3600))
    first = load_windows(root, "train", progress=False)
    assert sorted(count_builds) == ["AA-RM", "BC-CC"] and (root / ".kinpred_cache").is_dir()
    again = load_windows(root, "train", progress=False)
    assert sorted(count_builds) == ["AA-RM", "BC-CC"]  # nothing rebuilt
    torch.testing.assert_close(again.get(torch.arange(6))[1].positions, first.get(torch.arange(6))[1].positions)

    # Windowing parameters only re-index the cached frames; the rate is part of the key.
    load_windows(root, "train", Protocol(observed=12, stride=2), progress=False)
    assert len(count_builds) == 2
    load_windows(root, "train", Protocol(fps=40.0), progress=False)
    assert len(count_builds) == 4

    # A changed file (same name, new motion) rebuilds that take only, and the windows show the new motion.
    replaced = write_person(written["BC-CC"][0].path, np.random.default_rng(9), 250)
    changed = load_windows(root, "train", progress=False)
    assert count_builds[4:] == ["BC-CC"]
    np.testing.assert_allclose(changed.get(torch.tensor([5]))[0].positions[0].numpy(),
                               _reference_window(replaced, 0, 48), atol=2e-5)


def test_cache_dir_can_be_elsewhere(dataset, tmp_path_factory, count_builds):
    root, _ = dataset
    elsewhere = tmp_path_factory.mktemp("cache")
    load_windows(root, "test", cache_dir=elsewhere, progress=False)
    load_windows(root, "test", cache_dir=elsewhere, progress=False)
    assert count_builds == ["GR-JW"] and not (root / ".kinpred_cache").exists()
    assert list(elsewhere.glob("*.npz"))


def test_load_windows_needs_an_index_and_takes(tmp_path, dataset):
    with pytest.raises(KinpredError, match="kinpred index"):
        load_windows(tmp_path / "empty", "train", progress=False)
    root, _ = dataset
    with pytest.raises(KinpredError, match="no takes of split 'pretrain'"):
        load_windows(root, "pretrain", progress=False)


def test_a_rate_that_is_not_a_whole_fraction_is_interpolated(dataset):
    # 120 fps -> 50 fps (ratio 2.4): frames at k / 50 s; rotations by slerp, translations linearly (scipy).
    from scipy.spatial.transform import Slerp

    from kinpred.skeleton.bvh import read_bvh

    root, _ = dataset
    windows = load_windows(root, "train", Protocol(source_fps=120.0, fps=50.0), progress=False)
    take = windows.takes[0]
    motion = read_bvh(root / take.cg_file)
    expected_frames = int((take.frames - 1) * 50 / 120) + 1
    assert windows.protocol.frames_at_fps(take.frames, take.fps) == expected_frames
    frames = torch.arange(expected_frames)
    cg = windows.agents[0]
    times = np.arange(take.frames) / 120.0
    for joint in (0, 7):
        slerp = Slerp(times, Rotation.from_matrix(motion.local_rotations[:take.frames, joint]))
        np.testing.assert_allclose(cg.local_rotations[frames, joint].numpy(),
                                   slerp(frames.numpy() / 50.0).as_matrix(), atol=1e-6)
    for axis in range(3):
        np.testing.assert_allclose(cg.root_translation[frames, axis].numpy(),
                                   np.interp(frames.numpy() / 50.0, times, motion.root_translation[:take.frames, axis]),
                                   atol=1e-6)


def test_bench_reports_the_window_set_it_loaded(dataset):
    root, _ = dataset
    result = bench_windows(root, "train", batch_size=4, batches=1, progress=False)
    # 60 + 50 frames at 24 fps, 2 takes; per frame and agent 3 + 21*9 + 21*3 floats, per take and agent 21*3.
    assert (result.takes, result.frames, result.windows) == (2, 110, 6)
    assert result.memory_mb * 2**20 == 2 * 4 * (110 * (3 + 189 + 63) + 2 * 63)


def _heading_frame(rotation: np.ndarray, pelvis: np.ndarray):
    """World -> an agent's heading frame by hand: the yaw of its root's forward axis (R e_z on the floor) turned
    to +z, the floor point under its pelvis at the origin."""
    forward = rotation @ np.array([0.0, 0.0, 1.0])
    turn = Rotation.from_euler("y", -np.arctan2(forward[0], forward[2])).as_matrix()
    floor = pelvis * np.array([1.0, 0.0, 1.0])
    return lambda points: (points - floor) @ turn.T


def test_stranger_partners_stand_where_the_recorded_partner_stood_and_move_as_another_window(dataset):
    root, _ = dataset
    own = load_windows(root, "train", progress=False)                 # 6 windows: 5 of AA-RM, 1 of BC-CC
    strangers = own.with_stranger_partners()
    assert strangers.stranger_windows(torch.arange(6)).tolist() == [3, 4, 5, 0, 1, 2]   # half the set away
    cg, cr = own.get(torch.arange(6))
    first, partner = strangers.get(torch.arange(6))
    last = own.protocol.observed - 1
    for field in ("positions", "root_translation", "local_rotations", "offsets"):
        assert torch.equal(getattr(first, field), getattr(cg, field))          # the first agent is its own
    for window, other in enumerate([3, 4, 5, 0, 1, 2]):
        # the stranger, seen from this window's caregiver, is where it stood seen from its own caregiver
        ours = _heading_frame(cg.local_rotations[window, last, 0].double().numpy(),
                              cg.positions[window, last, 0].double().numpy())
        theirs = _heading_frame(cg.local_rotations[other, last, 0].double().numpy(),
                                cg.positions[other, last, 0].double().numpy())
        np.testing.assert_allclose(ours(partner.positions[window].double().numpy()),
                                   theirs(cr.positions[other].double().numpy()), atol=1e-4)
        # a rigid move: the stranger's body, its joints' rotations below the root and its offsets are its own
        assert torch.allclose(partner.local_rotations[window, :, 1:], cr.local_rotations[other, :, 1:])
        assert torch.equal(partner.offsets[window], cr.offsets[other])
        np.testing.assert_allclose(partner.positions[window, :, 0].numpy(),
                                   (partner.root_translation[window] + partner.offsets[window, 0]).numpy(), atol=1e-5)
    with pytest.raises(KinpredError, match="two agents and two windows.* 1 agent"):
        dataclasses.replace(own, agents=own.agents[:1]).with_stranger_partners()
    with pytest.raises(KinpredError, match="two agents and two windows.* 1 window"):   # a window is no stranger
        one = dataclasses.replace(own, window_take=own.window_take[:1], window_start=own.window_start[:1])
        one.with_stranger_partners()
