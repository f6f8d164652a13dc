"""Bring your own BVH data: index -> inspect -> train -> evaluate -> export on real Bandai-Namco and CMU files and
on generated two-person takes of the CMU tree (Z up, cm, 30 fps), checked against independent readings."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from byo_data import bandai_folder, cmu_folder
from scipy.spatial.transform import Rotation

from fixture_files import BANDAI_WALK, CMU_WALK
from kinpred.cli import main
from kinpred.data import load_windows
from kinpred.data.dataset import load_description
from kinpred.export import replay_motion_csv
from kinpred.skeleton.bvh import read_bvh, write_bvh
from kinpred.skeleton.fk import fk_positions
from kinpred.skeleton.reroot import Z_UP_TO_Y_UP
from kinpred.skeleton.skeleton import Motion
from kinpred.training.config import load_config, save_config

CMU_UNIT = 0.0254 / 0.45  # m per CMU unit


def tiny_config(tmp_path, name: str) -> str:
    """A CPU config at a test budget: one epoch on at most 32 windows."""
    config = load_config(Path(__file__).parents[1] / "configs" / "cpu" / f"{name}.toml")
    config = dataclasses.replace(config, data=dataclasses.replace(config.data, max_train_windows=32, max_val_windows=8),
                                 train=dataclasses.replace(config.train, epochs=1))
    return str(save_config(config, tmp_path / f"{name}.toml"))


def scipy_positions(path, scale: float) -> tuple[list[str], np.ndarray]:
    """Names and (F, J, 3) world positions by the replacing reading (position channels replace OFFSET), for
    files whose joints all have 3 or 6 channels in one order; meters."""
    names, parents, offsets, channels, stack, table = [], [], [], [], [], None
    lines = path.read_text().splitlines()
    for number, line in enumerate(lines):
        tokens = line.split()
        if tokens[:1] in (["ROOT"], ["JOINT"]):
            names.append(tokens[1])
            parents.append(stack[-1] if stack else -1)
        elif tokens[:1] == ["{"]:
            stack.append(len(names) - 1 if len(offsets) < len(names) else None)
        elif tokens[:1] == ["}"]:
            stack.pop()
        elif tokens[:1] == ["OFFSET"] and len(offsets) < len(names):
            offsets.append([float(v) for v in tokens[1:]])
        elif tokens[:1] == ["CHANNELS"]:
            channels.append(tokens[2:])
        elif tokens[:2] == ["Frame", "Time:"]:
            table = np.array([[float(v) for v in row.split()] for row in lines[number + 1:] if row.strip()])
    positions, rotations, column = np.zeros((len(table), len(names), 3)), [None] * len(names), 0
    for joint, joint_channels in enumerate(channels):
        values = table[:, column:column + len(joint_channels)]
        column += len(joint_channels)
        axes = "".join(c[0].upper() for c in joint_channels if c.endswith("rotation"))
        local = Rotation.from_euler(axes, values[:, [i for i, c in enumerate(joint_channels)
                                                     if c.endswith("rotation")]], degrees=True).as_matrix()
        place = ([i for i, c in enumerate(joint_channels) if c.endswith("position")])
        offset = values[:, place] * scale if place else np.broadcast_to(np.array(offsets[joint]) * scale, (len(table), 3))
        if parents[joint] < 0:
            positions[:, joint], rotations[joint] = offset, local
        else:
            parent = parents[joint]
            positions[:, joint] = positions[:, parent] + np.einsum("fij,fj->fi", rotations[parent], offset)
            rotations[joint] = rotations[parent] @ local
    return names, positions


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def bandai(tmp_path_factory):
    root = tmp_path_factory.mktemp("bandai")
    bandai_folder(root, count=10, frames=90)
    assert main(["index", str(root), "--agents", "1", "--unit", "cm"]) == 0
    return root


def test_bandai_windows_match_an_independent_reading(bandai):
    windows = load_windows(bandai, "train", progress=False)
    assert windows.roles == ("person",) and windows.joint_names[0] == "Hips" and len(windows.joint_names) == 21
    take = windows.takes[0]
    names, expected = scipy_positions(bandai / take.files[0], 0.01)
    # 30 -> 24 fps: protocol frame 4n is source frame 5n, where no interpolation happens.
    frames = np.arange(0, windows.protocol.frames_at_fps(take.frames, take.fps), 4)
    ours = windows.agents[0].positions[frames].numpy()
    np.testing.assert_allclose(ours, expected[frames // 4 * 5][:, [names.index(n) for n in windows.joint_names]],
                               atol=2e-5)


def test_bandai_index_inspect_train_evaluate_export(bandai, tmp_path, capsys):
    import pinocchio

    code, out, _ = run_cli(capsys, "inspect", bandai, "--json")
    info = json.loads(out)
    assert code == 0 and info["agents"] == ["person"] and info["pelvis"] == "Hips" and info["joints"] == 21
    assert 1.0 < info["size_m"] < 2.5 and info["splits"]["test"]["windows"] > 0
    run = tmp_path / "run"
    assert run_cli(capsys, "train", "--config", tiny_config(tmp_path, "idd_rot6d_fk"), "--data", bandai,
                   "--out", run, "--no-progress")[0] == 0
    assert run_cli(capsys, "evaluate", "--run", run, "--data", bandai, "--out", tmp_path / "eval.json")[0] == 0
    row = json.loads((tmp_path / "eval.json").read_text())
    assert list(row["mpjpe_mm"]) == ["person"]
    assert 1.0 < row["mpjpe_mm"]["person"]["avg"] < 1000.0  # plausible millimeters, not meters or 100x
    assert row["link_length_mm"]["person"]["mean_abs"] < 0.01  # an angle model keeps the links
    rows = {}
    for sampler in ("ddim", "ddpm"):
        assert run_cli(capsys, "evaluate", "--run", run, "--data", bandai, "--out", tmp_path / f"{sampler}.json",
                       "--sampler", sampler, "--steps", "3", "--samples", "2")[0] == 0
        rows[sampler] = json.loads((tmp_path / f"{sampler}.json").read_text())
        assert rows[sampler]["sampler"] == sampler and rows[sampler]["steps"] == 3
    assert row["sampler"] == "ddim"  # the run's own (configs/cpu: [sample] sampler = "ddim")
    assert rows["ddim"]["mpjpe_mm"]["person"]["avg"] != rows["ddpm"]["mpjpe_mm"]["person"]["avg"]
    code, out, _ = run_cli(capsys, "bench", "sample", "--run", run, "--steps", "2", "--threads", "1", "--json")
    assert code == 0 and json.loads(out)["latency_ms"]["ddim-2"] > 0.0  # one person: the run's agents, not a pair
    take = sorted(load_description(bandai / "dataset.toml").splits.test)[0]  # files in the root: group = take
    code, out, _ = run_cli(capsys, "export", "--run", run, "--data", bandai, "--take", take, "--out", tmp_path / "x")
    assert code == 0
    urdf = next((tmp_path / "x").glob("*.urdf"))
    model = pinocchio.buildModelFromUrdf(str(urdf), pinocchio.JointModelFreeFlyer())
    assert model.nq == 7 + 3 * 20


def test_a_unit_or_skeleton_mismatch_is_one_line_naming_the_file(tmp_path, capsys):
    root = tmp_path / "cmu"
    paths = cmu_folder(root, count=4, frames=200)
    assert run_cli(capsys, "index", root, "--agents", "1", "--unit", CMU_UNIT, "--split-by", "take")[0] == 0
    # One file written in meters among CMU-unit files: 18x too small.
    motion = read_bvh(paths[1], CMU_UNIT)
    write_bvh(paths[1], motion, unit="m")
    code, _, err = run_cli(capsys, "index", root)
    assert code == 2 and len(err.splitlines()) == 1 and paths[1].name in err and "unit" in err
    # Another skeleton among them.
    paths[1].write_text(BANDAI_WALK.read_text())
    code, _, err = run_cli(capsys, "index", root)
    assert code == 2 and len(err.splitlines()) == 1 and paths[1].name in err and "skeleton" in err


def z_up_cm_30fps(motion: Motion, shift: np.ndarray) -> Motion:
    """The motion as a Z-up recording at 30 fps, its root moved by ``shift`` (m, Y-up frame)."""
    kept = slice(None, None, 4)  # 120 -> 30 fps
    to_z_up = Z_UP_TO_Y_UP.T
    rotations = motion.local_rotations[kept].copy()
    rotations[:, 0] = to_z_up @ rotations[:, 0]
    root = motion.root_translation[kept] + motion.skeleton.offsets[0] + shift
    return Motion(motion.skeleton, root @ to_z_up.T - motion.skeleton.offsets[0], rotations, 30.0)


@pytest.fixture(scope="module")
def two_people(tmp_path_factory):
    """Generated two-person takes of the 31-joint CMU tree, Z up, cm, 30 fps: each take's second person is the
    first one, 1.5 m to the side and 0.5 s later."""
    root = tmp_path_factory.mktemp("two")
    motion = read_bvh(CMU_WALK, CMU_UNIT)
    originals = {}
    for k in range(4):
        start = 40 * k
        first = Motion(motion.skeleton, motion.root_translation[start:start + 600],
                       motion.local_rotations[start:start + 600], 120.0)
        second = Motion(motion.skeleton, motion.root_translation[start + 60:start + 660],
                        motion.local_rotations[start + 60:start + 660], 120.0)
        for role, person, shift in (("a", first, np.zeros(3)), ("b", second, np.array([1.5, 0.0, 0.0]))):
            write_bvh(root / f"take{k}_{role}.bvh", z_up_cm_30fps(person, shift), unit="cm")
            originals[(k, role)] = (person, shift)
    assert main(["index", str(root), "--agents", "2", "--unit", "cm", "--up", "z", "--split-by", "take",
                 "--roles", "leader,follower"]) == 0
    return root, originals


def test_z_up_takes_load_as_the_y_up_original(two_people):
    root, originals = two_people
    windows = load_windows(root, "train", progress=False)
    assert windows.roles == ("leader", "follower") and len(windows.joint_names) == 31
    take = windows.takes[0]
    k = int(take.take.removeprefix("take"))
    for agent, role in enumerate(("a", "b")):
        person, shift = originals[(k, role)]
        # The original at 30 fps, then the protocol's 30 -> 24 fps: exact at source frames 5n (= 120 fps 20n).
        source = torch.from_numpy(np.ascontiguousarray(person.local_rotations[::20]))
        expected = fk_positions(person.skeleton.parents, source, torch.from_numpy(person.skeleton.offsets),
                                torch.from_numpy(np.ascontiguousarray(person.root_translation[::20]))).numpy() + shift
        frames = torch.arange(len(expected)) * 4
        np.testing.assert_allclose(windows.agents[agent].positions[frames].numpy(), expected, atol=2e-5)


@pytest.mark.parametrize("config", ["idd_rot6d_fk", "tcd"])
def test_two_agents_of_another_skeleton_train_and_evaluate(two_people, tmp_path, capsys, config):
    root, _ = two_people
    run = tmp_path / config
    assert run_cli(capsys, "train", "--config", tiny_config(tmp_path, config), "--data", root, "--out", run,
                   "--no-progress")[0] == 0
    assert run_cli(capsys, "evaluate", "--run", run, "--data", root, "--out", tmp_path / "e.json")[0] == 0
    row = json.loads((tmp_path / "e.json").read_text())
    assert list(row["mpjpe_mm"]) == ["leader", "follower"]
    assert all(1.0 < row["mpjpe_mm"][agent]["avg"] < 1000.0 for agent in row["mpjpe_mm"])
    code, out, _ = run_cli(capsys, "predict", "--run", run, "--agent", root / "take0_a.bvh", "--agent",
                           root / "take0_b.bvh", "--at", "2.0", "--out", tmp_path / "p")
    assert code == 0 and (tmp_path / "p" / "leader.bvh").is_file() and (tmp_path / "p" / "follower.json").is_file()
    # export --prediction follows the run's roles and reads the sources as its data were read (Z up, cm).
    code, out, _ = run_cli(capsys, "export", "--prediction", tmp_path / "p", "--out", tmp_path / "x", "--limits",
                           "wide")
    assert code == 0 and "LEADER" in out and "FOLLOWER" in out
    for role, source in (("leader", "take0_a"), ("follower", "take0_b")):
        (sidecar_path,) = (tmp_path / "x").glob(f"{source}_{role}_*[!y].json")  # not the .trajectory.json
        sidecar = json.loads(sidecar_path.read_text())
        assert sidecar["role"] == role and sidecar["observed_frames"] == 24 and sidecar["validation"]["replay_consistent"]
        stem = sidecar_path.with_suffix("")
        replayed = replay_motion_csv(stem.with_suffix(".urdf"), stem.with_suffix(".motion.csv"))
        # Observed frames 1.0 s + k/24 s: source frames 30 + 1.25 k at 30 fps, exact where k is a multiple of 4.
        names, expected = scipy_positions(root / f"{source}.bvh", 0.01)
        expected = expected[30:60:5] @ Z_UP_TO_Y_UP.T
        order = [names.index(name) for name in sidecar["joint_names"]]
        np.testing.assert_allclose(replayed[:24:4], expected[:, order], atol=1e-4)
        if not sidecar["fitted"]:  # an angle model: pinocchio reproduces the predicted positions
            document = json.loads((tmp_path / "p" / f"{role}.json").read_text())
            np.testing.assert_allclose(replayed[24:], document["positions"], atol=1e-5)
