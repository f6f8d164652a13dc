"""The synthetic generator: files in HHI-Assist conventions, plausible bodies and motion, real coupling.

The tiny preset is generated once into a temporary folder and read back with the BVH reader; every
check below works on what the files say (independent of the generator's internals): scipy for joint
angles, the file names parsed by kinpred.data.names, FK positions for floors, feet and contacts.
"""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from kinpred.cli import main
from kinpred.data.manifest import MANIFEST_COLUMNS, read_manifest
from kinpred.data.names import parse_take_filename
from kinpred.data.splits import OFFICIAL_SPLITS, SPLIT_NAMES, split_takes
from kinpred.data.synth import generate_dataset
from kinpred.data.synth.dataset import preset_specs, write_take
from kinpred.skeleton.bvh import read_bvh
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.hhi import HHI_JOINT_NAMES, HHI_PARENTS, is_hhi_skeleton

FPS = 120.0
J = {name: index for index, name in enumerate(HHI_JOINT_NAMES)}
# Largest rotation (degrees) of a joint relative to its parent that a healthy adult reaches, generous
# (the rest pose is Motive's T-pose; shoulders, whose T-pose reference makes this meaningless, are left out).
MAX_ROTATION_DEG = {"Spine": 60, "Spine1": 60, "Neck": 80, "Head": 80, "LeftShoulder": 5, "RightShoulder": 5,
                    "LeftForeArm": 165, "RightForeArm": 165, "LeftHand": 5, "RightHand": 5,
                    "LeftUpLeg": 165, "RightUpLeg": 165, "LeftLeg": 165, "RightLeg": 165,
                    "LeftFoot": 80, "RightFoot": 80, "LeftToeBase": 5, "RightToeBase": 5}
_FK = ForwardKinematics(HHI_PARENTS)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth") / "tiny"
    takes = generate_dataset(root, "tiny", seed=0, progress=False)
    motions = {take.take + take.pair: (read_bvh(root / take.cg_file), read_bvh(root / take.cr_file))
               for take in takes}
    return root, takes, motions


def positions(motion) -> np.ndarray:
    """(F, 21, 3) joint positions of a read-back motion."""
    return _FK.positions(torch.from_numpy(motion.local_rotations), torch.from_numpy(motion.skeleton.offsets),
                         torch.from_numpy(motion.root_translation)).numpy()


def test_names_folders_and_manifest_match_the_files(tiny):
    root, takes, _ = tiny
    with open(root / "manifest.csv", newline="") as file:
        assert tuple(next(csv.reader(file))) == MANIFEST_COLUMNS
    assert read_manifest(root / "manifest.csv") == takes
    on_disk = {str(path.relative_to(root)) for path in root.rglob("*.bvh")}
    assert on_disk == {take.cg_file for take in takes} | {take.cr_file for take in takes}
    for take in takes:
        for path, role in ((take.cg_file, "cg"), (take.cr_file, "cr")):
            folder, name = path.split("/")
            parsed = parse_take_filename(name)
            assert parsed.role == role and parsed.pair == take.pair == folder
            assert re.fullmatch(r".+_Take \d+ \[\d{4}-\d\d-\d\d\]_[A-Z]+_50\.bvh", name)
            assert parsed.take_name == take.take


def test_tiny_covers_every_split_and_tasks_1_to_4(tiny):
    _, takes, _ = tiny
    assert {take.task for take in takes} == {1, 2, 3, 4}
    for split in SPLIT_NAMES:
        assert split_takes(takes, split), split
    assert {take.pair for take in split_takes(takes, "test")} <= set(OFFICIAL_SPLITS["test"])


def test_files_are_120_fps_hhi_skeletons_with_equal_frames(tiny):
    root, takes, motions = tiny
    for take in takes:
        cg, cr = motions[take.take + take.pair]
        for motion in (cg, cr):
            assert motion.fps == FPS and is_hhi_skeleton(motion.skeleton)
            assert set(motion.skeleton.channel_orders) == {"ZXY"}
            assert sorted(motion.skeleton.end_sites) == [J["Head"], J["LeftHand"], J["RightHand"],
                                                         J["LeftToeBase"], J["RightToeBase"]]
        assert cg.num_frames == cr.num_frames == take.frames
        header = (root / take.cg_file).read_text().split("MOTION")[0]
        assert "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation" in header


