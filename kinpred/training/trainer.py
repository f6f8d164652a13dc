"""The training loop: windows -> normalized pair features -> model losses (+ joint-space losses) -> AdamW.

A run directory holds ``config.toml``, ``checkpoint.pt`` (written atomically after every epoch: model (with
``train.ema_decay``, its moving average; the trained weights as ``training_model``), optimizer, scheduler,
epoch, every process's RNG states, config, normalizer, protocol, the log rows) and ``log.csv`` (one row per
epoch, appended after the checkpoint; rebuilt from it on resume). Resuming restores all of it, so ``1 epoch +
resume to 2`` gives the same parameters as ``2 epochs``, and so does a run killed at any point and resumed.
A training holds a lock on its run directory (kinpred.training.checkpoint). Shuffling is a pure function of
(seed, epoch) (``DistributedSampler``), single process or torchrun.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import time
import tomllib
from collections import Counter
from pathlib import Path

import torch
from torch import nn
from torch.utils.data.distributed import DistributedSampler
from tqdm import tqdm

from kinpred import __version__
from kinpred.data.dataset import dataset_state
from kinpred.devices import peak_memory_mb, resolve_device
from kinpred.errors import KinpredError
from kinpred.models.masks import counted_agents
from kinpred.skeleton.mirror import mirror_permutation, mirror_some
from kinpred.skeleton.skeleton import AgentState
from kinpred.training.checkpoint import (CHECKPOINT_FORMAT, CHECKPOINT_NAME, load_run_checkpoint, pause_point,
                                         read_log, remove_stale_temporaries, restore_log, rng_state_of_rank,
                                         rng_states, run_folder_lock, save_checkpoint, seed_everything,
                                         set_rng_states)
from kinpred.training.config import RunConfig, config_from_dict, config_to_dict, dumps_toml, save_config
from kinpred.training.ddp import (all_gather_objects, all_reduce_max_, all_reduce_mean, barrier,
                                  init_distributed)
from kinpred.training.ema import ParameterAverage
from kinpred.training.precision import apply_speedups
from kinpred.training.run import (aggregate_samples, make_codec, partnered_windows, predict_features, run_model,
                                  window_masks)

LOG_NAME = "log.csv"
CONFIG_NAME = "config.toml"
# The normalizer is fitted on at most this many training windows (evenly spaced): mean/std need no more.
NORMALIZER_WINDOWS = 8192


class TrainingDiverged(KinpredError):
    """The loss or the gradient became NaN or inf; the last good checkpoint is kept."""


class _TrainingStep(nn.Module):
    """``forward`` = the model's training_step, so DistributedDataParallel can wrap it (DDP syncs
    gradients of what runs through ``forward``)."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, window: torch.Tensor, mask: torch.Tensor):
        output = self.model.training_step(window, mask)
        return output.losses, output.estimate


def evenly_spaced(count: int, limit: int | None) -> torch.Tensor:
    """(min(count, limit),) long indices spread evenly over [0, count)."""
    if limit is None or limit >= count:
        return torch.arange(count)
    return torch.linspace(0, count - 1, limit).round().long().unique()


def training_budget(run_dir: str | Path) -> dict:
    """{"updates", "seconds"} a run's training took, from its log (seconds: the epochs' training time, None
    for logs written before it was recorded)."""
    rows = read_log(Path(run_dir) / LOG_NAME)
    if not rows:
        return {"updates": 0, "seconds": None}
    seconds = [row.get("epoch_s") for row in rows]
    return {"updates": int(rows[-1]["step"]),
            "seconds": None if any(not value for value in seconds) else sum(float(value) for value in seconds)}


def batch_masks(masks: torch.Tensor, batch: int) -> torch.Tensor:
    """(B, T, A) masks for a batch: window i gets mask i mod M of masks (M, T, A) (delayed coupling
    trains every target agent's mask equally often)."""
    return masks[torch.arange(batch, device=masks.device) % masks.shape[0]]


def training_pairs(states: tuple[AgentState, ...], masks: torch.Tensor,
                   every_mask: bool) -> tuple[tuple[AgentState, ...], torch.Tensor]:
    """The (window, mask) pairs one update trains on: the B windows of ``states`` (one per agent) with
    :func:`batch_masks`, or, with ``every_mask`` (one network per target agent), every window under each of the M
    masks (M, T, A): M·B pairs, mask by mask, so that each agent's network trains on every window."""
    batch = states[0].positions.shape[0]
    if not every_mask:
        return states, batch_masks(masks, batch)
    repeated = tuple(s.map_tensors(lambda x: x.repeat(len(masks), *[1] * (x.ndim - 1))) for s in states)
    return repeated, masks.repeat_interleave(batch, dim=0)


