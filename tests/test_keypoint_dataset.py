"""A two-person keypoint dataset of a skeleton kinpred has never seen (34 keypoints, 30 Hz, Z up, mm, noise and
dropouts), written here in the documented CSV format, through index -> inspect -> train (IDD positions, IDD 6D +
FK, TCD, siMLPe; one tiny epoch each) -> evaluate -> export, checked against the generator's own facts: its link
lengths, its dropouts, the noise it added, and MPJPE and fit residuals computed here with numpy."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from keypoint_builders import NAMES, write_two_person_dataset, z_up_to_y_up

from kinpred.cli import main
from kinpred.data import load_windows
from kinpred.training.config import load_config, save_config

ROLES = ("leader", "follower")
AGENT_OF = {"leader": "a", "follower": "b"}
NOISY_TAKE = 2  # agent b of take2 is recorded with 8 mm noise per coordinate: above the 10 mm p95 tolerance


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def tiny_config(tmp_path: Path, name: str) -> str:
    """A CPU config at a test budget: one epoch on at most 32 windows."""
    config = load_config(Path(__file__).parents[1] / "configs" / "cpu" / f"{name}.toml")
    config = dataclasses.replace(config, data=dataclasses.replace(config.data, max_train_windows=32, max_val_windows=8),
                                 train=dataclasses.replace(config.train, epochs=1))
    return str(save_config(config, tmp_path / f"{name}.toml"))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("keypoints")
    info = write_two_person_dataset(root / "data", noisy_take=NOISY_TAKE)
    skeleton = root / "skeleton.toml"
    skeleton.write_text(info["skeleton"])
    assert main(["index", str(root / "data"), "--agents", "2", "--skeleton", str(skeleton), "--split-by", "take",
                 "--roles", ",".join(ROLES)]) == 0
    return root / "data", info


def _run_frames(source_frames: int) -> int:
    """Frames at the protocol's 24 fps of a run of ``source_frames`` at 30 fps (times 0, 1/24, ... within it)."""
    return (source_frames - 1) * 24 // 30 + 1


def test_index_and_inspect_report_the_generators_gaps_and_noise(dataset, capsys):
    root, info = dataset
    assert run_cli(capsys, "index", root)[0] == 0  # the drafted description and manifest check
    code, out, _ = run_cli(capsys, "inspect", root, "--json")
    summary = json.loads(out)
    assert code == 0 and summary["agents"] == list(ROLES) and summary["joints"] == 34 and summary["takes"] == 6
    gap = info["b_gap"][1] - info["b_gap"][0]
    for name, report in summary["fits"].items():
        leader, follower = report["agents"]["leader"], report["agents"]["follower"]
        # Agent a: one 4-frame wrist dropout, filled. Agent b: all 34 joints gone for 12 frames (0.4 s), not filled.
        assert (leader["gaps"]["missing_samples"], leader["gaps"]["filled_gaps"], leader["valid_frames"]) == (
            4, 1, info["frames"])
        assert (follower["gaps"]["missing_samples"], follower["gaps"]["long_gaps"], follower["valid_frames"]) == (
            gap * 34, 34, info["frames"] - gap)
        assert report["kept_frames"] == info["frames"] - gap  # the frames where both agents are valid
        # A rigid fit to noise of s per coordinate leaves at most the noise's own mean distance, s * sqrt(8/pi).
        for agent, fit in report["agents"].items():
            noise = 8.0 if (name, agent) == (f"take{NOISY_TAKE}", "follower") else 2.0
            assert 0.5 * noise < fit["mean_mm"] < noise * np.sqrt(8 / np.pi)
            assert fit["flagged"] == (noise == 8.0)
    assert summary["flagged_takes"] == [f"take{NOISY_TAKE}"]
    code, out, _ = run_cli(capsys, "inspect", root)
    assert f"take take{NOISY_TAKE} follower: fit residual p95" in out and "FLAGGED" in out


