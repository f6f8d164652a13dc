"""evaluate() and `kinpred evaluate` on a small written dataset: the baselines' figures against a direct
numpy computation on the same windows (numpy here, independent of kinpred.evaluation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from data_builders import write_take
from kinpred.cli import main
from kinpred.data import load_windows, write_manifest
from kinpred.data.index import index_dataset
from kinpred.evaluation.evaluate import evaluate
from kinpred.skeleton import HHI_PARENTS
from kinpred.training import baseline_run

HORIZON_FRAMES = {"85": 2, "330": 8, "580": 14, "750": 18, "1000": 24}
SCHEMA_KEYS = {"model", "representation", "split", "samples", "aggregate", "steps", "windows", "mpjpe_mm",
               "link_length_mm"}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Two test-pair takes (GR-JW, task 1) of 300 frames at 120 Hz: 61 frames at 24 fps, 5 windows each."""
    root = tmp_path_factory.mktemp("data")
    rng = np.random.default_rng(7)
    for take in (1, 2):
        write_take(root, "GR-JW", "GR", "JW", "ChairSideAssist", take, rng, frames=300)
    write_manifest(root / "manifest.csv", index_dataset(root).takes)
    return root


def numpy_mpjpe_per_frame(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(F,) mm: pred, truth (N, F, J, 3) m; pelvis-aligned, mean over the 20 non-pelvis joints and windows."""
    aligned = (pred - pred[:, :, :1]) - (truth - truth[:, :, :1])
    return np.linalg.norm(aligned, axis=-1)[:, :, 1:].mean(axis=(0, 2)) * 1000.0


def numpy_link_lengths(positions: np.ndarray) -> np.ndarray:
    return np.stack([np.linalg.norm(positions[..., j, :] - positions[..., HHI_PARENTS[j], :], axis=-1)
                     for j in range(1, len(HHI_PARENTS))], axis=-1)


def _check_against_numpy(row: dict, pred: dict, truth: dict, offsets: dict) -> None:
    for agent in ("CG", "CR"):
        per_frame = numpy_mpjpe_per_frame(pred[agent], truth[agent][:, 24:])
        np.testing.assert_allclose(row["mpjpe_per_frame_mm"][agent], per_frame, rtol=1e-4, atol=1e-3)
        for key, frame in HORIZON_FRAMES.items():
            assert row["mpjpe_mm"][agent][key] == pytest.approx(per_frame[frame - 1], rel=1e-4, abs=1e-3)
        assert row["mpjpe_mm"][agent]["avg"] == pytest.approx(per_frame.mean(), rel=1e-4, abs=1e-3)
        lengths = numpy_link_lengths(pred[agent])
        vs_last = np.abs(lengths - numpy_link_lengths(truth[agent][:, 23])[:, None]) * 1000.0
        vs_calibrated = np.abs(lengths - np.linalg.norm(offsets[agent][:, None, 1:], axis=-1)) * 1000.0
        links = row["link_length_mm"][agent]
        assert links["mean_abs"] == pytest.approx(vs_last.mean(), abs=1e-3)
        assert links["std"] == pytest.approx(vs_last.std(), abs=1e-3)
        assert links["mean_abs_vs_calibrated"] == pytest.approx(vs_calibrated.mean(), abs=1e-3)
        assert links["std_vs_calibrated"] == pytest.approx(vs_calibrated.std(), abs=1e-3)


def _window_arrays(windows):
    import torch

    cg, cr = windows.get(torch.arange(len(windows)))
    truth = {"CG": cg.positions.double().numpy(), "CR": cr.positions.double().numpy()}
    offsets = {"CG": cg.offsets.double().numpy(), "CR": cr.offsets.double().numpy()}
    return truth, offsets


def test_zero_vel_figures_equal_a_direct_numpy_computation(dataset):
    windows = load_windows(dataset, "test", progress=False)
    assert len(windows) == 10
    row = evaluate(baseline_run("zero_vel"), windows, split="test", batch_size=4, progress=False)
    assert SCHEMA_KEYS <= set(row)
    assert set(row["mpjpe_mm"]["CG"]) == {"85", "330", "580", "750", "1000", "avg"}
    assert set(row["link_length_mm"]["CR"]) == {"mean_abs", "std", "mean_abs_vs_calibrated", "std_vs_calibrated"}
    assert (row["model"], row["split"], row["windows"], row["aggregate"]) == ("zero_vel", "test", 10, "mean")
    truth, offsets = _window_arrays(windows)
    pred = {agent: np.repeat(positions[:, 23:24], 24, axis=1) for agent, positions in truth.items()}
    _check_against_numpy(row, pred, truth, offsets)
    assert row["mpjpe_mm"]["CG"]["1000"] > row["mpjpe_mm"]["CG"]["85"] > 0


def test_const_vel_figures_equal_a_direct_numpy_computation(dataset):
    windows = load_windows(dataset, "test", progress=False)
    row = evaluate(baseline_run("const_vel"), windows, split="test", progress=False)
    truth, offsets = _window_arrays(windows)
    steps = np.arange(1, 25)[None, :, None, None]
    pred = {agent: p[:, 23:24] + steps * (p[:, 23:24] - p[:, 22:23]) for agent, p in truth.items()}
    _check_against_numpy(row, pred, truth, offsets)
    # Extrapolated positions stretch the links, unlike Zero-Vel's repeated last pose.
    assert row["link_length_mm"]["CG"]["mean_abs"] > 0.1


def test_a_deterministic_model_counts_as_n_identical_samples(dataset):
    # energy score = its MPJPE, APD = 0, best of N = its MPJPE (numpy reference, per horizon)
    windows = load_windows(dataset, "test", progress=False)
    row = evaluate(baseline_run("zero_vel"), windows, samples=3, split="test", progress=False)
    truth, _ = _window_arrays(windows)
    for agent, positions in truth.items():
        per_frame = numpy_mpjpe_per_frame(np.repeat(positions[:, 23:24], 24, axis=1), positions[:, 24:])
        for key, frame in HORIZON_FRAMES.items():
            assert row["energy_score_mm"][agent][key] == pytest.approx(per_frame[frame - 1], rel=1e-4)
            assert row["best_of_n_mm"][agent][key] == pytest.approx(per_frame[frame - 1], rel=1e-4)
            assert row["apd_mm"][agent][key] == pytest.approx(0.0, abs=1e-6)


def test_cli_ablate_is_recorded_network_leaves_a_baseline_and_partner_moves_its_partner(dataset, tmp_path):
    rows = []
    for extra in ([], ["--ablate", "network"]):
        out = tmp_path / f"zero{len(extra)}.json"
        assert main(["evaluate", "--baseline", "const_vel", "--data", str(dataset), "--out", str(out),
                     *extra]) == 0
        rows.append(json.loads(out.read_text()))
    assert rows[0]["ablate"] is None and rows[1]["ablate"] == "network"
    assert rows[0]["mpjpe_mm"] == rows[1]["mpjpe_mm"]
    # --ablate partner on the CLI: recorded, and the receiver stands elsewhere relative to the caregiver
    out = tmp_path / "strangers.json"
    assert main(["evaluate", "--baseline", "const_vel", "--data", str(dataset), "--out", str(out),
                 "--ablate", "partner"]) == 0
    strangers = json.loads(out.read_text())
    assert strangers["ablate"] == "partner" and strangers["relative_pelvis_mm"] != rows[0]["relative_pelvis_mm"]


def test_cli_writes_the_json_row_and_rejects_bad_input(dataset, tmp_path, capsys):
    out = tmp_path / "zero.json"
    assert main(["evaluate", "--baseline", "zero_vel", "--data", str(dataset), "--out", str(out),
                 "--max-windows", "6"]) == 0
    row = json.loads(out.read_text())
    assert SCHEMA_KEYS <= set(row) and row["windows"] == 6 and row["split"] == "test"
    capsys.readouterr()
    assert main(["evaluate", "--baseline", "zero_vel", "--data", str(tmp_path), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "manifest" in error[0]


def _write_plan(path, text: str):
    path.write_text(text)
    return path


def test_plan_errors_name_the_file_and_the_problem(tmp_path):
    from kinpred.errors import KinpredError
    from kinpred.evaluation.experiment import load_plan

    (tmp_path / "run.toml").write_text('name = "run"\n[model]\nname = "simlpe"\n')
    run = '[[entries]]\nname = "{}"\nconfig = "run.toml"\nepochs = {}\n'
    cases = {
        'name = "x"\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\ncolour = 1\n': "unknown key entries[0].colour",
        'name = "x"\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\nconfig = "c.toml"\n': "exactly one of",
        'name = "x"\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\nsplit = "train"\n': "split must be one of",
        'name = "x"\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\nsamples = true\n': "wrong type",
        'name = "x"\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\nsampler = "euler"\n': "sampler must be one of",
        'name = "x"\n[[entries]]\nname = "a"\nconfig = "missing.toml"\n': "not found",
        'name = "x"\n': "no [[entries]]",
        'name = "x"\nmirror = 1.5\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\n': "plan.mirror must be in [0, 1]",
        'name = "x"\nepochs = 0\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\n': "plan.epochs must be at least 1",
        'name = "x"\nweight_decay = -1\n[[entries]]\nname = "a"\nbaseline = "zero_vel"\n':
            "plan.weight_decay must be non-negative",
        # An entry's own epochs: not on a baseline, at least 1, and one value per shared run.
        '[[entries]]\nname = "a"\nbaseline = "zero_vel"\nepochs = 2\n': "entries[0].epochs must be at least 1",
        run.format("a", 0): "entries[0].epochs must be at least 1",
        run.format("a", 2) + run.format("b", 3): "entry 'b' shares the run 'run' with an entry of another config",
        run.format("a", 2) + run.format("b", 3) + 'run = "../b"\n': "entries[1].run must be a name",
        '[[entries]]\nname = "a"\nbaseline = "zero_vel"\nrun = "z"\n': "only for a run config",
        '[[entries]]\nname = "a"\nbaseline = "zero_vel"\npartners = "strangers"\n': "entries[0].partners must be",
        run.format("a", 2) + 'partners = "nobody"\n': "entries[0].partners must be one of recorded, strangers",
        run.format("a", 2) + run.format("b", 2) + 'partners = "strangers"\n': "other partners",
        '[[entries]]\nname = "a"\nbaseline = "zero_vel"\ncompare = ["a", 1]\n': "entries[0].compare must be",
        '[[entries]]\nname = "a"\nbaseline = "zero_vel"\ncompare = ["a", "b"]\n': "compares with unknown entry 'b'",
    }
    for number, (text, message) in enumerate(cases.items()):
        plan = _write_plan(tmp_path / f"plan{number}.toml", text)
        with pytest.raises(KinpredError) as error:
            load_plan(plan)
        assert message in str(error.value) and str(plan) in str(error.value)
    assert len(load_plan(_write_plan(tmp_path / "same.toml", run.format("a", 2) + run.format("b", 2))).entries) == 2
    # One config at two budgets: the second entry's run has its own name, so its own directory.
    two = load_plan(_write_plan(tmp_path / "two.toml", run.format("a", 2) + run.format("b", 3) + 'run = "run-3"\n'))
    assert [(entry.run_key, entry.epochs) for entry in two.entries] == [("run", 2), ("run-3", 3)]
    # An entry's partners reach its run's config; the other entries' configs keep the recorded partners.
    from kinpred.evaluation.experiment import entry_config

    alone = load_plan(_write_plan(tmp_path / "alone.toml", run.format("a", 2) + run.format("b", 2)
                                  + 'partners = "strangers"\nrun = "strangers"\n'))
    assert [entry_config(entry, alone).data.partners for entry in alone.entries] == ["recorded", "strangers"]


def test_experiment_of_baselines_writes_results_report_and_plots(dataset, tmp_path):
    from kinpred.evaluation.experiment import load_plan, read_results, run_experiment

    plan = _write_plan(tmp_path / "baselines.toml", """
name = "baselines"
max_eval_windows = 8
animate = "Zero-Vel"
[[entries]]
name = "Zero-Vel"
baseline = "zero_vel"
paper = "Zero-Vel"
[[entries]]
name = "Const-Vel"
baseline = "const_vel"
paper = "Const-Vel"
""")
    report = run_experiment(load_plan(plan), dataset, tmp_path / "out", progress=False)
    rows = read_results(tmp_path / "out" / "results.json")
    assert [row["name"] for row in rows] == ["Zero-Vel", "Const-Vel"] and rows[0]["windows"] == 8
    text = report.read_text()
    # This run's figures and the paper's, each labeled; the paper's Zero-Vel CG average is 72.7 mm. The takes
    # are HHI-Assist's layout but not generated by kinpred synth: labeled HHI-Assist, not synthetic.
    zero_vel = f"| Zero-Vel | this run, HHI-Assist | {rows[0]['mpjpe_mm']['CG']['85']:.1f} |"
    assert zero_vel in text and "| Zero-Vel | paper, real HHI-Assist | 14.5 |" in text and "72.7" in text
    assert "synthetic" not in text
    for name in ("mpjpe_vs_horizon.png", "link_length_traces.png", "window.gif"):
        assert (tmp_path / "out" / "plots" / name).stat().st_size > 1000 and f"plots/{name}" in text


def test_cpu_long_plan_is_the_demo_with_six_times_the_training():
    """cpu_long's rows are the demo's; each config the demo's trains 6x its demo epochs, and a long config (its
    own epochs) is the demo's but for one temporal FC per mean-path block (the demo's: 16 groups in every second
    block, with a common FC), its mirrored share and weight decay (the plan's); IDD positions' also has a 16-block
    mean path, IDD 6D + FK's a narrower one (0.34 of its features against the demo's 0.45)."""
    from pathlib import Path

    from kinpred.evaluation.experiment import entry_config, load_plan
    from kinpred.training.config import config_to_dict

    experiments = Path(__file__).parents[1] / "configs" / "experiments"
    long, demo = load_plan(experiments / "cpu_long.toml"), load_plan(experiments / "demo.toml")
    assert [(e.name, e.baseline, e.samples) for e in long.entries] == \
        [(e.name, e.baseline, e.samples) for e in demo.entries]
    for entry, demo_entry in zip(long.entries, demo.entries):
        if entry.config is None:
            continue
        config, demo_config = entry_config(entry, long), entry_config(demo_entry, demo)
        if entry.config == demo_entry.config:
            assert config.train.epochs == 6 * demo_config.train.epochs
            continue
        assert entry.config.name == demo_entry.config.name.replace(".toml", "_long.toml")
        own, demos = config_to_dict(config), config_to_dict(demo_config)
        grouping = ("mean_path_groups", "mean_path_group_every", "mean_path_common_fc")
        popped = [(own["model"].pop(key), demos["model"].pop(key)) for key in grouping]
        assert popped == [(1, 16), (1, 2), (False, True)]
        if entry.name == "IDD positions":
            assert (own["model"].pop("mean_path_blocks"), demos["model"].pop("mean_path_blocks")) == (16, 8)
        else:
            assert (own["model"].pop("mean_path_width"), demos["model"].pop("mean_path_width")) == (0.34, 0.45)
            # the demo's mean path fitted in joint space; at cpu_long's budget the receiver was worse with it
            keys = ("mean_path", "fk_velocity", "root_position")
            fitted = [(own["losses"].pop(key), demos["losses"].pop(key)) for key in keys]
            assert fitted == [(1.0, 0.0), (0.0, 100.0), (0.0, 20.0)]
        for document in (own, demos):
            del document["name"], document["train"]["epochs"], document["train"]["mirror"]
            del document["train"]["weight_decay"]
        assert own == demos
        assert (config.train.mirror, config.train.weight_decay) == (long.mirror, long.weight_decay)


def test_a_plan_overrides_the_epochs_the_mirrored_share_and_the_weight_decay_of_every_run(tmp_path):
    from kinpred.evaluation.experiment import entry_config, load_plan
    from kinpred.training import load_config

    config = tmp_path / "run.toml"
    config.write_text('name = "run"\n[model]\nname = "simlpe"\n[train]\nepochs = 3\nmirror = 0.25\nlr = 0.002\n')
    entry = '[[entries]]\nname = "a"\nconfig = "run.toml"\n'
    plain = load_plan(_write_plan(tmp_path / "plain.toml", entry))
    longer = load_plan(_write_plan(tmp_path / "longer.toml", f"epochs = 18\nmirror = 1\nweight_decay = 1\n{entry}"))
    assert entry_config(plain.entries[0], plain).train == load_config(config).train  # no override: the config's own
    train = entry_config(longer.entries[0], longer).train
    assert (train.epochs, train.mirror, train.weight_decay, train.lr) == (18, 1.0, 1.0, 0.002)
    assert isinstance(train.weight_decay, float)
    # An entry's own epochs beat the plan's; the plan's other overrides still reach it.
    own = load_plan(_write_plan(tmp_path / "own.toml", f"epochs = 18\nmirror = 1\n{entry}epochs = 7\n"))
    train = entry_config(own.entries[0], own).train
    assert (train.epochs, train.mirror, train.lr) == (7, 1.0, 0.002)


def test_a_run_trained_with_stranger_partners_is_evaluated_with_them_and_ablate_partner_swaps_them_in(dataset):
    import dataclasses

    from kinpred.training.config import DataConfig, RunConfig

    windows = load_windows(dataset, "test", progress=False)
    zero_vel = baseline_run("zero_vel")
    strangers = dataclasses.replace(zero_vel, config=RunConfig(data=DataConfig(partners="strangers")))
    row = evaluate(strangers, windows, split="test", progress=False)
    moved = evaluate(zero_vel, windows.with_stranger_partners(), split="test", progress=False)
    recorded = evaluate(zero_vel, windows, split="test", progress=False)
    # where the receiver stands relative to the caregiver is the stranger's, not the recorded partner's
    assert row["relative_pelvis_mm"] == moved["relative_pelvis_mm"] != recorded["relative_pelvis_mm"]
    # --ablate partner: the same strangers at test time, for a run trained with the recorded partners
    ablated = evaluate(zero_vel, windows, split="test", progress=False, ablate="partner")
    assert ablated["relative_pelvis_mm"] == moved["relative_pelvis_mm"] and ablated["ablate"] == "partner"
    # over every window the strangers are the split's receivers again, each moved rigidly: Zero-Vel's pelvis-aligned
    # error is the same on average, the caregiver's the same window by window
    assert ablated["mpjpe_mm"]["CG"] == recorded["mpjpe_mm"]["CG"]
    assert ablated["mpjpe_mm"]["CR"]["avg"] == pytest.approx(recorded["mpjpe_mm"]["CR"]["avg"], rel=1e-5)