def trains_every_mask(config: RunConfig) -> bool:
    """Whether each window trains under every mask: with one network per target agent (so that each trains on
    every window, as a network that predicts every agent at once does)."""
    return config.data.delayed_networks == "per_agent"


def window_losses(step_module: nn.Module, codec, normalizer, weights, states: tuple[AgentState, ...],
                  mask: torch.Tensor, observed: int) -> dict[str, torch.Tensor]:
    """The loss terms of one batch of windows (``states``: one per agent, in role order), and their weighted
    sum under "loss".

    The model's own terms count with weight 1 (``diffusion`` with ``weights.diffusion``, a mean path's
    ``mean_path`` and ``mean_velocity`` with ``weights.mean_path``); the joint-space terms of ``weights``
    (fk_position, fk_velocity, root_position, geodesic, link_length on the decoded future, feature_velocity on the
    features) are added where their weight is non-zero, each agent's on the windows that
    count it (:func:`kinpred.models.masks.counted_agents`: under delayed coupling its target windows).
    """
    from kinpred.losses import (fk_position_loss, fk_velocity_loss, geodesic_loss, link_length_loss,
                                root_position_loss, velocity_loss)

    counted = counted_agents(mask)
    # under delayed coupling, (agent, the indices of the windows whose target it is) for each agent some window counts
    agent_rows = None if bool(counted.all()) else [
        (agent, torch.nonzero(counted[:, agent]).flatten()) for agent in range(counted.shape[1])
        if bool(counted[:, agent].any())]
    features, transform = codec.encode(*states)
    target = normalizer.normalize(features)
    model_losses, estimate = step_module(target, mask)
    terms = dict(model_losses)
    own_weights = {"diffusion": weights.diffusion, "mean_path": weights.mean_path, "mean_velocity": weights.mean_path}
    # a term weighted 0 is logged, not added: the backward pass need not run through it
    total = sum((value * own_weights.get(name, 1.0) for name, value in model_losses.items()
                 if own_weights.get(name, 1.0)), estimate.new_zeros(()))
    joint_space = {"fk_position": weights.fk_position, "fk_velocity": weights.fk_velocity,
                   "root_position": weights.root_position, "geodesic": weights.geodesic,
                   "link_length": weights.link_length}
    if any(joint_space.values()):
        # Only the frames the terms read are decoded (each frame decodes alone): the future, and for the velocity
        # term the last observed frame, from which siMLPe's velocity loss starts.
        first = observed - 1 if weights.fk_velocity else observed
        decoded = codec.decode(normalizer.denormalize(estimate[:, first:]), *(state.offsets for state in states),
                               transform)
        states = tuple(state.frames(slice(first, None)) for state in states)
        if agent_rows is not None:
            decoded, states = _counted_windows(decoded, agent_rows), _counted_windows(states, agent_rows)
        future = slice(observed - first, None)
        pairs = [(p.frames(future), t.frames(future)) for p, t in zip(decoded, states)]
        if weights.fk_position:
            terms["fk_position"] = sum(fk_position_loss(p, t) for p, t in pairs) / len(pairs)
        if weights.root_position:
            terms["root_position"] = sum(root_position_loss(p, t) for p, t in pairs) / len(pairs)
        if weights.fk_velocity:
            terms["fk_velocity"] = sum(fk_velocity_loss(p, t) for p, t in zip(decoded, states)) / len(states)
        if weights.geodesic:
            if pairs[0][0].local_rotations is None:
                raise KinpredError(f"losses.geodesic needs an angle representation, "
                                   f"not {codec.representation.name!r}")
            terms["geodesic"] = sum(geodesic_loss(p.local_rotations, t.local_rotations)
                                    for p, t in pairs) / len(pairs)
        if weights.link_length:
            terms["link_length"] = sum(link_length_loss(p.positions, t.offsets, codec.representation.parents)
                                       for p, t in pairs) / len(pairs)
        total = total + sum(joint_space[name] * terms[name] for name in joint_space if name in terms)
    if weights.velocity:
        # Features are (B, T, A, D): frame-to-frame differences along T of each agent's D features.
        if agent_rows is None:
            terms["feature_velocity"] = velocity_loss(estimate, target, time_dim=-3)
        else:
            terms["feature_velocity"] = sum(velocity_loss(estimate[index, :, agent], target[index, :, agent])
                                            for agent, index in agent_rows) / len(agent_rows)
        total = total + weights.velocity * terms["feature_velocity"]
    terms["loss"] = total
    return terms