def test_a_subject_has_the_same_plausible_body_in_every_take(tiny):
    _, takes, motions = tiny
    bodies: dict[str, list] = {}
    for take in takes:
        cg, cr = take.pair.split("-")
        for initials, motion in zip((cg, cr), motions[take.take + take.pair]):
            bodies.setdefault(initials, []).append(motion.skeleton)
    shared = [initials for initials, skeletons in bodies.items() if len(skeletons) > 1]
    assert {"RM", "GR", "JW"} <= set(shared)  # RM is the receiver in AA-RM and the caregiver in RM-ED
    for initials in shared:
        np.testing.assert_allclose(bodies[initials][0].offsets, bodies[initials][1].offsets, atol=1e-9)
    for skeleton in (s[0] for s in bodies.values()):
        offsets = skeleton.offsets
        # Standing height in the T-pose: toe-to-hip and hip-to-head-top chains (the head's End Site on top).
        leg = -offsets[[J["LeftUpLeg"], J["LeftLeg"], J["LeftFoot"], J["LeftToeBase"]], 1].sum()
        trunk = offsets[[J["Spine"], J["Spine1"], J["Neck"], J["Head"]], 1].sum() + skeleton.end_sites[J["Head"]][1]
        assert 1.40 < leg + trunk < 2.05
        assert np.linalg.norm(offsets[J["LeftLeg"]]) == pytest.approx(np.linalg.norm(offsets[J["RightLeg"]]), rel=0.03)


def test_joint_rotations_stay_within_human_ranges(tiny):
    _, takes, motions = tiny
    for take in takes:
        for motion in motions[take.take + take.pair]:
            for name, limit in MAX_ROTATION_DEG.items():
                angles = Rotation.from_matrix(motion.local_rotations[:, J[name]]).magnitude()
                assert np.rad2deg(angles.max()) < limit, (take.take, name)
            for knee in ("LeftLeg", "RightLeg"):
                # The knee is a hinge that only flexes (shank backwards: positive rotation about X).
                rotvec = Rotation.from_matrix(motion.local_rotations[:, J[knee]]).as_rotvec()
                assert (rotvec[:, 0] > -np.deg2rad(5.0)).all()
                assert (np.abs(rotvec[:, 1:]) < np.deg2rad(5.0) + 0.2 * np.abs(rotvec[:, :1])).all()


def test_bodies_stay_above_the_floor_and_seated_feet_stay_planted(tiny):
    _, takes, motions = tiny
    for take in takes:
        for motion in motions[take.take + take.pair]:
            assert positions(motion)[..., 1].min() > 0.0, take.take
        if take.task == 1:
            receiver_ankles = positions(motions[take.take + take.pair][1])[:, [J["LeftFoot"], J["RightFoot"]]]
            slide = np.linalg.norm((receiver_ankles - receiver_ankles[:1])[..., [0, 2]], axis=-1)
            assert slide.max() < 0.02


def contact_frame(caregiver: np.ndarray, receiver: np.ndarray, threshold: float = 0.2) -> int:
    """First frame where both caregiver hands are within ``threshold`` m of the receiver's body
    (its joints and link midpoints); -1 if never."""
    parents = list(HHI_PARENTS[1:])
    body = np.concatenate([receiver, 0.5 * (receiver[:, 1:] + receiver[:, parents])], axis=1)
    hands = caregiver[:, [J["LeftHand"], J["RightHand"]]]
    distance = np.linalg.norm(hands[:, :, None] - body[:, None], axis=-1).min(axis=-1).max(axis=-1)
    touching = distance < threshold
    return int(np.argmax(touching)) if touching.any() else -1


