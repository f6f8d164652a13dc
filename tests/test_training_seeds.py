"""A plan's training seeds (kinpred.evaluation.seeds): every run trained once per seed, each entry's figures the mean
over its seeds, comparisons seed by seed. Checked against runs evaluated on their own and means computed by hand."""

from __future__ import annotations

import json
import statistics

import pytest
import torch

from kinpred.cli import main
from kinpred.errors import KinpredError
from kinpred.evaluation.seeds import mean_over_seeds
from kinpred.evaluation.sweep import ratios, seed_ratios, sweep_table

pytestmark = pytest.mark.usefixtures("one_thread")

TINY_IDD = """
name = "tiny_idd"
seed = 0
[data]
max_train_windows = 16
max_val_windows = 4
[model]
name = "idd"
blocks = 1
channels = 8
heads = 2
ff = 8
step_embedding = 8
frame_embedding = 8
feature_embedding = 4
mean_path_blocks = 1
time_basis = "future"
[train]
epochs = 1
batch_size = 8
[sample]
steps = 2
"""

PLAN = """
name = "seeds"
seed = 3
max_eval_windows = 12
[[entries]]
name = "Zero-Vel"
baseline = "zero_vel"
[[entries]]
name = "IDD"
config = "idd.toml"
compare = "Zero-Vel"
"""


def test_mean_over_seeds_averages_numbers_lists_and_tables_and_keeps_what_the_rows_share():
    rows = [{"name": "IDD", "windows": 8, "mpjpe_mm": {"CG": {"avg": 30.0, "85": 3.0}}, "per_frame": [1.0, 2.0],
             "oracle": False, "sampler": "ddim", "note": "a", "seconds": None},
            {"name": "IDD", "windows": 8, "mpjpe_mm": {"CG": {"avg": 33.0, "85": 4.0}}, "per_frame": [3.0, 6.0],
             "oracle": False, "sampler": "ddim", "note": "b", "seconds": None}]
    assert mean_over_seeds(rows) == {"name": "IDD", "windows": 8, "mpjpe_mm": {"CG": {"avg": 31.5, "85": 3.5}},
                                     "per_frame": [2.0, 4.0], "oracle": False, "sampler": "ddim", "note": None,
                                     "seconds": None}
    # booleans are not numbers: rows that differ in one keep None there
    assert mean_over_seeds([{"delayed": True}, {"delayed": False}]) == {"delayed": None}


def test_training_seeds_must_be_distinct_integers(tmp_path):
    from kinpred.evaluation.experiment import load_plan

    for seeds in ("[]", "[1, 1]", "[-1]", "[true]", "[0.5]"):
        plan = tmp_path / "plan.toml"
        plan.write_text(f"training_seeds = {seeds}\n[[entries]]\nname = \"a\"\nbaseline = \"zero_vel\"\n")
        with pytest.raises(KinpredError) as error:
            load_plan(plan)
        assert "plan.training_seeds must be a non-empty list of distinct integers" in str(error.value)
        assert str(plan) in str(error.value)
    plan.write_text('training_seeds = "0"\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\n')
    with pytest.raises(KinpredError, match="plan.training_seeds has the wrong type"):
        load_plan(plan)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    from kinpred.data.synth import generate_dataset

    root = tmp_path_factory.mktemp("tiny")
    generate_dataset(root, "tiny", progress=False)
    return root


def test_an_experiment_trains_each_run_once_per_seed_and_reports_their_mean(data, tmp_path, capsys):
    from kinpred.data import load_windows
    from kinpred.evaluation.evaluate import evaluate
    from kinpred.evaluation.experiment import evaluation_indices
    from kinpred.training import load_run
    from kinpred.training.checkpoint import load_checkpoint

    (tmp_path / "idd.toml").write_text(TINY_IDD)
    (tmp_path / "plan.toml").write_text(PLAN)
    out = tmp_path / "out"
    command = ["experiment", "--plan", str(tmp_path / "plan.toml"), "--data", str(data), "--out", str(out),
               "--device", "cpu"]
    assert main(command + ["--training-seeds", "1", "1"]) == 2
    assert "--training-seeds must be a non-empty list of distinct integers" in capsys.readouterr().err
    assert main(command + ["--training-seeds", "4", "7"]) == 0
    runs = {seed: out / "runs" / f"idd-seed{seed}" for seed in (4, 7)}
    weights = {}
    for seed, run_dir in runs.items():
        state = load_checkpoint(run_dir / "checkpoint.pt")
        assert f"seed = {seed}\n" in state["config_toml"]
        weights[seed] = torch.cat([p.flatten() for p in load_run(run_dir, device="cpu").model.parameters()])
    assert not torch.equal(weights[4], weights[7])
    rows = {row["name"]: row for row in json.loads((out / "results.json").read_text())}
    assert "seeds" not in rows["Zero-Vel"]
    idd = rows["IDD"]
    assert idd["training_seeds"] == [4, 7] and [r["training_seed"] for r in idd["seeds"]] == [4, 7]
    # each seed's row is what evaluating its run alone gives (the plan's windows and sampling seed)
    windows = load_windows(data, "test", progress=False)
    indices = evaluation_indices(len(windows), 12, 3)
    alone = {seed: evaluate(load_run(run_dir, device="cpu"), windows, split="test", indices=indices, seed=3,
                            progress=False) for seed, run_dir in runs.items()}
    zero_vel = rows["Zero-Vel"]["mpjpe_mm"]
    report = (out / "report.md").read_text()
    for agent in ("CG", "CR"):
        averages = [alone[seed]["mpjpe_mm"][agent]["avg"] for seed in (4, 7)]
        assert [r["mpjpe_mm"][agent]["avg"] for r in idd["seeds"]] == pytest.approx(averages, rel=1e-6)
        assert idd["mpjpe_mm"][agent]["avg"] == pytest.approx((averages[0] + averages[1]) / 2, rel=1e-6)
        assert averages[0] != averages[1]
        per_seed = [a / zero_vel[agent]["avg"] for a in averages]
        line = (f"| IDD / Zero-Vel | {agent} | {per_seed[0]:.3f} | {per_seed[1]:.3f} | "
                f"{statistics.fmean(per_seed):.3f} ± {statistics.stdev(per_seed):.3f} |")
        assert line in report
    assert "## Training seeds" in report and "the seeds 4, 7 (*Training seeds*" in report


