"""Trainer: resume equivalence, NaN guard, atomic checkpoints, and a train + predict round trip."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import pytest
import torch

from kinpred.data.dataset import HHI_ASSIST
from kinpred.data.protocol import Protocol
from kinpred.data.windows import StackedFrames, WindowSet
from kinpred.errors import KinpredError
from kinpred.models import IDDConfig
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.hhi import HHI_CHANNEL_ORDER, HHI_JOINT_NAMES, HHI_PARENTS
from kinpred.skeleton.rotations import rotvec_to_rotmat
from kinpred.training import (CHECKPOINT_NAME, DataConfig, RepresentationConfig, RunConfig, TrainConfig,
                              TrainingDiverged, load_checkpoint, load_run, save_checkpoint)
from kinpred.training.trainer import train_on_windows

REPO = Path(__file__).resolve().parents[1]

PROTOCOL = Protocol(observed=6, future=6, stride=2)


def smooth_windows(takes: int = 2, frames: int = 40, seed: int = 0) -> WindowSet:
    """A WindowSet of two agents whose joints swing sinusoidally (positions by FK), for trainer tests that
    exercise the loop, not the data pipeline."""
    generator = torch.Generator().manual_seed(seed)
    joints = len(HHI_PARENTS)
    fk = ForwardKinematics(HHI_PARENTS)
    time = torch.arange(takes * frames, dtype=torch.float32)[:, None, None]
    agents = []
    for agent in range(2):
        amplitude = 0.3 * torch.rand(1, joints, 3, generator=generator)
        phase = 6.3 * torch.rand(1, joints, 3, generator=generator)
        rotations = rotvec_to_rotmat(amplitude * torch.sin(0.15 * time + phase))
        offsets = 0.1 + 0.1 * torch.rand(takes, joints, 3, generator=generator)
        translation = torch.stack([0.01 * time[:, 0, 0] + agent, torch.full_like(time[:, 0, 0], 0.9),
                                   torch.zeros_like(time[:, 0, 0])], dim=-1)
        per_frame_offsets = offsets.repeat_interleave(frames, dim=0)
        positions = fk.positions(rotations, per_frame_offsets, translation)
        agents.append(StackedFrames(translation, rotations, positions, offsets))
    starts = PROTOCOL.window_starts(frames)
    window_take = torch.arange(takes).repeat_interleave(len(starts))
    window_start = torch.tensor(starts).repeat(takes)
    return WindowSet([], PROTOCOL, HHI_PARENTS, torch.arange(takes) * frames, window_take, window_start,
                     tuple(agents), HHI_JOINT_NAMES, (HHI_CHANNEL_ORDER,) * joints, HHI_ASSIST)


def tiny_config(**train) -> RunConfig:
    model = IDDConfig(blocks=1, channels=16, heads=2, ff=16, step_embedding=16, frame_embedding=16,
                      feature_embedding=4, dct_coefficients=8, steps=10)
    return RunConfig(name="tiny", seed=3,
                     data=DataConfig(observed=6, future=6, stride=2, delay_s=0.125, max_val_windows=8),
                     model_name="idd", model=model,
                     train=TrainConfig(**{"epochs": 2, "batch_size": 8, **train}),
                     sample=dataclasses.replace(RunConfig().sample, steps=3))


class _KilledAfterCheckpoint(Exception):
    """Stands in for the process being killed right after a checkpoint was written."""


def _kill_after_first_checkpoint(monkeypatch):
    import kinpred.training.trainer as trainer

    def save_then_die(path, state):
        save_checkpoint(path, state)
        raise _KilledAfterCheckpoint

    monkeypatch.setattr(trainer, "save_checkpoint", save_then_die)


@pytest.mark.parametrize("ema_decay, mirror", [(0.0, 0.0), (0.9, 0.0), (0.0, 0.5)])
def test_resume_continues_exactly_like_an_uninterrupted_run(tmp_path, monkeypatch, ema_decay, mirror):
    windows = smooth_windows()
    config = tiny_config(ema_decay=ema_decay, mirror=mirror)
    straight = train_on_windows(config, windows, windows, tmp_path / "straight", device="cpu", progress=False)
    with monkeypatch.context() as patch:
        _kill_after_first_checkpoint(patch)
        with pytest.raises(_KilledAfterCheckpoint):
            train_on_windows(config, windows, windows, tmp_path / "resumed", device="cpu", progress=False)
    after_first_epoch = load_checkpoint(tmp_path / "resumed" / CHECKPOINT_NAME)
    assert after_first_epoch["epoch"] == 1
    resumed = train_on_windows(config, windows, windows, tmp_path / "resumed", device="cpu", resume=True,
                               progress=False)
    a = load_checkpoint(straight / CHECKPOINT_NAME)
    b = load_checkpoint(resumed / CHECKPOINT_NAME)
    assert a["epoch"] == b["epoch"] == 2 and a["step"] == b["step"] == 8
    kept = ("model",) if not ema_decay else ("model", "training_model")   # with EMA: the average, its own
    for weights in kept:
        assert a[weights].keys() == b[weights].keys()
        for name in a[weights]:
            assert torch.equal(a[weights][name], b[weights][name]), (weights, name)
    if ema_decay:
        assert any(not torch.equal(b["model"][name], b["training_model"][name]) for name in b["model"])
    # The second epoch moved the weights: the equality is not that of two runs that stopped learning.
    assert any(not torch.equal(after_first_epoch["model"][name], b["model"][name]) for name in b["model"])
    with (resumed / "log.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert [int(row["epoch"]) for row in rows] == [1, 2]


def test_resume_refuses_a_changed_config_and_fresh_run_refuses_existing_checkpoint(tmp_path):
    windows = smooth_windows()
    run = train_on_windows(tiny_config(epochs=1), windows, None, tmp_path / "run", device="cpu", progress=False)
    with pytest.raises(KinpredError, match="already has a checkpoint"):
        train_on_windows(tiny_config(epochs=1), windows, None, run, device="cpu", progress=False)
    with pytest.raises(KinpredError, match="config differs"):
        train_on_windows(tiny_config(epochs=1, lr=5e-4), windows, None, run, device="cpu", resume=True,
                         progress=False)


def test_nan_loss_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    from kinpred.models.idd import IDD

    original = IDD.training_step
    calls = []

    def poisoned(self, window, mask):
        output = original(self, window, mask)
        calls.append(1)
        if len(calls) > 5:  # epoch 1 has 4 steps; the second step of epoch 2 goes NaN
            output.losses["diffusion"] = output.losses["diffusion"] * math.nan
        return output

    monkeypatch.setattr(IDD, "training_step", poisoned)
    windows = smooth_windows()
    with pytest.raises(TrainingDiverged, match=r"diverged at epoch 2, step 6.*after epoch 1\) is kept"):
        train_on_windows(tiny_config(), windows, None, tmp_path / "run", device="cpu", progress=False)
    state = load_checkpoint(tmp_path / "run" / CHECKPOINT_NAME)
    assert state["epoch"] == 1 and state["step"] == 4
    assert all(bool(torch.isfinite(v).all()) for v in state["model"].values())
    load_run(tmp_path / "run")  # still a usable run


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    import kinpred.training.checkpoint as checkpoint

    path = tmp_path / CHECKPOINT_NAME
    save_checkpoint(path, {"weights": torch.arange(3.0)})
    real_save = torch.save

    def crash_mid_write(obj, file):
        real_save({"weights": torch.arange(1000.0)}, file)
        file.truncate(file.tell() // 2)  # half a file on disk, then the "power cut"
        raise OSError("simulated crash while writing")

    monkeypatch.setattr(checkpoint.torch, "save", crash_mid_write)
    with pytest.raises(OSError, match="simulated crash"):
        save_checkpoint(path, {"weights": torch.arange(1000.0)})
    monkeypatch.undo()
    assert torch.equal(load_checkpoint(path)["weights"], torch.arange(3.0))
    assert sorted(p.name for p in tmp_path.iterdir()) == [CHECKPOINT_NAME]


def test_truncated_checkpoint_is_a_clear_error(tmp_path):
    path = tmp_path / CHECKPOINT_NAME
    save_checkpoint(path, {"weights": torch.arange(1000.0)})
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(KinpredError, match="not a readable kinpred checkpoint"):
        load_checkpoint(path)
    with pytest.raises(KinpredError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from kinpred.data.synth import generate_dataset

    root = tmp_path_factory.mktemp("tiny")
    generate_dataset(root, "tiny", progress=False)
    return root


TINY_RUN = """
name = "tiny_rot6d"
[data]
max_train_windows = 16
max_val_windows = 4
[representation]
name = "rot6d"
[model]
name = "idd"
blocks = 1
channels = 16
heads = 2
ff = 16
step_embedding = 16
frame_embedding = 16
feature_embedding = 4
[losses]
fk_position = 1.0
[train]
epochs = 1
batch_size = 8
[sample]
steps = 2
"""


def test_train_and_predict_through_the_cli(tiny_dataset, tmp_path, capsys):
    import json

    from kinpred.cli import main
    from kinpred.data.manifest import read_manifest
    from kinpred.evaluation.metrics import link_lengths
    from kinpred.skeleton.bvh import read_bvh

    config = tmp_path / "tiny.toml"
    config.write_text(TINY_RUN)
    run = tmp_path / "run"
    assert main(["train", "--config", str(config), "--data", str(tiny_dataset), "--out", str(run),
                 "--device", "cpu", "--no-progress"]) == 0
    with (run / "log.csv").open() as file:
        row = next(csv.DictReader(file))
    assert {"diffusion", "fk_position", "loss", "val_loss", "val_mpjpe_cg_mm", "val_mpjpe_cr_mm"} <= set(row)
    assert math.isfinite(float(row["val_mpjpe_cg_mm"]))

    take = next(t for t in read_manifest(tiny_dataset / "manifest.csv") if t.pair == "GR-JW")
    cg_file, cr_file = tiny_dataset / take.cg_file, tiny_dataset / take.cr_file
    out = tmp_path / "prediction"
    assert main(["predict", "--run", str(run), "--cg", str(cg_file), "--cr", str(cr_file), "--at", "2.0",
                 "--out", str(out)]) == 0
    for role, source in (("cg", cg_file), ("cr", cr_file)):
        predicted, recorded = read_bvh(out / f"{role}.bvh"), read_bvh(source)
        assert predicted.num_frames == 24 and predicted.fps == 24.0
        assert predicted.skeleton.names == recorded.skeleton.names
        sidecar = json.loads((out / f"{role}.json").read_text())
        assert sidecar["start_s"] == 2.0 and sidecar["fitted"] is False and sidecar["bvh"] == f"{role}.bvh"
        # An angle model keeps the subject's bones: every predicted link has the recorded subject's length.
        positions = torch.tensor(sidecar["positions"], dtype=torch.float64)
        lengths = link_lengths(positions, recorded.skeleton.parents)
        expected = torch.from_numpy(recorded.skeleton.link_lengths())
        assert torch.allclose(lengths, expected.expand_as(lengths), atol=1e-5)
    assert "stranger" not in capsys.readouterr().err
    assert main(["predict", "--run", str(run), "--cg", str(cg_file), "--cr", str(cr_file), "--at", "0.5",
                 "--out", str(out)]) == 2
    assert "--at must be between 1 s" in capsys.readouterr().err
    # the note is for runs trained with stranger partners only: it was not printed above
    strangers_config, strangers = tmp_path / "strangers.toml", tmp_path / "strangers"
    strangers_config.write_text(TINY_RUN.replace("[data]\n", '[data]\npartners = "strangers"\n'))
    assert main(["train", "--config", str(strangers_config), "--data", str(tiny_dataset), "--out", str(strangers),
                 "--device", "cpu", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["predict", "--run", str(strangers), "--cg", str(cg_file), "--cr", str(cr_file), "--at", "2.0",
                 "--out", str(tmp_path / "strangers_prediction")]) == 0
    assert "note: run tiny_rot6d was trained with stranger partners" in capsys.readouterr().err


def test_baseline_runs_hold_and_extrapolate_world_positions():
    from kinpred.training import baseline_run

    windows = smooth_windows()
    cg, cr = windows.get(torch.arange(len(windows)))
    observed = PROTOCOL.observed
    steps = torch.arange(1, PROTOCOL.future + 1, dtype=torch.float64)[None, :, None, None]
    for state, future in zip((cg, cr), baseline_run("zero_vel", PROTOCOL).predict(cg, cr)):
        last = state.positions[:, observed - 1:observed].double()
        assert future.positions.shape == (len(windows), PROTOCOL.future, len(HHI_PARENTS), 3)
        assert torch.allclose(future.positions.double(), last.expand_as(future.positions), atol=1e-5)
    for state, future in zip((cg, cr), baseline_run("const_vel", PROTOCOL).predict(cg, cr)):
        last = state.positions[:, observed - 1:observed].double()
        velocity = last - state.positions[:, observed - 2:observed - 1].double()
        assert torch.allclose(future.positions.double(), last + steps * velocity, atol=1e-4)


@pytest.fixture(scope="module", params=["one", "per_agent"])
def one_epoch_run(tmp_path_factory, request):
    """A tiny IDD trained for one epoch under delayed coupling (delay_s 0.125 s = 3 frames): one network, or one
    per target agent."""
    config = tiny_config(epochs=1)
    config = dataclasses.replace(config, data=dataclasses.replace(config.data, delayed=True,
                                                                  delayed_networks=request.param))
    run_dir = tmp_path_factory.mktemp("one_epoch") / "run"
    return load_run(train_on_windows(config, smooth_windows(), None, run_dir, device="cpu", progress=False))


def test_ablated_idd_without_a_skip_predicts_as_zero_vel(one_epoch_run):
    # the tiny IDD (no condition skip, no mean path) with its network zeroed holds the last observed
    # features: on rot6d that decodes to the last observed pose, i.e. the Zero-Vel baseline's world positions
    from kinpred.models.base import network_ablated
    from kinpred.training import baseline_run

    cg, cr = smooth_windows().get(torch.arange(5))
    with network_ablated(one_epoch_run.model):
        ablated = one_epoch_run.predict(cg, cr, samples=2)
    normal = one_epoch_run.predict(cg, cr, samples=2)
    for state, plain, reference in zip(ablated, normal, baseline_run("zero_vel", PROTOCOL).predict(cg, cr)):
        torch.testing.assert_close(state.positions, reference.positions, atol=1e-4, rtol=0)
        assert (plain.positions - reference.positions).abs().max() > 1e-3


def test_evaluation_predicts_with_the_sampler_asked_for(one_epoch_run):
    # evaluation's prediction against the model's DDIM (eta 0) and DDPM (eta 1) samplers called directly with the
    # same noise; the two samplers predict differently, and no sampler named is the run's own
    from kinpred.evaluation.evaluate import predict_future

    run = one_epoch_run
    cg, cr = smooth_windows().get(torch.arange(5))
    predicted = {}
    for sampler in ("ddim", "ddpm", None):
        torch.manual_seed(3)
        predicted[sampler] = predict_future(run, (cg, cr), 2, "mean", 4, False, sampler)[0]
        torch.manual_seed(3)
        direct = run.predict(cg, cr, samples=2, steps=4, sampler=sampler or run.default_sampler)
        for state, reference in zip(predicted[sampler], direct):
            torch.testing.assert_close(state.positions, reference.positions)
    assert (predicted["ddim"][0].positions - predicted["ddpm"][0].positions).abs().max() > 1e-4


def test_run_predict_aggregates_samples_in_feature_space(one_epoch_run):
    run = one_epoch_run
    cg, cr = smooth_windows().get(torch.arange(5))
    torch.manual_seed(0)
    samples = run.predict(cg, cr, samples=3, aggregate="none")
    torch.manual_seed(0)
    mean = run.predict(cg, cr, samples=3, aggregate="mean")
    assert samples[0].positions.shape == (5, 3, PROTOCOL.future, len(HHI_PARENTS), 3)
    assert mean[0].positions.shape == (5, PROTOCOL.future, len(HHI_PARENTS), 3)
    assert not torch.allclose(samples[0].positions[:, 0], samples[0].positions[:, 1])  # stochastic
    # Positions decode linearly from position features, so the decoded mean is the mean of the decoded.
    for many, one in zip(samples, mean):
        assert torch.allclose(many.positions.mean(dim=1), one.positions, atol=1e-4)
    with pytest.raises(KinpredError, match="aggregate must be one of"):
        run.predict(cg, cr, aggregate="best")
    with pytest.raises(KinpredError, match="expected windows of shape"):
        run.predict(cg.frames(slice(0, 8)), cr.frames(slice(0, 8)))


def test_joint_space_losses_vanish_for_a_perfect_estimate_and_not_otherwise():
    from kinpred.losses import LossWeights
    from kinpred.representations import Normalizer
    from kinpred.training.run import make_codec, window_masks
    from kinpred.training.trainer import batch_masks, window_losses

    class Echo(torch.nn.Module):
        """A 'model' whose clean estimate is its input plus ``error``, with no loss of its own."""

        def __init__(self, error: float):
            super().__init__()
            self.error = error

        def forward(self, window, mask):
            return {}, window + self.error * torch.where(mask[..., None], 0.0, 1.0)

    cg, cr = smooth_windows().get(torch.arange(6))
    codec = make_codec(RepresentationConfig("rot6d", "svd"), HHI_PARENTS, PROTOCOL.observed)
    normalizer = Normalizer.fit(codec.encode(cg, cr)[0])
    weights = LossWeights(diffusion=0.0, fk_position=1.0, geodesic=2.0, velocity=3.0, link_length=4.0)
    mask = batch_masks(window_masks(PROTOCOL.window, PROTOCOL.observed, None), 6)
    exact = window_losses(Echo(0.0), codec, normalizer, weights, (cg, cr), mask, PROTOCOL.observed)
    assert set(exact) == {"fk_position", "geodesic", "feature_velocity", "link_length", "loss"}
    for name, value in exact.items():
        assert float(value) < 1e-3, name
    off = window_losses(Echo(0.3), codec, normalizer, weights, (cg, cr), mask, PROTOCOL.observed)
    assert float(off["fk_position"]) > 1e-3 and float(off["geodesic"]) > 1e-3
    assert float(off["link_length"]) < 1e-5  # angles decoded by FK keep the subject's link lengths
    assert torch.isclose(off["loss"], off["fk_position"] + 2 * off["geodesic"] + 3 * off["feature_velocity"]
                         + 4 * off["link_length"])
    # The terms decode only the frames they read: the same values as the whole window decoded, then sliced
    # (the velocity term from the last observed frame on).
    from kinpred.losses import fk_position_loss, fk_velocity_loss

    velocity_weights = LossWeights(diffusion=0.0, fk_position=1.0, fk_velocity=1.0)
    sliced = window_losses(Echo(0.3), codec, normalizer, velocity_weights, (cg, cr), mask, PROTOCOL.observed)
    features, transform = codec.encode(cg, cr)
    estimate = Echo(0.3)(normalizer.normalize(features), mask)[1]
    whole = codec.decode(normalizer.denormalize(estimate), cg.offsets, cr.offsets, transform)
    future, since_last = slice(PROTOCOL.observed, None), slice(PROTOCOL.observed - 1, None)
    position = sum(fk_position_loss(p.frames(future), t.frames(future)) for p, t in zip(whole, (cg, cr))) / 2
    velocity = sum(fk_velocity_loss(p.frames(since_last), t.frames(since_last)) for p, t in zip(whole, (cg, cr))) / 2
    assert torch.isclose(sliced["fk_position"], position, rtol=1e-5)
    assert torch.isclose(sliced["fk_velocity"], velocity, rtol=1e-5)
    assert float(velocity) > 1e-4


def test_the_mean_path_weight_scales_the_models_mean_path_terms_and_root_position_adds_the_pelvis_distance():
    """total = diffusion weight × diffusion + mean_path weight × (mean_path + mean_velocity) + other own terms +
    root_position weight × the decoded pelvis' mean distance (m), computed here by hand from the decoded states."""
    from kinpred.losses import LossWeights
    from kinpred.representations import Normalizer
    from kinpred.training.run import make_codec, window_masks
    from kinpred.training.trainer import batch_masks, window_losses

    class WithOwnTerms(torch.nn.Module):
        """Fixed own terms, and an estimate 0.3 off on the unobserved entries."""

        def forward(self, window, mask):
            own = {"diffusion": torch.tensor(2.0), "mean_path": torch.tensor(3.0), "mean_velocity": torch.tensor(5.0),
                   "other": torch.tensor(7.0)}
            return own, window + 0.3 * torch.where(mask[..., None], 0.0, 1.0)

    cg, cr = smooth_windows().get(torch.arange(4))
    codec = make_codec(RepresentationConfig("position"), HHI_PARENTS, PROTOCOL.observed)
    normalizer = Normalizer.fit(codec.encode(cg, cr)[0])
    mask = batch_masks(window_masks(PROTOCOL.window, PROTOCOL.observed, None), 4)
    weights = LossWeights(diffusion=0.5, mean_path=0.25, root_position=10.0)
    terms = window_losses(WithOwnTerms(), codec, normalizer, weights, (cg, cr), mask, PROTOCOL.observed)
    features, transform = codec.encode(cg, cr)
    estimate = WithOwnTerms()(normalizer.normalize(features), mask)[1]
    decoded = codec.decode(normalizer.denormalize(estimate), cg.offsets, cr.offsets, transform)
    future = slice(PROTOCOL.observed, None)
    pelvis = [torch.linalg.vector_norm(p.positions[:, future, 0] - t.positions[:, future, 0], dim=-1).mean()
              for p, t in zip(decoded, (cg, cr))]
    assert float(pelvis[0]) > 1e-3
    assert torch.isclose(terms["root_position"], (pelvis[0] + pelvis[1]) / 2, rtol=1e-5)
    assert torch.isclose(terms["loss"], 0.5 * 2 + 0.25 * (3 + 5) + 7 + 10 * terms["root_position"])
    assert "fk_position" not in terms


