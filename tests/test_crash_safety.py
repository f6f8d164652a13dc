"""Crash safety of ``kinpred train``, on real processes killed by SIGKILL at chosen points.

A run trained 1 epoch, resumed to 3, and killed mid-epoch, mid-checkpoint (temporary file written, not yet
renamed) and between the checkpoint and the log row, then resumed, ends bit-exact where an uninterrupted
3-epoch run ends (weights, optimizer state, log). The points are reached deterministically through the
trainer's crash-test hook (KINPRED_PAUSE_AT: the process waits there, and the test kills it from outside).
While a training holds the run folder, a second one is refused in one line; after the SIGKILL it is not.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

import kinpred
from kinpred.cli import main
from kinpred.training import CHECKPOINT_NAME, load_checkpoint
from kinpred.training.checkpoint import PAUSE_AT, PAUSE_FILE

REPO = Path(kinpred.__file__).resolve().parents[1]
# A tiny IDD (dropout and diffusion noise draw random numbers, so the RNG states must survive the kills):
# 24 windows at batch 8, 3 steps per epoch.
CONFIG = """
name = "crash"
seed = 5
[data]
max_train_windows = 24
max_val_windows = 4
[model]
name = "idd"
blocks = 1
channels = 16
heads = 2
ff = 16
step_embedding = 16
frame_embedding = 16
feature_embedding = 4
[train]
epochs = 3
batch_size = 8
[sample]
steps = 2
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from kinpred.data.synth import generate_dataset

    root = tmp_path_factory.mktemp("crash")
    generate_dataset(root / "data", "tiny", progress=False)
    (root / "run.toml").write_text(CONFIG)
    return root


def train_args(root: Path, out: str, *extra: str) -> list[str]:
    return ["train", "--config", str(root / "run.toml"), "--data", str(root / "data"), "--out", str(root / out),
            "--device", "cpu", "--threads", "1", "--no-progress", *extra]


def kinpred_train(root: Path, out: str, *extra: str, pause_at: str | None = None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO), PAUSE_FILE: str(root / "paused")}
    env.pop(PAUSE_AT, None)
    if pause_at is not None:
        env[PAUSE_AT] = pause_at
    (root / "paused").unlink(missing_ok=True)
    return subprocess.Popen([sys.executable, "-m", "kinpred", *train_args(root, out, *extra)], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(process: subprocess.Popen) -> None:
    out, err = process.communicate(timeout=600)
    assert process.returncode == 0, err[-3000:]


def kill_at(root: Path, process: subprocess.Popen, point: str) -> None:
    """Wait until ``process`` waits at ``point``, then SIGKILL it."""
    deadline = time.monotonic() + 600
    while not ((root / "paused").is_file() and (root / "paused").read_text() == point):
        assert process.poll() is None, f"exited before {point!r}: {process.communicate()[1][-3000:]}"
        assert time.monotonic() < deadline, f"never reached {point!r}"
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=60)
    assert process.returncode == -signal.SIGKILL


def log_rows(run: Path) -> list[dict]:
    with (run / "log.csv").open(newline="") as file:
        # All but the measurements of the process (speed, memory).
        return [{k: v for k, v in row.items() if k not in ("windows_per_s", "epoch_s", "peak_memory_mb")}
                for row in csv.DictReader(file)]


def test_killed_and_resumed_run_ends_bit_exact_like_an_uninterrupted_one(setup, capsys):
    root = setup
    finish(kinpred_train(root, "straight"))

    finish(kinpred_train(root, "killed", "--epochs", "1"))  # the README's "1 epoch, then on to 3"
    run = root / "killed"
    process = kinpred_train(root, "killed", "--resume", pause_at="epoch 2 step 5")  # mid-epoch 2
    deadline = time.monotonic() + 600
    while not (root / "paused").is_file():
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    # The folder is in use: a second training is refused in one line, with or without --resume.
    for extra in (("--resume",), ()):
        assert main(train_args(root, "killed", *extra)) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "another kinpred train is using this run folder" in err, err
    kill_at(root, process, "epoch 2 step 5")
    assert load_checkpoint(run / CHECKPOINT_NAME)["epoch"] == 1

    kill_at(root, kinpred_train(root, "killed", "--resume", pause_at="checkpoint 2 written"), "checkpoint 2 written")
    assert len(list(run.glob("*.tmp"))) == 1  # the killed writer's half-done file
    assert load_checkpoint(run / CHECKPOINT_NAME)["epoch"] == 1

    kill_at(root, kinpred_train(root, "killed", "--resume", pause_at="checkpoint 2 saved"), "checkpoint 2 saved")
    assert load_checkpoint(run / CHECKPOINT_NAME)["epoch"] == 2
    assert [row["epoch"] for row in log_rows(run)] == ["1"]  # killed before the log row of epoch 2
    assert not list(run.glob("*.tmp"))  # the stale temporary file was removed

    finish(kinpred_train(root, "killed", "--resume"))  # the lock did not outlive the killed process
    straight = load_checkpoint(root / "straight" / CHECKPOINT_NAME)
    resumed = load_checkpoint(run / CHECKPOINT_NAME)
    assert straight["epoch"] == resumed["epoch"] == 3 and straight["step"] == resumed["step"] == 9
    assert straight["model"].keys() == resumed["model"].keys()
    for name, value in straight["model"].items():
        assert torch.equal(value, resumed["model"][name]), name
    for a, b in zip(straight["optimizer"]["state"].values(), resumed["optimizer"]["state"].values()):
        assert all(torch.equal(a[key], b[key]) for key in a)
    assert log_rows(run) == log_rows(root / "straight")
    assert [row["epoch"] for row in log_rows(run)] == ["1", "2", "3"]
    # No lock file and no temporary file left (tensorboard's folder is there where tensorboard is installed).
    assert {p.name for p in run.iterdir()} - {"tensorboard"} == {"checkpoint.pt", "config.toml", "log.csv"}
