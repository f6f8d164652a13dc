"""`kinpred demo` end to end on the tiny preset with one short epoch: report, export, findings."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from kinpred.cli import main
from kinpred.evaluation.demo import DemoSettings, run_demo
from kinpred.evaluation.experiment import read_results


@pytest.mark.slow
def test_demo_on_tiny_data_writes_report_export_and_measured_findings(tmp_path, one_thread):
    import pinocchio as pin

    from kinpred.skeleton.motion_csv import read_motion_csv

    out = tmp_path / "demo"
    outcome = run_demo(out, DemoSettings(preset="tiny", epochs=1, max_train_windows=32, max_val_windows=2,
                                            max_eval_windows=8, steps=2),
                       progress=False)
    rows = {row["name"]: row for row in read_results(out / "results.json")}
    assert list(rows) == ["Zero-Vel", "Const-Vel", "siMLPe", "IDD positions", "IDD 6D + FK"]
    assert all(row["windows"] == 8 and row["split"] == "test" for row in rows.values())
    # FK of the subject's offsets keeps every link; pelvis-relative positions do not, even when trained well.
    sixd, positions = rows["IDD 6D + FK"]["link_length_mm"], rows["IDD positions"]["link_length_mm"]
    assert max(sixd[a]["mean_abs"] for a in ("CG", "CR")) < 0.01
    assert max(sixd[a]["mean_abs_vs_calibrated"] for a in ("CG", "CR")) < 0.01
    assert min(positions[a]["mean_abs"] for a in ("CG", "CR")) > 0.01
    assert rows["Zero-Vel"]["link_length_mm"]["CG"]["mean_abs"] < 1e-3  # it repeats the last observed pose

    text = outcome.report.read_text()
    assert "this run, synthetic data" in text and "paper, real HHI-Assist" in text
    for target in re.findall(r"\]\(([^)]+)\)", text):  # every link and picture of the report exists
        assert (out / target).is_file(), target
    # Each learned row states its training budget: 32 windows at batch 32 for 1 epoch = 1 update, timed.
    settings = text.split("## Settings of each row")[1].split("\n## ")[0]
    budget = {cells[0]: cells[-2:] for cells in ([c.strip() for c in line.strip("|").split("|")]
                                                for line in settings.splitlines() if line.startswith("| "))}
    assert budget["Zero-Vel"] == ["–", "–"]
    for name in ("siMLPe", "IDD positions", "IDD 6D + FK"):
        assert budget[name][0] == "1" and float(budget[name][1]) >= 0, budget[name]
    assert any(f.statement.startswith("IDD 6D + FK (rot6d global + positions) keeps link lengths") and f.holds
               for f in outcome.findings)
    # The export table: pinocchio's replay of each exported CSV against the model's prediction, in mm.
    gaps = [float(gap) for gap in re.findall(r"\| (?:CG|CR) \|.*\| no \| ([0-9.e+-]+) \| yes \|", text)]
    assert len(gaps) == 2 and max(gaps) < 0.01

    # Each exported agent: URDF + motion CSV + BVH + JSON; the CSV replayed by pinocchio on the URDF ends in the
    # predicted frames of the angle model, and the sidecar says the export was not fitted.
    sidecars = sorted(p for p in (out / "export").glob("*.json") if ".trajectory" not in p.name)
    assert len(sidecars) == 2
    for sidecar_path in sidecars:
        sidecar = json.loads(sidecar_path.read_text())
        assert not sidecar["fitted"] and sidecar["validation"]["replay_consistent"]
        stem = sidecar_path.with_suffix("")
        for suffix in (".urdf", ".motion.csv", ".bvh"):
            assert stem.with_name(stem.name + suffix).is_file()
        table = read_motion_csv(stem.with_name(stem.name + ".motion.csv"))
        model = pin.buildModelFromXML(stem.with_name(stem.name + ".urdf").read_text(), pin.JointModelFreeFlyer())
        assert model.nq == 7 + len(table.joint_names) == 7 + 60
        assert np.array_equal(table.extra_columns["predicted"], np.r_[np.zeros(24), np.ones(24)])


def test_demo_cli_rejects_an_unknown_preset_and_no_epochs_in_one_line(tmp_path, capsys):
    for extra, word in ((["--preset", "huge"], "huge"), (["--epochs", "0"], "epochs must be at least 1")):
        assert main(["demo", "--out", str(tmp_path / "demo"), *extra]) == 2
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1 and word in error[-1]
        assert not (tmp_path / "demo").exists()  # refused before anything is generated


def test_demo_refuses_data_of_other_settings_foreign_data_and_runs_without_data(tmp_path, capsys):
    """The demo's data folder records its preset, seed, coupling and generator version (synth.json); a demo
    whose settings differ, a dataset kinpred synth did not write and runs left without their data are refused
    before anything is generated or trained there, in one line naming the file or folder."""
    from kinpred.data.synth.dataset import GENERATOR_VERSION

    out = tmp_path / "demo"
    data = out / "data"
    data.mkdir(parents=True)
    settings = {"generator": "kinpred synth", "version": GENERATOR_VERSION, "preset": "tiny", "seed": 0,
                "coupling": 1.0}
    earlier = {key: value for key, value in settings.items() if key != "version"}  # before versions were kept
    for written, named in ((earlier, f"version None (wanted {GENERATOR_VERSION})"),
                           ({**settings, "seed": 3}, "seed 3 (wanted 0)")):
        (data / "synth.json").write_text(json.dumps(written))
        assert main(["demo", "--out", str(out), "--preset", "tiny"]) == 2
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1 and named in error[0] and str(data / "synth.json") in error[0]
        assert sorted(path.name for path in out.rglob("*")) == ["data", "synth.json"]
    (data / "synth.json").unlink()
    (data / "manifest.csv").write_text("task,maneuver\n")
    assert main(["demo", "--out", str(out), "--preset", "tiny"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "without synth.json" in error[0] and str(data) in error[0]
    (data / "manifest.csv").unlink()
    (out / "runs").mkdir()
    assert main(["demo", "--out", str(out), "--preset", "tiny"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "not their data" in error[0] and str(out) in error[0]
    assert sorted(path.name for path in out.rglob("*")) == ["data", "runs"]