def _counted_windows(states: tuple[AgentState, ...], agent_rows: list) -> tuple[AgentState, ...]:
    """The states (one per agent, batch first) of the agents in ``agent_rows``, [(agent, window indices)], each
    restricted to its windows."""
    return tuple(states[agent].map_tensors(lambda x, index=index: x[index]) for agent, index in agent_rows)


def optimizer_update(loss: torch.Tensor, model: nn.Module, optimizer: torch.optim.Optimizer, grad_clip: float,
                     context) -> torch.Tensor:
    """Backward, clip the gradient norm, and step, unless the loss or the gradient is NaN/inf on some
    rank (then the weights stay as they were). Returns (2,) [loss, gradient norm], averaged over ranks."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    health = all_reduce_mean(torch.stack([loss.detach(), grad_norm.detach()]), context)
    if bool(torch.isfinite(health).all()):
        optimizer.step()
    return health


def fit_normalizer(windows, indices: torch.Tensor, codec, batch_size: int, device: torch.device):
    """A Normalizer fitted on the features of (at most NORMALIZER_WINDOWS of) the windows ``indices``."""
    from kinpred.representations import Normalizer

    chosen = indices[evenly_spaced(len(indices), NORMALIZER_WINDOWS)]
    features = []
    with torch.no_grad():
        for start in range(0, len(chosen), batch_size):
            states = windows.get(chosen[start:start + batch_size])
            features.append(codec.encode(*(state.to(device) for state in states))[0])
    return Normalizer.fit(torch.cat(features), min_std=codec.representation.feature_floor)


def _mpjpe_metric():
    """G's ``mpjpe_per_frame`` when the evaluation package is installed, else None (val loss only)."""
    try:
        from kinpred.evaluation.metrics import mpjpe_per_frame
    except ImportError:
        return None
    return mpjpe_per_frame


def validation_columns(roles: tuple[str, ...]) -> tuple[str, ...]:
    """The log columns :func:`validate` fills, for agents of ``roles``."""
    mpjpe = tuple(f"val_mpjpe_{role.lower()}_mm" for role in roles) if _mpjpe_metric() is not None else ()
    return ("val_loss", *mpjpe)


def validate(model, codec, normalizer, config: RunConfig, windows, indices: torch.Tensor, masks: torch.Tensor,
             device: torch.device) -> dict[str, float]:
    """Validation loss (the training objective) and, where the metric exists, the sampled prediction's
    average MPJPE (mm) per agent; random draws use a fixed seed and leave the training RNG untouched."""
    metric = _mpjpe_metric()
    step_module = _TrainingStep(model)
    totals: dict[str, float] = {}
    count = 0
    model.eval()
    with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []), torch.no_grad():
        torch.manual_seed(config.seed)
        for start in range(0, len(indices), config.train.batch_size):
            states = tuple(s.to(device) for s in windows.get(indices[start:start + config.train.batch_size]))
            batch = states[0].positions.shape[0]
            pairs, mask = training_pairs(states, masks.to(device), trains_every_mask(config))
            losses = window_losses(step_module, codec, normalizer, config.losses, pairs, mask,
                                   config.data.observed)
            totals["val_loss"] = totals.get("val_loss", 0.0) + float(losses["loss"]) * batch
            if metric is not None:
                features, transform = codec.encode(*states)
                predicted = predict_features(model, normalizer.normalize(features), masks, config.sample.samples,
                                             config.sample.steps, config.sample.sampler)
                predicted = normalizer.denormalize(aggregate_samples(predicted, config.sample.aggregate)[:, 0])
                future = slice(config.data.observed, None)
                decoded = codec.decode(predicted, *(state.offsets for state in states), transform)
                for role, state, truth in zip(windows.roles, decoded, states):
                    error = metric(state.positions[:, future], truth.positions[:, future]).mean()
                    key = f"val_mpjpe_{role.lower()}_mm"
                    totals[key] = totals.get(key, 0.0) + float(error) * batch
            count += batch
    model.train()
    return {key: value / max(count, 1) for key, value in totals.items()}


def _mirror_partner(config: RunConfig, windows) -> tuple[int, ...]:
    """The left-right partner of each joint of the windows' tree, for train.mirror."""
    try:
        return mirror_permutation(windows.joint_names, windows.skeleton_parents)
    except KinpredError as error:
        raise KinpredError(f"train.mirror = {config.train.mirror:g}: {error}") from None