def test_the_receiver_moves_only_after_the_caregivers_contact_plus_a_delay(tiny):
    _, takes, motions = tiny
    checked = 0
    for take in takes:
        if take.task not in (1, 2):
            continue
        cg, cr = (positions(m) for m in motions[take.take + take.pair])
        contact = contact_frame(cg, cr)
        # Sit-to-stand: the pelvis rises; lay-to-sit: the chest rises.
        height = cr[:, J["Hips"] if take.task == 1 else J["Spine1"], 1]
        rises = height > height[0] + (0.03 if take.task == 1 else 0.1)
        assert contact > 0 and rises.any(), take.take
        assert np.argmax(rises) >= contact + int(0.3 * FPS), take.take
        checked += 1
    assert checked == 5


def test_same_seed_same_files_other_seed_other_files(tiny, tmp_path):
    root, takes, _ = tiny
    spec = preset_specs("tiny")[0]
    again = write_take(tmp_path, spec, {}, seed=0)
    assert again == takes[0]
    assert (tmp_path / again.cg_file).read_bytes() == (root / takes[0].cg_file).read_bytes()
    (tmp_path / "other").mkdir()
    other = write_take(tmp_path / "other", spec, {}, seed=1)
    assert (tmp_path / "other" / other.cg_file).read_bytes() != (root / takes[0].cg_file).read_bytes()


def test_cli_rejects_a_bad_preset_and_an_unusable_folder(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert main(["synth", "--out", str(blocker / "sub"), "--preset", "tiny", "--quiet"]) == 2
    assert "cannot create the output folder" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["synth", "--out", str(tmp_path), "--preset", "huge"])
    assert exit_info.value.code == 2


def test_reaction_follows_the_drive_only_after_the_delay():
    from kinpred.data.synth.profiles import delayed_follow

    fps, delay, tau = 10.0, 0.5, 0.2
    drive = (np.arange(40) >= 10).astype(float)  # the caregiver pulls from frame 10
    follow = delayed_follow(drive, fps, delay, tau)
    keep = np.exp(-1.0 / (tau * fps))  # first-order lag: each frame keeps this share of the gap
    frames = np.arange(40)
    expected = np.where(frames >= 15, 1.0 - keep ** (frames - 14), 0.0)
    np.testing.assert_allclose(follow, expected, atol=1e-12)


def test_the_receiver_follows_the_pull_at_coupling_1_and_its_own_clock_at_0():
    """Contact at 2.0 s; the caregiver pulls 0.3 s or 1.0 s later, the receiver's own preparation is 0.6 s, its
    reaction delay 0.5 s (5 frames at 10 fps): by hand, the ramp is > 0 from the first frame after its start."""
    import dataclasses

    from kinpred.data.synth.tasks import Timeline, couple_signals

    timeline = Timeline(reach_start=1.0, reach_duration=1.0, prepare=0.3, pull_duration=2.0, delay=0.5,
                        follow_time_constant=0.2, release=np.inf, end=10.0, receiver_prepare=0.6)
    later = dataclasses.replace(timeline, prepare=1.0)

    def first_moving_frame(tl, coupling):
        return int(np.argmax(couple_signals(tl, 10.0, coupling).progress > 0))

    # coupling 1: the pull at 2.3 s (> 0 from frame 24) or 3.0 s (frame 31), 5 frames later
    assert (first_moving_frame(timeline, 1.0), first_moving_frame(later, 1.0)) == (29, 36)
    # coupling 0: its own start at 2.6 s (frame 27) whenever the caregiver pulls
    assert (first_moving_frame(timeline, 0.0), first_moving_frame(later, 0.0)) == (32, 32)
    np.testing.assert_array_equal(couple_signals(timeline, 10.0, 0.0).progress,
                                  couple_signals(later, 10.0, 0.0).progress)


def test_two_bone_ik_keeps_bone_lengths_reaches_and_bends_towards_the_pole():
    from kinpred.data.synth.poses import two_bone_ik

    rng = np.random.default_rng(0)
    root = rng.normal(size=(200, 3))
    target = root + rng.normal(size=(200, 3)) * 0.4
    pole = rng.normal(size=(200, 3))
    middle, end = two_bone_ik(root, target, 0.4, 0.35, pole)
    np.testing.assert_allclose(np.linalg.norm(middle - root, axis=-1), 0.4, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(end - middle, axis=-1), 0.35, atol=1e-9)
    distance = np.linalg.norm(target - root, axis=-1)
    reachable = (distance < 0.74) & (distance > 0.15)  # bent at most 160 degrees, the chain spans >= 0.14
    np.testing.assert_allclose(end[reachable], target[reachable], atol=1e-9)
    # The middle joint lies on the pole's side of the root-target line.
    along = (target - root) / np.linalg.norm(target - root, axis=-1, keepdims=True)
    offset = (middle - root) - np.sum((middle - root) * along, axis=-1, keepdims=True) * along
    assert (np.sum(offset * pole, axis=-1) > 0).all()


