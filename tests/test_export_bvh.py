"""``kinpred export FILE.bvh`` / ``kinpred urdf``: the exported URDF + motion CSV replayed in pinocchio
reproduce the recording's joint positions; the CSV is parsed here with numpy, independently."""

import numpy as np
import pytest
import pytorch_kinematics as pk
import torch
import yourdfpy
from scipy.spatial.transform import Rotation

from kinpred.cli import main
from kinpred.errors import KinpredError
from kinpred.export import replay_motion_csv
from kinpred.skeleton import ForwardKinematics
from kinpred.skeleton.bvh import read_bvh
from kinpred.skeleton.motion_csv import read_motion_csv, write_motion_csv
from test_fk_crosscheck import FIXTURE, pinocchio_positions

STEM = FIXTURE.stem


def raw_bvh_rows(path):
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 1
    return np.array([[float(v) for v in line.split()] for line in lines[start:] if line.strip()])


def test_export_bvh_writes_urdf_and_csv_that_pinocchio_replays(tmp_path, capsys):
    assert main(["export", str(FIXTURE), "--out", str(tmp_path), "--unit", "cm"]) == 0
    urdf_path, csv_path = tmp_path / f"{STEM}.urdf", tmp_path / f"{STEM}.motion.csv"
    assert yourdfpy.URDF.load(str(urdf_path), load_meshes=False).validate()
    pk.build_chain_from_urdf(urdf_path.read_bytes())

    header = csv_path.read_text().splitlines()[0].split(",")
    table = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    motion = read_bvh(FIXTURE, unit="cm")
    assert header[:8] == ["time", "root_x", "root_y", "root_z", "root_qx", "root_qy", "root_qz", "root_qw"]
    assert header[8:11] == ["Chest_z", "Chest_x", "Chest_y"] and len(header) == 8 + 3 * 18
    assert table.shape == (455, len(header))
    np.testing.assert_allclose(table[:, 0], np.arange(455) / motion.fps, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(table[:, 4:8], axis=1), 1.0, atol=1e-12)

    # Independent of read_bvh: the raw file's rotation channels (degrees, ZXY) and root position (cm).
    raw = raw_bvh_rows(FIXTURE)
    np.testing.assert_allclose(table[:, 1:4], raw[:, :3] * 0.01 + motion.skeleton.offsets[0], atol=1e-9)
    raw_rot = Rotation.from_euler("ZXY", raw[:, 3:].reshape(-1, 3), degrees=True).as_matrix()
    csv_rot = Rotation.from_euler("ZXY", table[:, 8:].reshape(-1, 3)).as_matrix()
    np.testing.assert_allclose(csv_rot, raw_rot.reshape(455, 19, 3, 3)[:, 1:].reshape(-1, 3, 3), atol=1e-9)
    np.testing.assert_allclose(Rotation.from_quat(table[:, 4:8]).as_matrix(),
                               raw_rot.reshape(455, 19, 3, 3)[:, 0], atol=1e-9)

    # pinocchio on the exported files reproduces our FK of the recording, frame by frame.
    ours = ForwardKinematics(motion.skeleton.parents).positions(
        torch.from_numpy(motion.local_rotations), torch.from_numpy(motion.skeleton.offsets),
        torch.from_numpy(motion.root_translation)).numpy()
    frames = np.arange(0, 455, 15)
    replayed = pinocchio_positions(urdf_path.read_text(), motion.skeleton.names, table[frames, 1:4],
                                   table[frames, 4:8], table[frames, 8:], header[8:])
    np.testing.assert_allclose(replayed, ours[frames], atol=1e-6, rtol=0)
    np.testing.assert_allclose(replay_motion_csv(urdf_path, csv_path), ours, atol=1e-6, rtol=0)


def test_urdf_command_writes_the_subject_urdf(tmp_path):
    out = tmp_path / "sub" / "walker.urdf"
    assert main(["urdf", str(FIXTURE), "--out", str(out), "--unit", "cm"]) == 0
    urdf = yourdfpy.URDF.load(str(out), load_meshes=False)
    assert urdf.validate() and urdf.robot.name == STEM and len(urdf.actuated_joint_names) == 54
    np.testing.assert_allclose(urdf.joint_map["LeftShoulder_z"].origin[:3, 3], [0.160110, -0.030750, 0.020528])


def test_motion_csv_round_trip_with_extra_column(tmp_path):
    rng = np.random.default_rng(0)
    rotations = Rotation.random(5, random_state=1).as_matrix()
    angles, names = rng.uniform(-3, 3, size=(5, 6)), ["A_z", "A_x", "A_y", "B_x", "B_y", "B_z"]
    path = write_motion_csv(tmp_path / "m.motion.csv", np.arange(5) / 24, rng.normal(size=(5, 3)), rotations,
                            angles, names, extra_columns={"predicted": np.array([0, 0, 1, 1, 1])})
    assert path.read_text().splitlines()[3].endswith(",1")
    table = read_motion_csv(path)
    assert table.joint_names == names and list(table.extra_columns) == ["predicted"]
    np.testing.assert_array_equal(table.angles, angles)
    np.testing.assert_allclose(table.root_rotations, rotations, atol=1e-12)
    np.testing.assert_array_equal(table.extra_columns["predicted"], [0, 0, 1, 1, 1])


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.motion.csv"
    bad.write_text("time,root_x,root_y,root_z,root_qx,root_qy,root_qz,root_qw,A_z\n0,0,0,0,0,0,0,1,nan\n")
    with pytest.raises(KinpredError, match="NaN") as error:
        read_motion_csv(bad)
    assert str(error.value).startswith(f"{bad}:2:")
    assert main(["export", str(tmp_path / "missing.bvh"), "--out", str(tmp_path)]) == 2
    assert main(["urdf", str(FIXTURE), "--out", str(tmp_path / "x.urdf"), "--unit", "furlong"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "missing.bvh" in err[0] and "furlong" in err[1]
