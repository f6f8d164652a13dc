"""One ``--device`` option on every command that runs torch: auto, cpu, cuda, cuda:N (default auto).

A name outside that list is an argparse error; CUDA asked for where torch sees none is one line naming the
device, exit code 2, before any file is read (the paths below do not exist).
"""

from pathlib import Path

import pytest
import torch

from kinpred.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
CONFIG = str(REPO / "configs" / "cpu" / "simlpe.toml")
MISSING = "/nonexistent/kinpred"

# Every command with a --device option, with its other required arguments (files that do not exist).
COMMANDS = {
    "train": ["train", "--config", CONFIG, "--data", MISSING, "--out", MISSING],
    "predict": ["predict", "--run", MISSING, "--cg", "a.bvh", "--cr", "b.bvh", "--at", "1", "--out", MISSING],
    "evaluate": ["evaluate", "--run", MISSING, "--data", MISSING, "--out", MISSING + "/x.json"],
    "evaluate baseline": ["evaluate", "--baseline", "zero_vel", "--data", MISSING, "--out", MISSING + "/x.json"],
    "export": ["export", "--run", MISSING, "--data", MISSING, "--take", "t", "--out", MISSING],
    "experiment": ["experiment", "--plan", MISSING, "--data", MISSING, "--out", MISSING],
    "demo": ["demo", "--out", MISSING],
    "bench fk": ["bench", "fk", "--batch", "2", "--repeats", "1"],
    "bench representations": ["bench", "representations", "--windows", "2", "--frames", "4", "--repeats", "1"],
    "bench train": ["bench", "train", "--config", CONFIG, "--updates", "1"],
    "bench sample": ["bench", "sample", "--run", MISSING],
}


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    """(exit code, stderr) of ``kinpred ARGV`` in this process."""
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse errors
        code = stop.code
    return code, capsys.readouterr().err


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_takes_the_same_device_option(command):
    args = build_parser().parse_args(COMMANDS[command])
    assert args.device == "auto"
    for name in ("cpu", "cuda", "cuda:1", "auto"):
        assert build_parser().parse_args(COMMANDS[command] + ["--device", name]).device == name


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("name", ["gpu", "cuda:x", "cuda:", "CPU", "mps"])
def test_unknown_device_names_are_usage_errors(command, name, capsys):
    code, err = run_cli(COMMANDS[command] + ["--device", name], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "unknown device" in err and "cuda:N" in err


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message where torch sees no GPU")
@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("name", ["cuda", "cuda:1"])
def test_cuda_asked_for_and_absent_is_one_line(command, name, capsys):
    code, err = run_cli(COMMANDS[command] + ["--device", name], capsys)
    assert code == 2, err
    assert err.count("\n") == 1, err
    assert f"device '{name}' asked for, but torch sees no CUDA GPU" in err
    assert "Traceback" not in err and "checkpoint" not in err


def test_cpu_and_auto_run(capsys):
    for name in ("cpu", "auto"):
        code, err = run_cli(COMMANDS["bench fk"] + ["--device", name, "--json"], capsys)
        assert code == 0, err


# The commands that train, evaluate or benchmark at scale also take --threads (torch's CPU threads).
THREADED = ("train", "evaluate", "evaluate baseline", "experiment", "demo", "bench fk", "bench representations",
            "bench train", "bench sample")


@pytest.mark.parametrize("command", THREADED)
def test_threads_below_one_are_one_line_before_any_file_is_read(command, capsys):
    before = torch.get_num_threads()
    try:
        code, err = run_cli(COMMANDS[command] + ["--threads", "0"], capsys)
    finally:
        torch.set_num_threads(before)
    assert code == 2, err
    assert err.count("\n") == 1 and "--threads must be at least 1" in err, err


@pytest.mark.parametrize("command", ("evaluate baseline", "experiment"))
def test_threads_are_set_before_the_work(command, capsys):
    before = torch.get_num_threads()
    try:
        code, err = run_cli(COMMANDS[command] + ["--threads", "1"], capsys)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    assert code == 2 and MISSING in err  # then the missing files are named, as without the option