def test_windows_hold_the_recorded_positions_and_a_fit_with_the_true_link_lengths(dataset):
    root, info = dataset
    windows = load_windows(root, "test", progress=False)
    (take,) = windows.takes
    k = int(take.take.removeprefix("take"))
    order = [NAMES.index(name) for name in windows.joint_names]
    start, stop = info["b_gap"]
    # Kept runs: source frames [0, start) and [stop, F). 30 -> 24 fps: protocol frame 4n of a run is its
    # source frame 5n, where nothing is interpolated.
    first, second = _run_frames(start), _run_frames(info["frames"] - stop)
    assert len(windows.agents[0].positions) == first + second
    steps = [np.arange(0, first, 4), np.arange(0, second, 4)]
    frames = np.concatenate([steps[0], first + steps[1]])
    source = np.concatenate([steps[0] // 4 * 5, stop + steps[1] // 4 * 5])
    for agent, role in zip(windows.agents, ROLES):
        written = z_up_to_y_up(info["written"][k, AGENT_OF[role]][source][:, order]) / 1000
        recorded = agent.recorded[frames].double().numpy()
        finite = np.isfinite(written)
        np.testing.assert_allclose(recorded[finite], written[finite], atol=1e-6)
        # One skeleton per agent: median link lengths within 1.5 mm of the generator's (2 mm noise).
        offsets = info["offsets"][AGENT_OF[role]][order]
        lengths = np.linalg.norm(agent.offsets[0].double().numpy(), axis=-1)[1:]
        np.testing.assert_allclose(lengths, np.linalg.norm(offsets, axis=-1)[1:], atol=1.5e-3)
        # The fitted motion is nearer the noise-free truth than the recording is.
        truth = z_up_to_y_up(info["truth"][k, AGENT_OF[role]][source][:, order])
        fit_error = np.linalg.norm(agent.positions[frames].double().numpy() - truth, axis=-1)[:, 1:]
        noise_error = np.linalg.norm(np.where(finite, written, truth) - truth, axis=-1)[:, 1:]
        assert fit_error.mean() < noise_error.mean()


def _pelvis_aligned_mm(predicted: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(..., F) mean over non-pelvis joints of the distance after moving both pelvises to the origin, mm."""
    aligned = lambda p: p - p[..., :1, :]
    return np.linalg.norm(aligned(predicted) - aligned(target), axis=-1)[..., 1:].mean(axis=-1) * 1000


def test_train_evaluate_export_every_model_against_the_recorded_positions(dataset, tmp_path, capsys):
    import pinocchio

    root, info = dataset
    windows = load_windows(root, "test", progress=False)
    observed = windows.protocol.observed
    states, recorded = windows.get(np.arange(len(windows))), windows.recorded(np.arange(len(windows)))
    # Zero-Vel by hand: the last observed (fitted) pose held, scored against the recorded future.
    assert run_cli(capsys, "evaluate", "--baseline", "zero_vel", "--data", root, "--out", tmp_path / "zv.json")[0] == 0
    row = json.loads((tmp_path / "zv.json").read_text())
    for state, positions, role in zip(states, recorded, ROLES):
        held = np.repeat(state.positions[:, observed - 1:observed].double().numpy(), windows.protocol.future, axis=1)
        expected = _pelvis_aligned_mm(held, positions[:, observed:].double().numpy()).mean()
        assert row["mpjpe_mm"][role]["avg"] == pytest.approx(expected, abs=1e-3)
        residual = _pelvis_aligned_mm(state.positions[:, observed:].double().numpy(),
                                      positions[:, observed:].double().numpy()).mean()
        assert row["fit_residual_mm"][role]["avg"] == pytest.approx(residual, abs=1e-3)
        assert 1.0 < residual < 2.0 * np.sqrt(8 / np.pi)  # at most the 2 mm noise's mean distance
    for name in ("idd_position", "idd_rot6d_fk", "tcd", "simlpe"):
        run = tmp_path / name
        assert run_cli(capsys, "train", "--config", tiny_config(tmp_path, name), "--data", root, "--out", run,
                       "--no-progress", "--threads", "1")[0] == 0
        code, out, _ = run_cli(capsys, "evaluate", "--run", run, "--data", root, "--out", tmp_path / f"{name}.json")
        row = json.loads((tmp_path / f"{name}.json").read_text())
        assert code == 0 and "fit residual" in out and list(row["mpjpe_mm"]) == list(ROLES)
        assert all(1.0 < row["mpjpe_mm"][role]["avg"] < 2000.0 for role in ROLES)
        assert all(row["fit_residual_mm"][role]["avg"] == pytest.approx(
            json.loads((tmp_path / "zv.json").read_text())["fit_residual_mm"][role]["avg"]) for role in ROLES)
        if name == "idd_rot6d_fk":  # an angle model keeps the fitted links
            assert all(row["link_length_mm"][role]["mean_abs_vs_calibrated"] < 0.01 for role in ROLES)
            assert all(row["link_length_mm"][role]["mean_abs"] < 0.01 for role in ROLES)
    code, out, _ = run_cli(capsys, "export", "--run", tmp_path / "idd_rot6d_fk", "--data", root,
                           "--take", windows.takes[0].take, "--out", tmp_path / "export")
    urdfs = sorted((tmp_path / "export").glob("*.urdf"))
    assert code == 0 and len(urdfs) == 2
    for urdf, role in zip(urdfs, sorted(ROLES)):
        model = pinocchio.buildModelFromUrdf(str(urdf), pinocchio.JointModelFreeFlyer())
        assert model.nq == 7 + 3 * 33
        # The URDF's links are the subject's fitted ones: their lengths sum to the generator's within 33 x 1.5 mm.
        placed = sum(np.linalg.norm(placement.translation) for placement in model.jointPlacements)
        true_total = np.linalg.norm(info["offsets"][AGENT_OF[role]], axis=-1).sum()
        assert placed == pytest.approx(true_total, abs=33 * 1.5e-3)


def test_a_bad_position_file_is_one_line_naming_it(dataset, tmp_path, capsys):
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(dataset[0], root, ignore=shutil.ignore_patterns(".kinpred_cache"))
    bad = root / "take3_b.csv"
    rows = bad.read_text().splitlines()
    bad.write_text("\n".join(rows[:5] + [rows[5] + ",1.0"] + rows[6:]) + "\n")  # a ragged row
    code, _, err = run_cli(capsys, "index", root)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "take3_b.csv" in err and ":6" in err


def test_a_subject_column_gives_every_take_of_a_subject_one_skeleton(dataset, tmp_path):
    import shutil

    root = tmp_path / "subjects"
    shutil.copytree(dataset[0], root, ignore=shutil.ignore_patterns(".kinpred_cache"))
    info = dataset[1]
    # Every take's leader is the generator's subject "a", its follower subject "b".
    rows = (root / "manifest.csv").read_text().splitlines()
    (root / "manifest.csv").write_text("\n".join([rows[0] + ",leader_id,follower_id"]
                                                 + [row + ",a,b" for row in rows[1:]]) + "\n")
    text = (root / "dataset.toml").read_text()
    for role in ROLES:
        text = text.replace(f'column = "{role}_file"\n', f'column = "{role}_file"\nsubject = "{role}_id"\n')
    (root / "dataset.toml").write_text(text)
    assert main(["index", str(root)]) == 0
    test, val = load_windows(root, "test", progress=False), load_windows(root, "val", progress=False)
    order = [NAMES.index(name) for name in test.joint_names]
    for agent, role in enumerate(ROLES):
        offsets = test.agents[agent].offsets[0].double().numpy()
        np.testing.assert_array_equal(offsets, val.agents[agent].offsets[0].double().numpy())
        # The median over six takes' frames: nearer the generator's lengths than one take's 1.5 mm.
        lengths = np.linalg.norm(info["offsets"][AGENT_OF[role]][order], axis=-1)[1:]
        np.testing.assert_allclose(np.linalg.norm(offsets, axis=-1)[1:], lengths, atol=0.75e-3)
    # Without the column each take's own frames give slightly different lengths.
    test, val = (load_windows(dataset[0], split, progress=False).agents[0].offsets[0] for split in ("test", "val"))
    assert not np.array_equal(test.numpy(), val.numpy())


def test_the_kept_frames_are_where_every_agent_is_valid():
    from kinpred.data.keypoint_dataset import common_segments

    assert common_segments([[(0, 10), (20, 30)], [(5, 25)]]) == [(5, 10), (20, 25)]
    assert common_segments([[(0, 10)], [(10, 20)]]) == []  # touching, not overlapping
    assert common_segments([[(0, 100)], [(0, 40), (60, 100)], [(30, 70)]]) == [(30, 40), (60, 70)]


@pytest.mark.parametrize("change, key", [
    (lambda t: t.replace("[fit]\n", "[fit]\nwobble = 1\n"), "fit.wobble"),
    (lambda t: t.replace("tolerance_mm = 10.0", "tolerance_mm = -1"), "fit.tolerance_mm"),
    (lambda t: t.replace('[skeleton]\n', '[skeleton]\nunit = "cm"\n'), "skeleton.unit"),
    (lambda t: t.replace('"rtoe" = "rankle"', '"rtoe" = "rtoe"'), "skeleton.parents.rtoe"),
    (lambda t: t.replace('unit = "mm"', "unit = 0.001"), "unit"),
])
def test_a_bad_keypoint_description_is_one_line_naming_the_key(dataset, tmp_path, capsys, change, key):
    import shutil

    root = tmp_path / "bad"
    shutil.copytree(dataset[0], root, ignore=shutil.ignore_patterns(".kinpred_cache", "*.csv"))
    shutil.copy(dataset[0] / "manifest.csv", root)
    description = root / "dataset.toml"
    description.write_text(change(description.read_text()))
    code, _, err = run_cli(capsys, "inspect", root)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "dataset.toml" in err and key in err


def test_stranger_partners_carry_their_recorded_positions_along(dataset):
    root, _ = dataset
    windows = load_windows(root, "test", progress=False)
    every = np.arange(len(windows))
    strangers = windows.with_stranger_partners()
    others = strangers.stranger_windows(every).numpy()
    fitted, recorded = windows.get(every), windows.recorded(every)
    moved_fitted, moved_recorded = strangers.get(every), strangers.recorded(every)
    assert np.array_equal(moved_recorded[0].numpy(), recorded[0].numpy(), equal_nan=True)   # the first agent's own
    # one rigid move per window takes the stranger's fit and its recording alike: every recorded sample keeps its
    # distance to every fitted joint of the same frame
    def distances(fit, rec):
        return np.linalg.norm(rec.double().numpy()[:, :, :, None] - fit.double().numpy()[:, :, None], axis=-1)
    np.testing.assert_allclose(distances(moved_fitted[1].positions, moved_recorded[1]),
                               distances(fitted[1].positions[others], recorded[1][others]), atol=1e-5)
    assert not np.allclose(np.nan_to_num(moved_recorded[1].numpy()), np.nan_to_num(recorded[1][others].numpy()))
