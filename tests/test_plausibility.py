"""Plausibility metrics against hand-computed cases, and their place in an evaluation row."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from byo_data import cmu_folder
from kinpred.cli import main
from kinpred.data import index_dataset, load_windows, write_manifest
from kinpred.evaluation.evaluate import evaluate
from kinpred.evaluation.plausibility import (contact_joints, floor_penetration_mm, foot_joints, foot_skating,
                                             limit_violations, peak_velocity_acceleration)
from kinpred.skeleton.hhi import HHI_JOINT_NAMES
from kinpred.skeleton.limits import JointLimits
from kinpred.skeleton.urdf import rotations_to_urdf_angles
from kinpred.training import baseline_run
from data_builders import write_take


def _limits(lower_deg, upper_deg):
    lower, upper = np.deg2rad(lower_deg), np.deg2rad(upper_deg)
    return JointLimits(lower, upper, np.full(len(lower), 10.0), "anatomical")


def test_limit_violations_count_frame_dofs_and_the_largest_excess():
    # One ZXY joint: z in [-10, 10], x in [0, 135] (a knee), y in [-10, 10].
    limits = _limits([-10, 0, -10], [10, 135, 10])
    angles = np.deg2rad([[0, 140, 0],      # 5 degrees past full flexion
                         [15, 20, -12],    # z 5 over, y 2 under
                         [0, 30, 0]])      # inside
    outside, excess = limit_violations(angles, limits)
    assert outside.sum() == 3 and outside.mean() == pytest.approx(3 / 9)
    np.testing.assert_allclose(excess, [[0, 5, 0], [5, 0, 2], [0, 0, 0]], atol=1e-9)


def test_limit_violations_look_at_the_rotation_not_the_euler_branch():
    """(180, 45, 180) degrees is the 135-degree knee bend on the other Euler branch: no violation."""
    limits = _limits([-10, 0, -10], [10, 135, 10])
    outside, _ = limit_violations(np.deg2rad([[180.0, 45.0, 180.0]]), limits)
    assert not outside.any()


def _rotations_about_z(angles_rad):
    """(T,) angles -> (1, T, 2, 3, 3): joint 0 fixed, joint 1 turning about its z axis."""
    turn = Rotation.from_euler("z", np.asarray(angles_rad)[:, None]).as_matrix()
    stacked = np.stack([np.tile(np.eye(3), (len(angles_rad), 1, 1)), turn], axis=1)
    return torch.from_numpy(stacked[None])


def test_peak_velocity_and_acceleration_of_a_known_rotation():
    fps = 24.0
    t = np.arange(10) / fps
    # Constant 2 rad/s: speed 2, no acceleration.
    speed, acceleration = peak_velocity_acceleration(_rotations_about_z(2.0 * t), fps)
    assert speed.item() == pytest.approx(2.0) and acceleration.item() == pytest.approx(0.0, abs=1e-9)
    # theta = 0.5 * 3 * t^2: frame-to-frame speeds 3 (k + 1/2) / fps, their differences times fps exactly 3.
    speed, acceleration = peak_velocity_acceleration(_rotations_about_z(1.5 * t ** 2), fps)
    assert speed.item() == pytest.approx(3 * 8.5 / fps) and acceleration.item() == pytest.approx(3.0)


def test_foot_skating_counts_only_frames_on_the_floor():
    fps = 10.0
    # A toe sliding along x at 0.2 m/s: 2 cm high for frames 0-4, lifted to 10 cm for frames 5-9.
    positions = torch.zeros(1, 10, 1, 3, dtype=torch.float64)
    positions[0, :, 0, 0] = torch.arange(10) * 0.02
    positions[0, :, 0, 1] = torch.tensor([0.02] * 5 + [0.10] * 5)
    total, pairs = foot_skating(positions, [0], fps)
    assert pairs.item() == 4 and (total / pairs).item() == pytest.approx(200.0)
    positions[0, :, 0, 0] = 0.0  # planted: no skating
    total, pairs = foot_skating(positions, [0], fps)
    assert pairs.item() == 4 and total.item() == 0.0


def test_floor_penetration_is_the_lowest_foot_point_below_the_floor():
    positions = torch.zeros(2, 3, 2, 3, dtype=torch.float64)
    positions[..., 1] = 0.05
    positions[0, 1, 1, 1] = -0.03
    np.testing.assert_allclose(floor_penetration_mm(positions, [0, 1]).numpy(), [30.0, 0.0])


def test_contact_and_foot_joints_of_the_hhi_skeleton():
    assert [HHI_JOINT_NAMES[j] for j in contact_joints(HHI_JOINT_NAMES)] == ["LeftToeBase", "RightToeBase"]
    assert [HHI_JOINT_NAMES[j] for j in foot_joints(HHI_JOINT_NAMES)] == ["LeftFoot", "LeftToeBase", "RightFoot",
                                                                          "RightToeBase"]
    assert contact_joints(("root", "l_foot", "r_foot")) == [1, 2]


@pytest.fixture(scope="module")
def windows(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    rng = np.random.default_rng(7)
    write_take(root, "GR-JW", "GR", "JW", "ChairSideAssist", 1, rng, frames=300)
    write_manifest(root / "manifest.csv", index_dataset(root).takes)
    return load_windows(root, "test", progress=False)


def test_zero_vel_holds_still_and_the_ground_truth_is_the_reference(windows):
    """Zero-Vel repeats the last observed pose: no joint moves, no foot slides, its angles (by the IK) are the
    last observed ones; the ground-truth figures are those of the windows' own future."""
    row = evaluate(baseline_run("zero_vel"), windows, progress=False)
    for agent in ("CG", "CR"):
        model, truth = row["plausibility"][agent]["model"], row["plausibility"][agent]["ground_truth"]
        assert model["fitted"] and model["ik_residual_mm"] < 0.01
        assert model["peak_velocity_rad_s"] < 1e-3 and model["peak_acceleration_rad_s2"] < 0.1
        assert model["foot_skating_mm_s"] in (None, 0.0)
        assert truth["peak_velocity_rad_s"] > 0.1 and truth["windows"] == len(windows)
        assert 0.0 <= truth["limit_violation_share"] <= 1.0
        # Fewer windows than the IK covers: the IK's windows are all of them, the same reference.
        assert row["plausibility"][agent]["ground_truth_ik_windows"] == truth


