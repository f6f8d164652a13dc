"""The interaction experiment's machinery (kinpred.evaluation.sweep) at a tiny budget: the tiny preset at
two couplings, baselines as the compared entries (the ratio logic is the same for trained runs)."""

from __future__ import annotations

import json

import pytest

from kinpred.cli import main
from kinpred.data.synth.dataset import read_settings
from kinpred.errors import KinpredError
from kinpred.evaluation.experiment import load_plan
from kinpred.evaluation.sweep import ratio_panels

PLAN = """
name = "tiny-interaction"
seed = 0
max_eval_windows = 16
[sweep]
preset = "tiny"
couplings = [0, 1.5]
[[entries]]
name = "Zero-Vel"
baseline = "zero_vel"
[[entries]]
name = "Zero-Vel, validation"
baseline = "zero_vel"
split = "val"
[[entries]]
name = "Const-Vel"
baseline = "const_vel"
compare = ["Zero-Vel", "Zero-Vel, validation"]
"""


def test_sweep_generates_each_coupling_and_reports_ratios_beside_the_probe(tmp_path):
    plan_path = tmp_path / "plan.toml"
    plan_path.write_text(PLAN)
    out = tmp_path / "out"
    assert main(["experiment", "--plan", str(plan_path), "--out", str(out)]) == 0
    summary = json.loads((out / "sweep.json").read_text())
    assert [point["coupling"] for point in summary["points"]] == [0.0, 1.5]
    # both ratios compare the same two models (one evaluated on another split): one plot panel
    assert summary["panels"] == [["Const-Vel / Zero-Vel", "Const-Vel / Zero-Vel, validation"]]
    for point in summary["points"]:
        assert read_settings(out / "data" / f"c{point['coupling']:g}")["coupling"] == point["coupling"]
        rows = {row["name"]: row for row in json.loads((out / f"c{point['coupling']:g}" / "results.json").read_text())}
        assert list(point["ratios"]) == ["Const-Vel / Zero-Vel", "Const-Vel / Zero-Vel, validation"]
        for agent in ("CG", "CR"):
            for reference in ("Zero-Vel", "Zero-Vel, validation"):
                expected = rows["Const-Vel"]["mpjpe_mm"][agent]["avg"] / rows[reference]["mpjpe_mm"][agent]["avg"]
                assert point["ratios"][f"Const-Vel / {reference}"][agent] == pytest.approx(expected)
            assert rows["Zero-Vel"]["mpjpe_mm"][agent]["avg"] != rows["Zero-Vel, validation"]["mpjpe_mm"][agent]["avg"]
            errors = point["probe_mm"][agent]
            assert point["probe"][agent]["partner"] == pytest.approx(1 - errors["own+partner"] / errors["own"])
    report = (out / "report.md").read_text()
    assert "Const-Vel / Zero-Vel CG" in report and "Const-Vel / Zero-Vel, validation CR" in report
    assert "synthetic" in report
    assert (out / "interaction_vs_coupling.png").stat().st_size > 1000
    # A second run reuses the generated data.
    stamp = (out / "data" / "c0" / "manifest.csv").stat().st_mtime_ns
    assert main(["experiment", "--plan", str(plan_path), "--out", str(out)]) == 0
    assert (out / "data" / "c0" / "manifest.csv").stat().st_mtime_ns == stamp