def _tensorboard(out_dir: Path):
    """A SummaryWriter when tensorboard is installed (optional), else None."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(out_dir / "tensorboard"))


def _append_log(path: Path, row: dict) -> None:
    """Append one row to the CSV log, keeping the header of an existing log (a resumed run)."""
    exists = path.is_file() and path.stat().st_size > 0
    if exists:
        with path.open(newline="") as file:
            fieldnames = next(csv.reader(file))
    else:
        fieldnames = list(row)
    with path.open("a", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=fieldnames, extrasaction="ignore")
        if not exists:
            writer.writeheader()
        writer.writerow(row)


def _check_resumable(state: dict, config: RunConfig, checkpoint: Path) -> None:
    """The run may go on with ``config``: the same config, but for train.epochs (at least the epochs done)."""
    saved = config_from_dict(tomllib.loads(state["config_toml"]), checkpoint)
    same_epochs = dataclasses.replace(config, train=dataclasses.replace(config.train, epochs=saved.train.epochs))
    if config_to_dict(saved) != config_to_dict(same_epochs):
        raise KinpredError("the config differs from the one this run was trained with (resume continues a run "
                           "unchanged but for --epochs; use a new --out for a new run)", path=checkpoint)
    if config.train.epochs < int(state["epoch"]):
        raise KinpredError(f"this run has trained {int(state['epoch'])} epochs already, more than the "
                           f"{config.train.epochs} asked for", path=checkpoint)


def _run_lock(out_dir: Path, context):
    """The run folder's lock, taken by the process that writes (rank 0)."""
    return run_folder_lock(out_dir) if context.is_main else contextlib.nullcontext()


def train(config: RunConfig, data_dir: str | Path, out_dir: str | Path, device: str = "auto",
          epochs: int | None = None, resume: bool = False, progress: bool = True) -> Path:
    """Train ``config`` on the windows of the dataset ``data_dir`` into the run directory ``out_dir``.

    device: auto|cpu|cuda (under torchrun, each process takes GPU LOCAL_RANK); epochs: overrides
    ``config.train.epochs``; resume: continue from ``out_dir/checkpoint.pt``. Returns ``out_dir``.
    Raises TrainingDiverged (a KinpredError) on a NaN/inf loss or gradient, keeping the last checkpoint.
    """
    from kinpred.data.protocol import Protocol
    from kinpred.data.windows import load_windows

    context = init_distributed(resolve_device(device))
    data = config.data
    protocol = Protocol(data.source_fps, data.fps, data.observed, data.future, data.stride)
    with _run_lock(Path(out_dir), context):
        config, state = _start_or_resume(config, Path(out_dir), epochs, resume)  # before the slow loading
        # Rank 0 loads first so that it alone builds the window cache; the others then read it.
        windows = {}
        for turn in ("main", "others"):
            if context.is_main == (turn == "main"):
                windows = {split: load_windows(data_dir, split, protocol, progress=progress and context.is_main)
                           for split in dict.fromkeys((data.train_split, data.val_split))}
            barrier(context)
        return _train_on_windows(config, windows[data.train_split], windows[data.val_split], Path(out_dir),
                                 device, state, progress)


def train_on_windows(config: RunConfig, train_windows, val_windows, out_dir: str | Path,
                     device: str | torch.device = "auto", epochs: int | None = None, resume: bool = False,
                     progress: bool = True) -> Path:
    """:func:`train` on given WindowSets (``val_windows`` may be None: no validation)."""
    context = init_distributed(resolve_device(device))
    with _run_lock(Path(out_dir), context):
        config, state = _start_or_resume(config, Path(out_dir), epochs, resume)
        return _train_on_windows(config, train_windows, val_windows, Path(out_dir), device, state, progress)


def _start_or_resume(config: RunConfig, out_dir: Path, epochs: int | None,
                     resume: bool) -> tuple[RunConfig, dict | None]:
    """(the config with ``epochs`` applied, the checkpoint to resume or None), checked before any work."""
    if epochs is not None:
        config = dataclasses.replace(config, train=dataclasses.replace(config.train, epochs=epochs))
    checkpoint_path = out_dir / CHECKPOINT_NAME
    if resume:
        state = load_run_checkpoint(checkpoint_path)
        _check_resumable(state, config, checkpoint_path)
        return config, state
    if checkpoint_path.exists():
        raise KinpredError("this run directory already has a checkpoint: pass --resume to continue it, "
                           "or choose another --out", path=out_dir)
    return config, None