def test_coupling_is_recorded_keeps_durations_and_rejects_negative_values(tmp_path, capsys):
    from kinpred.data.synth.dataset import read_settings

    spec = preset_specs("tiny")[0]
    loose = write_take(tmp_path, spec, {}, seed=0, coupling=0.0)
    (tmp_path / "strong").mkdir()
    strong = write_take(tmp_path / "strong", spec, {}, seed=0, coupling=2.0)
    assert loose.frames == strong.frames  # a take's duration does not depend on the coupling
    assert (tmp_path / loose.cr_file).read_bytes() != (tmp_path / "strong" / strong.cr_file).read_bytes()
    out = tmp_path / "bad"
    assert main(["synth", "--out", str(out), "--preset", "tiny", "--coupling", "-1", "--quiet"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "coupling" in error[0]
    assert read_settings(tmp_path) is None


@pytest.mark.parametrize("coupling", [0.0, 2.0])
def test_contact_holds_and_the_receiver_stands_up_at_no_and_at_strong_coupling(tmp_path, coupling):
    spec = preset_specs("tiny")[0]  # AA-RM ChairSideAssist
    take = write_take(tmp_path, spec, {}, seed=0, coupling=coupling)
    cg, cr = (positions(read_bvh(tmp_path / name)) for name in (take.cg_file, take.cr_file))
    contact = contact_frame(cg, cr)
    assert contact > 0
    parents = list(HHI_PARENTS[1:])
    body = np.concatenate([cr, 0.5 * (cr[:, 1:] + cr[:, parents])], axis=1)
    hands = cg[:, [J["LeftHand"], J["RightHand"]]]
    distance = np.linalg.norm(hands[:, :, None] - body[:, None], axis=-1).min(axis=-1)
    # Held through the rise: within 0.21 m of the nearest joint or link midpoint at coupling 0, 1 and 2 (at 0 the
    # caregiver's trunk follows its own plan, its hands the receiver; measured on this take with the receiver's
    # response to the caregiver, generator version 3; 0.23 m at coupling 2 before, when the receiver's trunk
    # took on the caregiver's drawn lean).
    assert (distance[contact:contact + int(3 * FPS)] < 0.25).all()
    leg = np.linalg.norm(cr[0, J["LeftUpLeg"]] - cr[0, J["LeftLeg"]]) + np.linalg.norm(
        cr[0, J["LeftLeg"]] - cr[0, J["LeftFoot"]])
    assert cr[-1, J["Hips"], 1] > 0.85 * leg  # standing: the pelvis near leg length above the floor
    assert positions(read_bvh(tmp_path / take.cg_file))[..., 1].min() > 0.0


def test_lean_angles_invert_lean_vector_by_hand():
    from kinpred.data.synth.tasks import lean_angles, lean_vector

    trunk = 0.5
    # Facing +X (yaw 90 degrees): a 0.1 m push along +X is a forward lean, 0.1 rad on each of Spine, Spine1.
    angles = lean_angles(np.array([[0.1, 0.0, 0.0]]), np.array([np.pi / 2]), trunk)
    np.testing.assert_allclose(angles[0, :2, 1], [0.1, 0.1], atol=1e-12)
    np.testing.assert_allclose(angles[0, :2, 0], [0.0, 0.0], atol=1e-12)
    # Facing +Z: +X is the agent's left; leaning left is a negative Z bend (a positive one tilts to the right).
    angles = lean_angles(np.array([[0.1, 0.0, 0.0]]), np.array([0.0]), trunk)
    np.testing.assert_allclose(angles[0, :2, 0], [-0.1, -0.1], atol=1e-12)
    back = lean_vector(angles, np.array([0.0]), trunk)
    np.testing.assert_allclose(back, [[0.1, 0.0, 0.0]], atol=1e-12)


def test_at_progress_reads_the_signal_where_the_actual_progress_reaches_the_wanted_one():
    from kinpred.data.synth.profiles import ramp
    from kinpred.data.synth.tasks import at_progress

    fps = 24.0
    times = np.arange(int(12 * fps)) / fps
    actual, planned = ramp(times, 4.0, 4.0), ramp(times, 3.5, 4.0)  # the plan leads by 0.5 s
    # Read back the actual progress itself: where the two differ it must give the wanted progress (the frame
    # where the actual progress reaches it), away from the smoothed joins at the movement's ends.
    seen = at_progress(actual, actual, planned, fps)
    middle = (times > 5.0) & (times < 7.0)
    np.testing.assert_allclose(seen[middle], planned[middle], atol=2e-3)
    # Outside the movement every frame reads itself; a point signal (F, 3) is re-timed alike per coordinate.
    np.testing.assert_array_equal(seen[times < 2.0], actual[times < 2.0])
    points = np.stack([actual, 2.0 * actual, np.zeros_like(actual)], axis=-1)
    np.testing.assert_allclose(at_progress(points, actual, planned, fps)[:, 1], 2.0 * seen, atol=1e-12)


@pytest.mark.parametrize("index", [0, 1])  # ChairSideAssist, BedFullAssist
def test_at_coupling_0_the_caregivers_trunk_ignores_the_receivers_reaction_delay(tmp_path, monkeypatch, index):
    """The same take with the receiver reacting 0.4 s or 1.0 s after the pull: at coupling 0 the caregiver's
    trunk follows its own plan (its hands still hold the receiver), at coupling 1 it follows the receiver."""
    import dataclasses

    from kinpred.data.synth import tasks

    spec = preset_specs("tiny")[index]
    sampled = tasks.sample_timeline
    trunk_shift = {}
    for coupling in (0.0, 1.0):
        trunks = []
        for delay in (0.4, 1.0):
            monkeypatch.setattr(tasks, "sample_timeline", lambda *args, delay=delay, **kwargs: dataclasses.replace(
                sampled(*args, **kwargs), delay=delay))
            folder = tmp_path / f"{coupling}-{delay}"
            folder.mkdir()
            take = write_take(folder, spec, {}, seed=0, coupling=coupling)
            trunks.append(positions(read_bvh(folder / take.cg_file))[:, J["Spine1"]])
        trunk_shift[coupling] = np.linalg.norm(trunks[0] - trunks[1], axis=-1).max()
    # Measured on these takes: at most 2.8 cm at coupling 0 (what is left of the receiver's sway and response in
    # its lean target; 18-22 cm before the caregiver had its own plan), 20-22 cm at coupling 1.
    assert trunk_shift[0.0] < 0.04
    assert trunk_shift[1.0] > 0.10


def test_the_receivers_response_is_the_caregivers_trunk_motion_a_lag_later_by_hand():
    """A caregiver whose neck moves at a constant speed v after t0 (and up and down, which does not count):
    its motion high-passed over the trailing W = 12 frames is v (W - 1) / 2 per frame once W frames have passed
    (x(t) minus the mean of x(t - 11 .. t)), the receiver takes it on lag frames later, 3 x at coupling 1,
    4 x at coupling 2 (3 x 2C / (1 + C)), not at all lying; at coupling 0 it takes on the motion of half the
    frames away instead (rolled: frame t reads frame t + 60 before frame 60, t - 60 after)."""
    from types import SimpleNamespace

    from kinpred.data.synth.tasks import RESPONSE_GAIN, receiver_response

    fps, frames, t0, speed = 24.0, 120, 30, 0.01  # 1 cm per frame
    positions = np.zeros((frames, 21, 3))
    positions[:, J["Neck"], 1] = 0.5 + 0.1 * np.sin(np.arange(frames))  # vertical: ignored
    positions[:, J["Neck"], 0] = 0.2 + speed * np.clip(np.arange(frames) - t0, 0, None)  # 0.2: posture, ignored
    body, upright = SimpleNamespace(positions=positions), np.ones(frames)
    response = receiver_response(body, upright, fps, 0.25, 1.0)  # lag: 6 frames
    assert RESPONSE_GAIN == 3.0
    np.testing.assert_allclose(response[:t0 + 6 + 1], 0.0, atol=1e-12)  # nothing before the motion arrives
    np.testing.assert_allclose(response[-20:, 0], 3.0 * speed * 11 / 2, rtol=1e-6)  # settled (0.15 s lag: 3.6 frames)
    np.testing.assert_allclose(response[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(receiver_response(body, upright, fps, 0.25, 2.0), 4.0 / 3.0 * response, rtol=1e-12)
    alone = receiver_response(body, upright, fps, 0.25, 0.0)
    np.testing.assert_allclose(alone[:60 + 6, 0], 3.0 * speed * 11 / 2, rtol=1e-9)  # frames 60-119: settled
    np.testing.assert_allclose(alone[90:t0 + 60 + 6 + 1, 0], 0.0, atol=1e-3)  # frames 0-30 (the 0.15 s lag decays)
    lying = np.where(np.arange(frames) < 90, 1.0, 0.0)
    np.testing.assert_allclose(receiver_response(body, lying, fps, 0.25, 1.0)[90:], 0.0)


def test_both_bodies_are_built_again_with_the_same_draws_for_the_response():
    from types import SimpleNamespace

    from kinpred.data.synth.tasks import receiver_response, with_response

    frames = 60
    calls = []

    def build(response):
        draws = rng.standard_normal(3)
        calls.append((response, draws))
        positions = np.zeros((frames, 21, 3))
        positions[:, J["Neck"], 0] = np.cumsum(rng.standard_normal(frames)) * 0.01
        return SimpleNamespace(name="receiver"), SimpleNamespace(positions=positions)

    rng = np.random.default_rng(5)
    _, cg_body, response = with_response(build, rng, np.ones(frames), 24.0, 0.25, 1.0)
    assert len(calls) == 2 and calls[0][0].shape == (frames, 3) and not calls[0][0].any()  # first: no response
    np.testing.assert_array_equal(calls[0][1], calls[1][1])  # the same draws in both builds
    np.testing.assert_allclose(calls[1][0], receiver_response(cg_body, np.ones(frames), 24.0, 0.25, 1.0))
    np.testing.assert_allclose(response, calls[1][0])
    calls.clear()
    rng = np.random.default_rng(5)
    _, cg_body, response = with_response(build, rng, np.ones(frames), 24.0, 0.25, 0.0)
    assert len(calls) == 2  # coupling 0: the response to the caregiver's motion of half a take away
    np.testing.assert_allclose(response, receiver_response(cg_body, np.ones(frames), 24.0, 0.25, 0.0))


def test_at_coupling_1_the_receivers_trunk_follows_the_caregivers_a_reaction_later(tmp_path):
    """Read back from the files: the receiver's neck-over-pelvis velocity (horizontal) against the caregiver's
    some lag earlier. Measured on the tiny preset's chair and bed takes: at coupling 1 the best correlation over
    lags of 0 to 0.8 s is 0.46-0.60, at lags 0.05-0.35 s; at coupling 0 0.02-0.29."""
    best = {}
    for coupling in (0.0, 1.0):
        for index in range(5):
            spec = preset_specs("tiny")[index]
            folder = tmp_path / f"{coupling}-{index}"
            folder.mkdir()
            take = write_take(folder, spec, {}, seed=0, coupling=coupling)
            cg, cr = (positions(read_bvh(folder / name)) for name in (take.cg_file, take.cr_file))
            cg_motion, cr_motion = (np.diff((p[:, J["Neck"]] - p[:, J["Hips"]])[:, [0, 2]], axis=0) for p in (cg, cr))
            best[coupling, index] = max(np.corrcoef(cg_motion[:len(cg_motion) - lag].ravel(),
                                                    cr_motion[lag:].ravel())[0, 1] for lag in range(0, int(0.8 * FPS), 6))
    for index in range(5):
        assert best[1.0, index] > 0.4
        assert best[1.0, index] > best[0.0, index] + 0.15