def test_training_seeds_reuse_the_run_a_plan_trained_without_them_for_the_configs_own_seed(data, tmp_path):
    (tmp_path / "idd.toml").write_text(TINY_IDD)
    (tmp_path / "plan.toml").write_text(PLAN)
    out = tmp_path / "out"
    command = ["experiment", "--plan", str(tmp_path / "plan.toml"), "--data", str(data), "--out", str(out),
               "--device", "cpu"]
    assert main(command) == 0
    alone = json.loads((out / "results.json").read_text())[1]
    stamp = (out / "runs" / "idd" / "checkpoint.pt").stat().st_mtime_ns
    assert main(command + ["--training-seeds", "0", "5"]) == 0
    assert not (out / "runs" / "idd-seed0").exists() and (out / "runs" / "idd-seed5" / "checkpoint.pt").is_file()
    assert (out / "runs" / "idd" / "checkpoint.pt").stat().st_mtime_ns == stamp
    seed_zero = json.loads((out / "results.json").read_text())[1]["seeds"][0]
    assert seed_zero["training_seed"] == 0 and seed_zero["mpjpe_mm"] == alone["mpjpe_mm"]


def test_jobs_train_the_runs_in_parallel_processes_bit_for_bit_as_one_after_the_other(data, tmp_path, capsys):
    from kinpred.training import load_run

    (tmp_path / "idd.toml").write_text(TINY_IDD)
    (tmp_path / "plan.toml").write_text(PLAN.replace("seed = 3\n", "seed = 3\ntraining_seeds = [0, 1]\n"))
    command = ["experiment", "--plan", str(tmp_path / "plan.toml"), "--data", str(data), "--device", "cpu",
               "--threads", "1"]
    assert main(command + ["--out", str(tmp_path / "one")]) == 0
    capsys.readouterr()
    assert main(command + ["--out", str(tmp_path / "two"), "--jobs", "2"]) == 0
    assert "training, 2 at a time" in capsys.readouterr().err   # the two seeds' runs, trained ahead at once
    for seed in (0, 1):
        models = [load_run(tmp_path / out / "runs" / f"idd-seed{seed}", device="cpu").model for out in ("one", "two")]
        assert all(torch.equal(a, b) for a, b in zip(models[0].parameters(), models[1].parameters()))
    rows = [json.loads((tmp_path / out / "results.json").read_text())[1] for out in ("one", "two")]
    assert rows[0]["mpjpe_mm"] == rows[1]["mpjpe_mm"]
    capsys.readouterr()
    assert main(command + ["--out", str(tmp_path / "three"), "--jobs", "0"]) == 2
    assert "--jobs must be at least 1" in capsys.readouterr().err


def _row(name, averages, compare=(), seeds=None):
    """A results row with average MPJPE per agent; ``averages`` a list per seed for a row with training seeds."""
    mpjpe = lambda cg, cr: {"CG": {"avg": cg}, "CR": {"avg": cr}}  # noqa: E731
    if seeds is None:
        return {"name": name, "compare": list(compare), "mpjpe_mm": mpjpe(*averages)}
    return {"name": name, "compare": list(compare), "mpjpe_mm": mpjpe(0.0, 0.0), "training_seeds": seeds,
            "seeds": [{"training_seed": s, "mpjpe_mm": mpjpe(*a)} for s, a in zip(seeds, averages)]}


def test_the_sweep_compares_seed_by_seed_and_averages_the_ratios():
    rows = [_row("TCD", [(40.0, 30.0), (50.0, 40.0)], seeds=[0, 1]),
            _row("IDD", [(38.0, 33.0), (45.0, 36.0)], compare=["TCD", "Zero-Vel"], seeds=[0, 1]),
            _row("Zero-Vel", (60.0, 50.0))]
    by_seed = seed_ratios(rows)
    assert by_seed["IDD / TCD"]["CG"] == pytest.approx([38 / 40, 45 / 50])
    assert by_seed["IDD / TCD"]["CR"] == pytest.approx([33 / 30, 36 / 40])
    assert by_seed["IDD / Zero-Vel"]["CR"] == pytest.approx([33 / 50, 36 / 50])   # one baseline for every seed
    assert ratios(rows)["IDD / TCD"]["CG"] == pytest.approx((0.95 + 0.9) / 2)
    point = {"coupling": 0.0, "ratios": ratios(rows), "seed_ratios": by_seed, "training_seeds": [0, 1],
             "probe": {"CG": {"partner": 0.01, "delayed": 0.02}, "CR": {"partner": 0.0, "delayed": 0.0}}}
    spread = statistics.stdev([0.95, 0.9])
    assert f"| 0 | 0.925 ± {spread:.3f} |" in sweep_table([point])