def test_joint_space_losses_count_only_the_delayed_target():
    """Under delayed masks each window's joint-space terms are its target agent's: an error on the partner's
    frames after its delay costs nothing, and an error on the target costs what it costs on those windows."""
    from kinpred.losses import LossWeights, fk_position_loss, velocity_loss
    from kinpred.models import delayed_masks
    from kinpred.representations import Normalizer
    from kinpred.training.run import make_codec
    from kinpred.training.trainer import batch_masks, window_losses

    class Off(torch.nn.Module):
        """Its estimate: the window plus 0.3 on ``agent``'s unobserved entries."""

        def __init__(self, agent: int):
            super().__init__()
            self.agent = agent

        def forward(self, window, mask):
            error = torch.zeros_like(window)
            error[:, :, self.agent] = torch.where(mask[:, :, self.agent, None], 0.0, 0.3)
            return {}, window + error

    cg, cr = smooth_windows().get(torch.arange(6))
    codec = make_codec(RepresentationConfig("rot6d", "svd"), HHI_PARENTS, PROTOCOL.observed)
    normalizer = Normalizer.fit(codec.encode(cg, cr)[0])
    weights = LossWeights(diffusion=0.0, fk_position=1.0, velocity=1.0)
    masks = batch_masks(delayed_masks(PROTOCOL.window, PROTOCOL.observed, 4), 6)   # targets CG, CR, CG, CR, ...
    rows = [torch.tensor([0, 2, 4]), torch.tensor([1, 3, 5])]   # each agent's target windows
    for agent in (0, 1):
        # agent's error, on the windows whose target is its partner: outside every loss
        partner_only = masks.clone()
        partner_only[rows[agent]] = masks[rows[1 - agent]]
        free = window_losses(Off(agent), codec, normalizer, weights, (cg, cr), partner_only, PROTOCOL.observed)
        assert float(free["fk_position"]) < 1e-6 and float(free["feature_velocity"]) < 1e-6
    terms = window_losses(Off(0), codec, normalizer, weights, (cg, cr), masks, PROTOCOL.observed)
    features, transform = codec.encode(cg, cr)
    target = normalizer.normalize(features)
    estimate = Off(0)(target, masks)[1]
    decoded = codec.decode(normalizer.denormalize(estimate), cg.offsets, cr.offsets, transform)[0]
    pick = lambda state: state.map_tensors(lambda x: x[rows[0]]).frames(slice(PROTOCOL.observed, None))  # noqa: E731
    # the CR windows add 0: the mean over agents of each one's term on its target windows
    assert torch.isclose(terms["fk_position"], fk_position_loss(pick(decoded), pick(cg)) / 2, rtol=1e-5)
    velocity = velocity_loss(estimate[rows[0], :, 0], target[rows[0], :, 0])
    assert torch.isclose(terms["feature_velocity"], velocity / 2, rtol=1e-5) and float(velocity) > 1e-4


