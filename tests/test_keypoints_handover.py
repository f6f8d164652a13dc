"""The real sample: the KTH-RPL handover (OptiTrack Motive 3.0, 120 Hz, giver and taker, 13 upper-body
segments each, Z up, meters), from its segment files to a URDF per person. The references are the raw files
read here with numpy and scipy, and pinocchio's FK of the exported URDF."""

import json

import numpy as np
import pinocchio as pin
import pytest
from fixture_files import KTH_HANDOVER
from scipy.spatial.transform import Rotation

from kinpred.cli import main

SKELETON = KTH_HANDOVER.parents[2] / "configs" / "skeletons" / "kth_handover.toml"
SEGMENTS = ("hip", "ab", "chest", "neck", "head", "LShoulder", "LUArm", "LFArm", "LHand", "RShoulder", "RUArm",
            "RFArm", "RHand")
PARENT = {"ab": "hip", "chest": "ab", "neck": "chest", "head": "neck", "LShoulder": "chest", "LUArm": "LShoulder",
          "LFArm": "LUArm", "LHand": "LFArm", "RShoulder": "chest", "RUArm": "RShoulder", "RFArm": "RUArm",
          "RHand": "RFArm"}
# Bones whose child keeps its place in the parent's frame in the recording (the others: ab-chest, the hands).
RIGID = ("ab", "neck", "head", "LShoulder", "LUArm", "LFArm", "RShoulder", "RUArm", "RFArm")
AGENTS = ("giver", "taker")


def _raw(agent: str) -> dict[str, np.ndarray]:
    """segment -> (801, 7) x, y, z, q0, q1, q2, q3 as in the file."""
    return {s: np.loadtxt(KTH_HANDOVER / f"{agent}_{s}_pose_saved.csv", delimiter=",", skiprows=1) for s in SEGMENTS}


def _spread_in_parent_mm(raw: dict, child: str, quaternion_order: str) -> float:
    """p95 over frames of how far the child's position in its parent's frame is from its median, mm."""
    quats = raw[PARENT[child]][:, 3:]
    if quaternion_order == "wxyz":
        quats = quats[:, [1, 2, 3, 0]]
    local = Rotation.from_quat(quats).inv().apply(raw[child][:, :3] - raw[PARENT[child]][:, :3])
    return float(np.percentile(np.linalg.norm(local - np.median(local, axis=0), axis=-1), 95) * 1000)


@pytest.mark.parametrize("agent", AGENTS)
def test_the_quaternions_are_x_y_z_w(agent):
    raw = _raw(agent)
    for child in RIGID:
        assert _spread_in_parent_mm(raw, child, "xyzw") < 0.05, child
        assert _spread_in_parent_mm(raw, child, "wxyz") > 3.0, child


@pytest.fixture(scope="module")
def handover(tmp_path_factory):
    """The CLI from the segment files to a URDF per person: convert-segments, keypoints fit, export, urdf."""
    out = tmp_path_factory.mktemp("handover")
    assert main(["keypoints", "convert-segments", str(KTH_HANDOVER), "--skeleton", str(SKELETON),
                 "--pattern", "{agent}_{joint}_pose_saved.csv", "--quaternion", "q0,q1,q2,q3",
                 "--out", str(out / "csv")]) == 0
    assert main(["keypoints", "fit", str(out / "csv"), "--skeleton", str(SKELETON), "--out", str(out / "fit")]) == 0
    for agent in AGENTS:
        assert main(["export", str(out / "fit" / f"{agent}.bvh"), "--out", str(out / "export")]) == 0
        assert main(["urdf", str(out / "fit" / f"{agent}.bvh"), "--out", str(out / "urdf" / f"{agent}.urdf")]) == 0
    return out


