"""``kinpred export --run / --prediction`` end to end on a tiny written take, checked against scipy reference
positions: the Zero-Vel baseline (a position model, so the export goes through IK) and a tiny trained rot6d
run (an angle model)."""

import json

import numpy as np
import pytest

from data_builders import reference_positions, write_take
from kinpred.cli import main
from kinpred.export import replay_motion_csv

TAKE = "ChairSideAssist_Take 1 [2023-07-26]"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    written = write_take(root, "AA-RM", "AA", "RM", "ChairSideAssist", 1, np.random.default_rng(0), frames=300)
    return root, written


def test_export_run_writes_four_files_per_agent_and_replays_the_observed_frames(dataset, tmp_path, capsys):
    root, written = dataset
    out = tmp_path / "export"
    # The builders' random-walk poses leave the anatomical ranges: with wide limits the IK can find them again.
    assert main(["export", "--run", "zero_vel", "--data", str(root), "--take", f"AA-RM/{TAKE}", "--at", "1.5",
                 "--out", str(out), "--limits", "wide"]) == 0
    stem = "AA-RM_ChairSideAssist_Take_1_2023-07-26"
    for role, subject, person in (("cg", "AA", written[0]), ("cr", "RM", written[1])):
        files = {suffix: out / f"{stem}_{role}_{subject}{suffix}"
                 for suffix in (".urdf", ".motion.csv", ".bvh", ".json")}
        assert all(path.is_file() for path in files.values())
        sidecar = json.loads(files[".json"].read_text())
        assert sidecar["fitted"] is True and sidecar["representation"] == "position" and sidecar["model"] == "zero_vel"
        assert sidecar["role"] == role and sidecar["subject"] == subject and sidecar["fps"] == 24.0
        assert sidecar["observed_frames"] == 24 and sidecar["predicted_frames"] == 24
        assert sidecar["start_time_s"] == pytest.approx(0.5) and sidecar["validation"]["replay_consistent"]
        replayed = replay_motion_csv(files[".urdf"], files[".motion.csv"])
        # Observed frames: 120 -> 24 fps is every 5th source frame; frames 0.5 s .. 1.5 s of the take.
        reference = reference_positions(person)[60:180:5]
        np.testing.assert_allclose(replayed[:24], reference, atol=1e-5, rtol=0)
        # Zero-Vel holds the last observed pose, which the IK must find again from its warm start.
        np.testing.assert_allclose(replayed[24:], np.broadcast_to(reference[-1], (24, 21, 3)), atol=1e-5, rtol=0)
        assert sidecar["ik"]["residual_mm"]["max"] < 1e-2
        assert sidecar["validation"]["fit_within_tolerance"] is True and sidecar["joint_limits"]["kind"] == "wide"
    assert "IK residual" in capsys.readouterr().out