def test_a_sweep_refuses_data_of_another_generator_version_and_keeps_it(tmp_path, capsys):
    from kinpred.data.synth import generate_dataset
    from kinpred.data.synth.dataset import GENERATOR_VERSION

    plan_path = tmp_path / "plan.toml"
    plan_path.write_text(PLAN.replace("couplings = [0, 1.5]", "couplings = [0]"))
    data = tmp_path / "out" / "data" / "c0"
    generate_dataset(data, "tiny", seed=0, progress=False, coupling=0.0)
    settings = json.loads((data / "synth.json").read_text())
    del settings["version"]  # as written before the generator recorded its version
    (data / "synth.json").write_text(json.dumps(settings))
    stamp = (data / "manifest.csv").stat().st_mtime_ns
    assert main(["experiment", "--plan", str(plan_path), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and str(data / "synth.json") in error[0]
    assert f"version None (wanted {GENERATOR_VERSION})" in error[0]
    assert (data / "manifest.csv").stat().st_mtime_ns == stamp and not (tmp_path / "out" / "c0").exists()


def test_a_sweep_refuses_runs_left_without_their_data(tmp_path, capsys):
    """Runs of one coupling whose generated data were removed would be reused on regenerated data."""
    plan_path = tmp_path / "plan.toml"
    plan_path.write_text(PLAN.replace("couplings = [0, 1.5]", "couplings = [0]"))
    out = tmp_path / "out"
    (out / "c0" / "runs" / "some-run").mkdir(parents=True)
    assert main(["experiment", "--plan", str(plan_path), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "not their data" in error[0] and str(out / "c0") in error[0]
    assert not (out / "data").exists() and sorted(path.name for path in out.rglob("*")) == ["c0", "runs", "some-run"]


def test_sweep_table_errors_name_the_key(tmp_path):
    path = tmp_path / "plan.toml"
    path.write_text(PLAN.replace("couplings = [0, 1.5]", "couplings = [-1]"))
    with pytest.raises(KinpredError, match="sweep.couplings"):
        load_plan(path)
    path.write_text(PLAN.replace('preset = "tiny"', 'preset = "tiny"\nspeed = 2'))
    with pytest.raises(KinpredError, match="sweep.speed"):
        load_plan(path)


def test_the_interaction_plan_loads():
    from pathlib import Path

    plan = load_plan(Path(__file__).parent.parent / "configs" / "experiments" / "interaction.toml")
    assert plan.sweep["couplings"] == [0.0, 1.0, 2.0]
    assert {entry.name: entry.compare for entry in plan.entries} == {
        "TCD": (), "IDD": ("TCD", "IDD, strangers", "IDD, strangers, 2x width"), "IDD, strangers": (),
        "IDD, strangers, 2x width": (), "IDD, 5 epochs": ("TCD",), "IDD, 4 epochs": (),
        "IDD delayed": ("IDD", "IDD, 4 epochs")}
    assert {entry.run_key: (entry.epochs, entry.partners) for entry in plan.entries} == {
        "tcd": (None, None), "idd_position": (None, None), "idd_position_strangers": (None, "strangers"),
        "idd_strangers_wide": (None, None), "idd_position_5_epochs": (5, None), "idd_position_4_epochs": (4, None),
        "idd_delayed": (None, None)}
    # one plot panel per pair of compared configs: IDD against TCD at two budgets, IDD against itself with
    # strangers for partners, against that at twice the width, delayed IDD against IDD at two budgets
    assert ratio_panels(plan) == [["IDD / TCD", "IDD, 5 epochs / TCD"], ["IDD / IDD, strangers"],
                                  ["IDD / IDD, strangers, 2x width"],
                                  ["IDD delayed / IDD", "IDD delayed / IDD, 4 epochs"]]


def test_the_wide_strangers_config_is_idd_positions_but_for_partners_and_width():
    """configs/cpu/idd_strangers_wide.toml copies the IDD positions config (configs have no inheritance): it may differ
    only in its name, its partners and its mean path's width, so that the interaction plan compares like with like."""
    from pathlib import Path

    from kinpred.training.config import config_to_dict, load_config

    cpu = Path(__file__).parent.parent / "configs" / "cpu"
    wide, plain = (config_to_dict(load_config(cpu / name)) for name in ("idd_strangers_wide.toml", "idd_position.toml"))
    assert (wide.pop("name"), plain.pop("name")) == ("idd_strangers_wide", "idd_position")
    assert (wide["data"].pop("partners"), plain["data"].pop("partners")) == ("strangers", "recorded")
    assert (wide["model"].pop("mean_path_width"), plain["model"].pop("mean_path_width")) == (2.0, 1.0)
    assert wide == plain