@pytest.mark.parametrize("agent", AGENTS)
def test_exported_urdf_replays_the_recorded_segments_within_the_reported_residual(handover, agent):
    from kinpred.export import replay_motion_csv

    report = json.loads((handover / "fit" / f"{agent}.fit.json").read_text())
    assert report["frames"] == 801 and report["fps"] == 120 and report["gaps"]["missing_samples"] == 0
    (segment,) = report["segments"]
    residual = segment["residual"]
    assert residual["method"] == "orientations"
    raw = _raw(agent)
    recorded = np.stack([raw[s][:, :3] for s in SEGMENTS], axis=1)
    recorded_y_up = np.stack([recorded[..., 0], recorded[..., 2], -recorded[..., 1]], axis=-1)
    replayed = replay_motion_csv(handover / "export" / f"{agent}.urdf", handover / "export" / f"{agent}.motion.csv")
    errors = np.linalg.norm(replayed - recorded_y_up, axis=-1) * 1000  # joints in SEGMENTS order (depth-first)
    assert errors[:, 0].max() < 1e-6
    assert np.percentile(errors[:, 1:], 95) == pytest.approx(residual["p95_mm"], abs=0.01)
    assert errors[:, 1:].mean() == pytest.approx(residual["mean_mm"], abs=0.01)
    # What the residual is: ab is rigid on the hip (0 mm); the chest moves along ab by up to 12 mm in the
    # recording, and every rigid bone below the chest carries the chest's error unchanged.
    assert np.percentile(errors[:, 1], 95) < 0.05
    chest_length = np.linalg.norm(raw["chest"][:, :3] - raw["ab"][:, :3], axis=-1) * 1000
    assert np.ptp(chest_length) > 9.0
    for below in ("neck", "head", "LShoulder", "LUArm", "LFArm", "RShoulder", "RUArm", "RFArm"):
        np.testing.assert_allclose(errors[:, SEGMENTS.index(below)], errors[:, 2], atol=0.05)
    assert residual["p95_mm"] < 11.0


def test_fitted_pelvis_heading_faces_the_partner(handover):
    """The recording's hip frames are upright in Z up (local z up, x left); turned to Y up they follow
    kinpred's convention (forward +z), so the canonical frame's heading is the person's: here, toward the
    partner."""
    import torch

    from kinpred.representations.frame import heading_yaw
    from kinpred.skeleton.bvh import read_bvh

    motions = {agent: read_bvh(handover / "fit" / f"{agent}.bvh") for agent in AGENTS}
    for agent, partner in zip(AGENTS, AGENTS[::-1]):
        yaw = heading_yaw(torch.from_numpy(motions[agent].local_rotations[:, 0])).numpy()
        toward = motions[partner].root_translation - motions[agent].root_translation
        toward_yaw = np.arctan2(toward[:, 0], toward[:, 2])
        assert np.abs(np.angle(np.exp(1j * (yaw - toward_yaw)))).max() < np.deg2rad(25), agent


def test_urdf_per_person_loads_in_pinocchio(handover):
    for agent in AGENTS:
        model = pin.buildModelFromUrdf(str(handover / "urdf" / f"{agent}.urdf"))
        assert model.nq == 3 * (len(SEGMENTS) - 1)
        assert all(model.existBodyName(segment) for segment in SEGMENTS)