def bvh_rotation_channels(path) -> tuple[list[str], list[str], np.ndarray]:
    """Joint names, each joint's rotation axes as written (e.g. "ZYX") and the (F, J, 3) rotation channel values
    in degrees, read straight from the file's text."""
    names, axes, columns, table = [], [], [], None
    lines = path.read_text().splitlines()
    for number, line in enumerate(lines):
        tokens = line.split()
        if tokens[:1] in (["ROOT"], ["JOINT"]):
            names.append(tokens[1])
        elif tokens[:1] == ["CHANNELS"]:
            rotations = [i for i, channel in enumerate(tokens[2:]) if channel.endswith("rotation")]
            first = sum(int(t.split()[1]) for t in lines[:number] if t.split()[:1] == ["CHANNELS"])
            columns.append([first + i for i in rotations])
            axes.append("".join(tokens[2 + i][0] for i in rotations))
        elif tokens[:2] == ["Frame", "Time:"]:
            table = np.array([[float(v) for v in row.split()] for row in lines[number + 1:] if row.strip()])
    return names, axes, np.stack([table[:, joint] for joint in columns], axis=1)


def test_angles_of_a_recording_in_other_channel_orders_are_its_own(tmp_path):
    """CMU files (ZYX legs and spine, ZXY arms): the evaluation windows' skeleton keeps each joint's order of
    the file, so the plausibility's Euler angles are scipy's angles of the file's channel values in that order."""
    root = tmp_path / "cmu"
    cmu_folder(root, count=3, frames=240)
    assert main(["index", str(root), "--agents", "1", "--unit", str(0.0254 / 0.45), "--split-by", "take"]) == 0
    windows = load_windows(root, "train", progress=False)
    names, axes, degrees = bvh_rotation_channels(root / windows.takes[0].files[0])
    assert windows.joint_names == tuple(names) and set(axes) == {"ZYX", "ZXY"}
    assert windows.channel_orders == tuple(axes)
    # 120 -> 24 fps keeps every fifth source frame; joint 0 (the root) is not a URDF joint.
    rotations = windows.agents[0].local_rotations[:len(degrees[::5])].double()
    angles = rotations_to_urdf_angles(rotations, windows.skeleton(windows.agents[0].offsets[0]))
    angles = angles.unflatten(-1, (len(names) - 1, 3)).numpy()
    for joint in range(1, len(names)):
        order = axes[joint]
        expected = Rotation.from_euler(order, degrees[::5, joint], degrees=True).as_euler(order)
        wrapped = np.angle(np.exp(1j * (angles[:, joint - 1] - expected)))
        np.testing.assert_allclose(wrapped, 0.0, atol=1e-4, err_msg=names[joint])