def _train_on_windows(config: RunConfig, train_windows, val_windows, out_dir: Path, device, state: dict | None,
                      progress: bool) -> Path:
    device = resolve_device(device)
    context = init_distributed(device)
    checkpoint_path = out_dir / CHECKPOINT_NAME
    if context.is_main:
        for written in (checkpoint_path, out_dir / LOG_NAME):
            remove_stale_temporaries(written)
        save_config(config, out_dir / CONFIG_NAME)

    data = config.data
    train_windows, val_windows = (partnered_windows(windows, config) for windows in (train_windows, val_windows))
    if len(train_windows) == 0:
        raise KinpredError(f"the training split {data.train_split!r} has no windows")
    protocol = train_windows.protocol
    if (protocol.observed, protocol.future) != (data.observed, data.future):
        raise KinpredError(f"windows have {protocol.observed} + {protocol.future} frames, the config asks for "
                           f"data.observed = {data.observed} and data.future = {data.future}")
    train_indices = evenly_spaced(len(train_windows), data.max_train_windows)
    val_indices = evenly_spaced(0 if val_windows is None else len(val_windows), data.max_val_windows)

    parents = tuple(train_windows.skeleton_parents)
    roles = tuple(train_windows.roles)
    codec = make_codec(config.representation, parents, data.observed, len(roles))
    representation = codec.representation
    seed_everything(config.seed)
    model = run_model(config, representation, data.observed, data.future, len(roles)).to(device)
    if not model.is_learned:
        raise KinpredError(f"model {config.model_name!r} has no parameters to train; "
                           f"evaluate it with --baseline {config.model_name}")
    apply_speedups(model, device, config.train.bf16, config.train.compile)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.train.lr, weight_decay=config.train.weight_decay)
    milestones = sorted({max(1, round(m * config.train.epochs)) for m in config.train.milestones})
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones, gamma=config.train.gamma)
    average = ParameterAverage(model, config.train.ema_decay) if config.train.ema_decay else None

    if state is None:
        normalizer = fit_normalizer(train_windows, train_indices, codec, config.train.batch_size, device)
        start_epoch, step, log_rows = 0, 0, []
        # Different noise per rank; the same initial weights everywhere (DDP broadcasts rank 0's anyway).
        seed_everything(config.seed + 1_000_003 * context.rank)
    else:
        from kinpred.representations import Normalizer

        normalizer = Normalizer.from_state_dict(state["normalizer"])
        # with EMA, "model" holds the averaged weights (what the run predicts with), "training_model" its own
        model.load_state_dict(state["training_model"] if average is not None else state["model"])
        if average is not None:
            average.load(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        start_epoch, step = int(state["epoch"]), int(state["step"])
        set_rng_states(rng_state_of_rank(state["rng"], context.rank, context.world_size, checkpoint_path))
        log_rows = state["log"] if "log" in state else read_log(out_dir / LOG_NAME, start_epoch)
        if context.is_main:
            restore_log(out_dir / LOG_NAME, log_rows)
        if scheduler.milestones != Counter(milestones):  # --epochs changed: the schedule of the new length
            scheduler.milestones = Counter(milestones)
            for group, base_lr in zip(optimizer.param_groups, scheduler.base_lrs):
                group["lr"] = base_lr * config.train.gamma ** sum(m <= start_epoch for m in milestones)

    step_module = _TrainingStep(model)
    if context.distributed:
        # No buffer broadcast: the models' buffers are constants, or running maxima that each rank keeps
        # over its own windows and that are reduced after every epoch (rank 0's alone would miss the others').
        step_module = nn.parallel.DistributedDataParallel(
            step_module, device_ids=[device.index] if device.type == "cuda" else None, broadcast_buffers=False)
    if data.delayed and len(roles) < 2:
        raise KinpredError("data.delayed observes a partner longer: it needs a dataset of two agents")
    masks = window_masks(protocol.window, data.observed, data.delay_frames if data.delayed else None,
                         len(roles)).to(device)
    mirror_partner = _mirror_partner(config, train_windows) if config.train.mirror else None
    sampler = DistributedSampler(range(len(train_indices)), num_replicas=context.world_size, rank=context.rank,
                                 shuffle=True, seed=config.seed, drop_last=False)
    writer = _tensorboard(out_dir) if context.is_main else None
    # On a GPU the training windows live there: batches are gathered on the device, with no host copy.
    batches = train_windows.to(device) if device.type == "cuda" else train_windows

    def checkpoint_state(epoch: int, rng: list[dict]) -> dict:
        return {"format": CHECKPOINT_FORMAT, "kinpred_version": __version__,
                "config_toml": dumps_toml(config_to_dict(config)), "epoch": epoch, "step": step,
                "model": model.state_dict() if average is None else average.state_dict(model),
                **({} if average is None else {"training_model": model.state_dict()}),
                "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(), "rng": rng, "log": log_rows,
                "normalizer": normalizer.state_dict(), "protocol": dataclasses.asdict(protocol),
                "parents": list(parents), "roles": list(roles), "joint_names": list(train_windows.joint_names),
                "dataset": dataset_state(train_windows.description)}

    model.train()
    for epoch in range(start_epoch, config.train.epochs):
        sampler.set_epoch(epoch)
        order = train_indices[torch.tensor(list(sampler), dtype=torch.long)]
        sums: dict[str, torch.Tensor] = {}  # on the device: no host round trip per batch
        seen, started = 0, time.perf_counter()
        with tqdm(total=len(order) * context.world_size, unit="window", leave=False,
                  desc=f"{config.name} epoch {epoch + 1}/{config.train.epochs}",
                  disable=not (progress and context.is_main)) as bar:
            for batch_indices in order.split(config.train.batch_size):
                pause_point(f"epoch {epoch + 1} step {step + 1}")
                states = tuple(s.to(device) for s in batches.get(batch_indices))
                batch = len(batch_indices)
                if mirror_partner is not None:
                    chosen = torch.rand(batch, device=device) < config.train.mirror
                    states = mirror_some(states, mirror_partner, chosen)
                losses = window_losses(step_module, codec, normalizer, config.losses,
                                       *training_pairs(states, masks, trains_every_mask(config)), data.observed)
                health = optimizer_update(losses["loss"], model, optimizer, config.train.grad_clip, context)
                if not bool(torch.isfinite(health).all()):
                    kept = (f"the last good checkpoint (after epoch {epoch}) is kept" if epoch
                            else "no epoch finished, so there is no checkpoint")
                    raise TrainingDiverged(
                        f"training diverged at epoch {epoch + 1}, step {step + 1}: loss {float(health[0])}, "
                        f"gradient norm {float(health[1])}; {kept}; try a lower train.lr", path=out_dir)
                step += 1
                if average is not None:
                    average.update(model, step)
                seen += batch
                for name, value in losses.items():
                    sums[name] = sums.get(name, 0.0) + value.detach().double() * batch
                rate = seen * context.world_size / (time.perf_counter() - started)
                bar.set_postfix(loss=f"{float(health[0]):.4f}", windows_per_s=f"{rate:.1f}")
                bar.update(batch * context.world_size)
        for name in model.running_maxima:
            all_reduce_max_(model.get_buffer(name), context)
        lr = optimizer.param_groups[0]["lr"]
        scheduler.step()
        rng = all_gather_objects(rng_states(), context)  # every rank's own random streams
        row = {"epoch": epoch + 1, "step": step, "lr": lr,
               **{name: float(value) / max(seen, 1) for name, value in sums.items()},
               "windows_per_s": seen * context.world_size / (time.perf_counter() - started),
               "epoch_s": time.perf_counter() - started,
               "peak_memory_mb": peak_memory_mb(device)}
        if context.is_main:
            if len(val_indices):
                # Empty on epochs without validation, so the log's columns are the same on every row.
                row.update({name: "" for name in validation_columns(roles)})
                if (epoch + 1) % config.train.val_every == 0:
                    with contextlib.nullcontext() if average is None else average.applied(model):
                        row.update(validate(model, codec, normalizer, config, val_windows, val_indices, masks,
                                            device))
            log_rows.append(row)
            # Checkpoint first, then the log: a kill in between loses a log row, which resume restores.
            save_checkpoint(checkpoint_path, checkpoint_state(epoch + 1, rng))
            pause_point(f"checkpoint {epoch + 1} saved")
            _append_log(out_dir / LOG_NAME, row)
            if writer is not None:
                for name, value in row.items():
                    if name not in ("epoch", "step") and value != "":
                        writer.add_scalar(name, value, step)
            if progress:
                shown = ", ".join(f"{k} {v:.4g}" for k, v in row.items() if k not in ("epoch", "step") and v != "")
                tqdm.write(f"{config.name} epoch {epoch + 1}/{config.train.epochs}: {shown}")
        barrier(context)
    if writer is not None:
        writer.close()
    return out_dir