def test_delayed_coupling_lets_the_partners_next_frames_in_and_nothing_else(one_epoch_run):
    run = one_epoch_run
    assert run.delay_frames == 3
    cg, cr = smooth_windows().get(torch.arange(4))
    observed = PROTOCOL.observed

    def shifted(state, frames: slice):
        """The state with its positions moved 10 cm along x over ``frames``."""
        positions, root = state.positions.clone(), state.root_translation.clone()
        positions[:, frames, :, 0] += 0.1
        root[:, frames, 0] += 0.1
        return dataclasses.replace(state, positions=positions, root_translation=root)

    def cg_prediction(cr_state, delayed):
        torch.manual_seed(0)
        return run.predict(cg, cr_state, delayed=delayed)[0].positions

    partner_next = shifted(cr, slice(observed, observed + 3))
    partner_later = shifted(cr, slice(observed + 3, None))
    assert not torch.allclose(cg_prediction(partner_next, True), cg_prediction(cr, True))
    assert torch.equal(cg_prediction(partner_later, True), cg_prediction(cr, True))
    assert torch.equal(cg_prediction(partner_next, False), cg_prediction(cr, False))


def test_log_keeps_validation_columns_on_epochs_without_validation(tmp_path):
    windows = smooth_windows()
    run = train_on_windows(tiny_config(val_every=2), windows, windows, tmp_path / "run", device="cpu",
                           progress=False)
    with (run / "log.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert [row["val_loss"] != "" for row in rows] == [False, True]
    assert math.isfinite(float(rows[1]["val_mpjpe_cr_mm"]))


@pytest.mark.parametrize("rotations, joint_positions, label", [
    ("local", False, "rot6d"), ("global", False, "rot6d global"), ("global", True, "rot6d global + positions")])
def test_evaluation_rows_and_reports_name_the_representation_options(tiny_dataset, tmp_path, capsys, rotations,
                                                                     joint_positions, label):
    # 6D runs that differ only in the frame of their rotations or in joint positions beside them must be told
    # apart in results and reports
    import json

    from kinpred.cli import main

    config = tmp_path / "tiny.toml"
    options = f'rotations = "{rotations}"\njoint_positions = {str(joint_positions).lower()}'
    config.write_text(TINY_RUN.replace('name = "rot6d"', f'name = "rot6d"\n{options}'))
    run, out = tmp_path / "run", tmp_path / "row.json"
    assert main(["train", "--config", str(config), "--data", str(tiny_dataset), "--out", str(run),
                 "--device", "cpu", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--data", str(tiny_dataset), "--max-windows", "4",
                 "--out", str(out)]) == 0
    row = json.loads(out.read_text())
    assert (row["representation"], row["rotations"], row["joint_positions"]) == ("rot6d", rotations, joint_positions)
    assert f"[{label}] on test" in capsys.readouterr().out
    assert main(["evaluate", "--baseline", "zero_vel", "--data", str(tiny_dataset), "--max-windows", "4",
                 "--out", str(out)]) == 0
    assert json.loads(out.read_text())["rotations"] is None
    assert "[position] on test" in capsys.readouterr().out


def test_bench_train_times_several_configs_in_turn_and_gives_each_ratio_to_the_first(capsys):
    """Two configs, two rounds of one update each: a list of both (in order), each median over its two timed
    updates, its ratio the quotient of the two medians; one config alone prints one JSON object."""
    import json

    from kinpred.cli import main

    simlpe, idd = (str(REPO / "configs" / "cpu" / f"{name}.toml") for name in ("simlpe", "idd_position"))
    assert main(["bench", "train", "--config", simlpe, idd, "--batch-size", "2", "--updates", "1", "--rounds", "2",
                 "--threads", "1", "--json"]) == 0
    results = json.loads(capsys.readouterr().out)
    assert [r["config"] for r in results] == ["simlpe", "idd_position"]
    assert all(r["updates"] == 2 and r["batch_size"] == 2 for r in results)
    assert results[0]["ratio_to_first"] == 1.0
    assert results[1]["ratio_to_first"] == pytest.approx(results[1]["seconds_per_update"]
                                                         / results[0]["seconds_per_update"])
    assert all(r["windows_per_s"] == pytest.approx(2 / r["seconds_per_update"]) for r in results)
    assert main(["bench", "train", "--config", simlpe, "--batch-size", "2", "--updates", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["config"] == "simlpe"
    assert main(["bench", "train", "--config", simlpe, "--rounds", "0"]) == 2
    assert "--rounds must be at least 1, got 0" in capsys.readouterr().err
