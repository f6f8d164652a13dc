"""``kinpred experiment`` on datasets other than HHI-Assist: a two-person keypoint dataset with the roles giver and
taker, and a one-person BVH dataset. The report names their roles (never CG/CR), shows no paper figures, links
only files that exist, and its Zero-Vel and fit-residual cells match numpy computations on the same windows."""

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
from byo_data import bandai_folder
from keypoint_builders import write_two_person_dataset

from kinpred.cli import main
from kinpred.data import load_windows
from kinpred.training.config import load_config, save_config

PLAN = """
name = "roles"
max_eval_windows = 100000
max_val_windows = 8
animate = "IDD 6D"
[[entries]]
name = "Zero-Vel"
baseline = "zero_vel"
paper = "Zero-Vel"
samples = 2
[[entries]]
name = "Const-Vel"
baseline = "const_vel"
paper = "Const-Vel"
[[entries]]
name = "IDD 6D"
config = "idd.toml"
paper = "IDD"
"""


pytestmark = pytest.mark.usefixtures("one_thread")


def write_plan(folder: Path) -> Path:
    """The plan above with a tiny IDD 6D + FK run (one epoch on at most 32 windows)."""
    config = load_config(Path(__file__).parents[1] / "configs" / "cpu" / "idd_rot6d_fk.toml")
    config = dataclasses.replace(config, data=dataclasses.replace(config.data, max_train_windows=32, max_val_windows=8),
                                 train=dataclasses.replace(config.train, epochs=1))
    save_config(config, folder / "idd.toml")
    (folder / "plan.toml").write_text(PLAN)
    return folder / "plan.toml"


def run_experiment(data: Path, out: Path) -> str:
    assert main(["experiment", "--plan", str(write_plan(out.parent)), "--data", str(data), "--out", str(out),
                 "--device", "cpu"]) == 0
    return (out / "report.md").read_text()


def table(report: str, heading: str) -> list[dict[str, str]]:
    """The first markdown table after the heading (or bold paragraph) that starts with ``heading``."""
    lines = report[report.index(heading):].splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("|"))
    block = []
    for line in lines[first:]:
        if not line.startswith("|"):
            break
        block.append([cell.strip() for cell in line.strip("|").split("|")])
    header, _, *rows = block
    return [dict(zip(header, row)) for row in rows]


def pelvis_aligned_mm(predicted: np.ndarray, target: np.ndarray) -> float:
    """Mean over windows, frames and non-pelvis joints of the distance after moving both pelvises to the origin."""
    aligned = lambda p: p - p[..., :1, :]  # noqa: E731
    return float(np.linalg.norm(aligned(predicted) - aligned(target), axis=-1)[..., 1:].mean() * 1000)


def zero_vel_and_fit_mm(data: Path) -> dict[str, tuple[float, float | None]]:
    """Per role, numpy: Zero-Vel's average MPJPE on every test window (the last observed pose held, against the
    recorded positions where the data are position files) and the fitted motion's own (None for BVH data)."""
    windows = load_windows(data, "test", progress=False)
    everything = np.arange(len(windows))
    states, recorded = windows.get(everything), windows.recorded(everything)
    observed = windows.protocol.observed
    out = {}
    for k, (role, state) in enumerate(zip(windows.roles, states)):
        positions = state.positions.double().numpy()
        target = positions if recorded is None else recorded[k].double().numpy()
        held = np.repeat(positions[:, observed - 1:observed], windows.protocol.future, axis=1)
        fit = None if recorded is None else pelvis_aligned_mm(positions[:, observed:], target[:, observed:])
        out[role] = (pelvis_aligned_mm(held, target[:, observed:]), fit)
    return out


def check_names_links_and_labels(report: str, out: Path, roles: tuple[str, ...]) -> None:
    """The report's roles are the dataset's, no paper figure or CG/CR is in it, and each link is a file."""
    assert not re.search(r"\bC[GR]\b", report) and "paper, real HHI-Assist" not in report
    assert "Table III" not in report and "synthetic" not in report
    header = list(table(report, "## MPJPE (mm)")[0])
    assert header == ["model", "source"] + [f"{role} {k}" for role in roles
                                            for k in ("85", "330", "580", "750", "1000", "avg")]
    links = re.findall(r"\]\(([^)]+)\)", report)
    assert {Path(link).name for link in links} == {"mpjpe_vs_horizon.png", "link_length_traces.png", "window.gif"}
    assert all((out / link).stat().st_size > 1000 for link in links)


@pytest.fixture(scope="module")
def keypoints(tmp_path_factory):
    root = tmp_path_factory.mktemp("keypoints")
    info = write_two_person_dataset(root / "data", takes=4, seconds=6.0)
    (root / "skeleton.toml").write_text(info["skeleton"])
    assert main(["index", str(root / "data"), "--agents", "2", "--skeleton", str(root / "skeleton.toml"),
                 "--split-by", "take", "--roles", "giver,taker"]) == 0
    return root / "data"


def test_experiment_on_a_keypoint_dataset_of_two_people_named_giver_and_taker(keypoints, tmp_path):
    out = tmp_path / "out"
    report = run_experiment(keypoints, out)
    check_names_links_and_labels(report, out, ("giver", "taker"))
    expected = zero_vel_and_fit_mm(keypoints)
    zero_vel = next(row for row in table(report, "## MPJPE (mm)") if row["model"] == "Zero-Vel")
    (fit,) = table(report, "**Fit residual, not prediction error.**")
    assert fit["windows of"] == "Zero-Vel, Const-Vel, IDD 6D" and fit["source"] == "fit residual"
    for role, (held_mm, fit_mm) in expected.items():
        assert float(zero_vel[f"{role} avg"]) == pytest.approx(held_mm, abs=0.051)
        assert float(fit[f"{role} avg"]) == pytest.approx(fit_mm, abs=0.051)
    assert 1.0 < fit_mm < 4.0 < held_mm  # the 2 mm noise's fit, well below any prediction error
    (interaction,) = [line for line in report.splitlines() if line.startswith("## Interaction")]
    assert "this run, data" in interaction and "taker−giver pelvis avg" in report
    assert "a hand of giver" in report  # the first role's hands count for contact
    rows = json.loads((out / "results.json").read_text())
    assert [list(row["mpjpe_mm"]) for row in rows] == [["giver", "taker"]] * 3


def test_experiment_on_a_one_person_bvh_dataset(tmp_path):
    data = tmp_path / "solo"
    bandai_folder(data, count=10, frames=90)
    assert main(["index", str(data), "--agents", "1", "--unit", "cm"]) == 0
    out = tmp_path / "out"
    report = run_experiment(data, out)
    check_names_links_and_labels(report, out, ("person",))
    ((held_mm, fit_mm),) = zero_vel_and_fit_mm(data).values()
    zero_vel = next(row for row in table(report, "## MPJPE (mm)") if row["model"] == "Zero-Vel")
    assert zero_vel["source"] == "this run, solo" and float(zero_vel["person avg"]) == pytest.approx(held_mm, abs=0.051)
    assert fit_mm is None and "fit residual" not in report.lower() and "## Interaction" not in report
    assert "person mean abs Δ" in report  # the positions-vs-angles table of the learned row
    assert "The plan sets for every run config: data.max_val_windows = 8." in report