def test_inspect_prints_frames_gaps_and_residuals(handover, capsys):
    assert main(["inspect", str(handover / "csv" / "taker.csv"), "--skeleton", str(SKELETON), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 801 and summary["fps"] == 120 and summary["orientations"]
    assert summary["joints"] == list(SEGMENTS) and summary["gaps"]["segments"] == [[0, 801]]
    report = json.loads((handover / "fit" / "taker.fit.json").read_text())
    assert summary["fits"][0]["p95_mm"] == pytest.approx(report["segments"][0]["residual"]["p95_mm"])


def test_positions_only_fit_by_ik_matches_the_orientation_fit(handover, tmp_path):
    """The markerless path on the real sample: orientations ignored, rotations by IK. It fits the positions at
    least as well (it minimizes their error), and its pelvis heading agrees with the recorded hip's."""
    import torch

    from kinpred.representations.frame import heading_yaw
    from kinpred.skeleton.bvh import read_bvh

    csv = handover / "csv" / "giver.csv"
    assert main(["keypoints", "fit", str(csv), "--skeleton", str(SKELETON), "--positions-only",
                 "--out", str(tmp_path)]) == 0
    ik = json.loads((tmp_path / "giver.fit.json").read_text())["segments"][0]["residual"]
    recorded = json.loads((handover / "fit" / "giver.fit.json").read_text())["segments"][0]["residual"]
    assert ik["method"] == "ik" and ik["p95_mm"] <= recorded["p95_mm"] + 0.01 and ik["max_mm"] < recorded["max_mm"]
    yaws = [heading_yaw(torch.from_numpy(read_bvh(path).local_rotations[:, 0])).numpy()
            for path in (tmp_path / "giver.bvh", handover / "fit" / "giver.bvh")]
    assert np.abs(np.angle(np.exp(1j * (yaws[0] - yaws[1])))).max() < np.deg2rad(15)


def test_fits_above_the_tolerance_are_flagged(handover, capsys):
    csv = handover / "csv" / "giver.csv"
    assert main(["inspect", str(csv), "--skeleton", str(SKELETON), "--tolerance-mm", "5"]) == 0
    assert "(above the 5 mm tolerance)" in capsys.readouterr().out
    assert main(["inspect", str(csv), "--skeleton", str(SKELETON), "--tolerance-mm", "20", "--json"]) == 0
    assert not json.loads(capsys.readouterr().out)["fits"][0]["flagged"]


@pytest.fixture(scope="module")
def handover_dataset(tmp_path_factory):
    """The README's worked example: the recording cut into three takes (frames 0-319, 320-559, 560-800),
    indexed as a two-agent dataset, one subject per role."""
    root = tmp_path_factory.mktemp("handover_dataset")
    assert main(["keypoints", "convert-segments", str(KTH_HANDOVER), "--skeleton", str(SKELETON), "--pattern",
                 "{agent}_{joint}_pose_saved.csv", "--quaternion", "q0,q1,q2,q3", "--out", str(root / "csv")]) == 0
    data = root / "data"
    data.mkdir()
    for agent in AGENTS:
        header, *rows = (root / "csv" / f"{agent}.csv").read_text().splitlines()
        for name, (start, stop) in {"first": (0, 320), "second": (320, 560), "third": (560, 801)}.items():
            (data / f"{name}_{agent}.csv").write_text("\n".join([header, *rows[start:stop]]) + "\n")
    assert main(["index", str(data), "--agents", "2", "--skeleton", str(SKELETON), "--split-by", "take"]) == 0
    rows = (data / "manifest.csv").read_text().splitlines()
    rows = [rows[0] + ",giver_id,taker_id"] + [row + ",giver,taker" for row in rows[1:]]
    (data / "manifest.csv").write_text("\n".join(rows) + "\n")
    text = (data / "dataset.toml").read_text()
    for agent in AGENTS:
        text = text.replace(f'column = "{agent}_file"\n', f'column = "{agent}_file"\nsubject = "{agent}_id"\n')
    (data / "dataset.toml").write_text(text)
    return data


def test_the_handover_as_a_dataset_keeps_the_recording_and_its_link_lengths(handover_dataset):
    from kinpred.data import load_windows

    windows = load_windows(handover_dataset, "train", progress=False)
    assert windows.roles == AGENTS and [take.take for take in windows.takes] == ["first"]
    order = [SEGMENTS.index(name) for name in windows.joint_names]
    for agent, role in zip(windows.agents, AGENTS):
        raw = _raw(role)
        recorded = np.stack([raw[s][:, :3] for s in SEGMENTS], axis=1)[:, order]  # (801, J, 3), Z up
        y_up = np.stack([recorded[..., 0], recorded[..., 2], -recorded[..., 1]], axis=-1)
        # 120 -> 24 fps keeps every 5th frame of the take (frames 0-319).
        np.testing.assert_allclose(agent.recorded.double().numpy(), y_up[0:320:5], atol=1e-6)
        # One subject over the three takes: the median link length over all 801 frames.
        parents = windows.skeleton_parents
        medians = [np.median(np.linalg.norm(recorded[:, j] - recorded[:, parents[j]], axis=-1))
                   for j in range(1, len(parents))]
        np.testing.assert_allclose(np.linalg.norm(agent.offsets[0].double().numpy(), axis=-1)[1:], medians,
                                   atol=1e-6)


def test_the_handover_dataset_trains_evaluates_and_exports_a_urdf_per_person(handover_dataset, tmp_path, capsys):
    import dataclasses

    from kinpred.training.config import load_config, save_config

    config = load_config(SKELETON.parents[1] / "cpu" / "idd_rot6d_fk.toml")
    config = save_config(dataclasses.replace(config, train=dataclasses.replace(config.train, epochs=1)),
                         tmp_path / "config.toml")
    run = tmp_path / "run"
    assert main(["train", "--config", str(config), "--data", str(handover_dataset), "--out", str(run),
                 "--no-progress", "--threads", "1"]) == 0
    assert main(["evaluate", "--run", str(run), "--data", str(handover_dataset),
                 "--out", str(tmp_path / "e.json")]) == 0
    row = json.loads((tmp_path / "e.json").read_text())
    for role in AGENTS:
        assert 0.0 < row["fit_residual_mm"][role]["avg"] < 10.0 and row["link_length_mm"][role]["mean_abs"] < 0.01
    capsys.readouterr()
    assert main(["export", "--run", str(run), "--data", str(handover_dataset), "--take", "third",
                 "--out", str(tmp_path / "x")]) == 0
    for role in AGENTS:  # named <take>_<role>_<subject>, the subject from the manifest's column
        urdf = tmp_path / "x" / f"third_{role}_{role}.urdf"
        assert pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer()).nq == 7 + 3 * 12