def test_export_run_ik_keeps_the_anatomical_limits_and_warns_one_line_each(dataset, tmp_path, capsys):
    """Default limits: the fitted frames stay within the AAOS ranges (the observed ones, data, may not), and
    every finding is one warning line on stderr, also listed in the sidecar."""
    from kinpred.skeleton.limits import limit_excess
    from kinpred.skeleton.motion_csv import read_motion_csv

    root, _ = dataset
    out = tmp_path / "export"
    assert main(["export", "--run", "const_vel", "--data", str(root), "--take", f"AA-RM/{TAKE}", "--at", "1.5",
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    warnings = []
    for path in sorted(out.glob("*_cg_AA.json")) + sorted(out.glob("*_cr_RM.json")):
        sidecar = json.loads(path.read_text())
        limits = sidecar["joint_limits"]
        assert limits["kind"] == "anatomical" and max(map(abs, limits["lower_rad"] + limits["upper_rad"])) < 3.0
        table = read_motion_csv(path.with_suffix(".motion.csv"))
        fitted = table.angles[table.extra_columns["predicted"] == 1]
        assert limit_excess(fitted, np.array(limits["lower_rad"]), np.array(limits["upper_rad"])).max() < 1e-9
        assert isinstance(sidecar["validation"]["fit_within_tolerance"], bool)
        warnings += [f"kinpred export: warning: {sidecar['role'].upper()}: {line}" for line in sidecar["warnings"]]
    assert warnings and err == warnings


@pytest.mark.parametrize("argv, message", [
    (["--run", "const_vel", "--take", TAKE], "--run needs --data"),
    (["--run", "const_vel", "--data", "{root}", "--take", "No such take"], "no take"),
    (["--run", "const_vel", "--data", "{root}", "--take", TAKE, "--at", "0.2"], "must be between"),
    (["--take", TAKE], "only go with --run"),
])
def test_export_run_bad_arguments_exit_2_with_one_line(dataset, tmp_path, capsys, argv, message):
    argv = [arg.replace("{root}", str(dataset[0])) for arg in argv]
    assert main(["export", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.fixture(scope="module")
def angle_run(tmp_path_factory):
    """A tiny rot6d IDD trained for one epoch on F's test windows (6 observed + 6 future frames)."""
    import dataclasses

    from kinpred.training import RepresentationConfig
    from kinpred.training.trainer import train_on_windows
    from test_training import smooth_windows, tiny_config

    windows = smooth_windows(takes=1, frames=16)  # three windows: training cost is not what is tested
    config = dataclasses.replace(tiny_config(epochs=1), representation=RepresentationConfig(name="rot6d"))
    return train_on_windows(config, windows, windows, tmp_path_factory.mktemp("run"), device="cpu", progress=False)


def test_export_run_of_an_angle_model_exports_its_rotations(dataset, angle_run, tmp_path):
    """An angle model through the CLI: no IK, pinocchio reproduces its prediction."""
    run_dir = angle_run
    out = tmp_path / "export"
    assert main(["export", "--run", str(run_dir), "--data", str(dataset[0]), "--take", TAKE, "--out", str(out)]) == 0
    sidecars = [json.loads(path.read_text()) for path in sorted(out.glob("*.json")) if ".trajectory" not in path.name]
    assert [s["role"] for s in sidecars] == ["cg", "cr"]
    for sidecar in sidecars:
        assert sidecar["fitted"] is False and sidecar["representation"] == "rot6d" and sidecar["model"] == "tiny"
        assert sidecar["observed_frames"] == 6 and sidecar["predicted_frames"] == 6
        assert sidecar["validation"]["replay_consistent"] and sidecar["validation"]["max_error_m"] <= 1e-5


def test_export_of_kinpred_predict_output(dataset, angle_run, tmp_path):
    """kinpred predict's cg.json / cr.json, exported with the observed second read again from the BVH files."""
    root, written = dataset
    predicted = tmp_path / "predicted"
    assert main(["predict", "--run", str(angle_run), "--cg", str(written[0].path), "--cr", str(written[1].path),
                 "--at", "2.0", "--out", str(predicted)]) == 0
    out = tmp_path / "export"
    assert main(["export", "--prediction", str(predicted), "--out", str(out)]) == 0
    for role, subject, person in (("cg", "AA", written[0]), ("cr", "RM", written[1])):
        stem = out / f"AA-RM_ChairSideAssist_Take_1_2023-07-26_{role}_{subject}"
        sidecar = json.loads(stem.with_suffix(".json").read_text())
        assert sidecar["fitted"] is False and sidecar["validation"]["replay_consistent"]
        assert sidecar["observed_frames"] == 24 and sidecar["predicted_frames"] == 6
        assert sidecar["start_time_s"] == pytest.approx(1.0)
        replayed = replay_motion_csv(stem.with_suffix(".urdf"), stem.with_suffix(".motion.csv"))
        np.testing.assert_allclose(replayed[:24], reference_positions(person)[120:240:5], atol=1e-5, rtol=0)
        document = json.loads((predicted / f"{role}.json").read_text())
        np.testing.assert_allclose(replayed[24:], document["positions"], atol=1e-5, rtol=0)


def test_export_of_kinpred_predict_output_written_before_it_named_its_roles(dataset, angle_run, tmp_path):
    """Older predict outputs name no roles: they are an HHI-Assist run's cg.json / cr.json."""
    root, written = dataset
    predicted = tmp_path / "predicted"
    assert main(["predict", "--run", str(angle_run), "--cg", str(written[0].path), "--cr", str(written[1].path),
                 "--at", "2.0", "--out", str(predicted)]) == 0
    for role in ("cg", "cr"):
        document = json.loads((predicted / f"{role}.json").read_text())
        assert document["roles"] == ["CG", "CR"]
        del document["roles"], document["dataset"]
        (predicted / f"{role}.json").write_text(json.dumps(document))
    assert main(["export", "--prediction", str(predicted), "--out", str(tmp_path / "export")]) == 0
    assert sorted(path.name for path in (tmp_path / "export").glob("*.urdf")) == [
        "AA-RM_ChairSideAssist_Take_1_2023-07-26_cg_AA.urdf", "AA-RM_ChairSideAssist_Take_1_2023-07-26_cr_RM.urdf"]
