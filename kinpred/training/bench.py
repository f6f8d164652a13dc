"""Speed of training and of prediction, measured on random (but kinematically valid) windows.

No dataset is needed: windows are random joint rotations, offsets and root paths of the right shapes,
their positions by FK, so the codec, the model and the losses do exactly the work they do on real data.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence

import torch

from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.hhi import HHI_PARENTS
from kinpred.skeleton.rotations import rotvec_to_rotmat
from kinpred.skeleton.skeleton import AgentState
from kinpred.training.config import RunConfig
from kinpred.training.run import Run, make_codec, run_model, window_masks
from kinpred.training.ddp import DistContext
from kinpred.training.trainer import (_TrainingStep, optimizer_update, trains_every_mask, training_pairs,
                                      window_losses)

# (sampler, steps) timed by default: the paper's DDPM-50 and the fast DDIM settings.
DEFAULT_SAMPLERS = (("ddpm", 50), ("ddim", 10), ("ddim", 5))


def random_states(batch: int, frames: int, generator: torch.Generator, parents=HHI_PARENTS) -> AgentState:
    """A random agent (B, T, J, ...): rotations up to ~0.5 rad about random axes, offsets 5-20 cm, a root
    walking at up to 1 m/s at 24 fps; positions by FK."""
    joints = len(parents)
    rotvecs = 0.3 * torch.randn(batch, frames, joints, 3, generator=generator)
    rotations = rotvec_to_rotmat(rotvecs)
    offsets = 0.05 + 0.15 * torch.rand(batch, joints, 3, generator=generator)
    steps = torch.randn(batch, frames, 3, generator=generator) * torch.tensor([0.04, 0.0, 0.04])
    translation = steps.cumsum(dim=1) + torch.tensor([0.0, 0.9, 0.0])
    positions = ForwardKinematics(parents).positions(rotations, offsets[:, None], translation)
    return AgentState(positions, translation, rotations, offsets)


def untrained_run(config: RunConfig, device: torch.device, parents=HHI_PARENTS) -> Run:
    """The run ``config`` describes, freshly initialized (identity normalization), for timing only."""
    from kinpred.data.protocol import Protocol

    data = config.data
    protocol = Protocol(data.source_fps, data.fps, data.observed, data.future, data.stride)
    codec = make_codec(config.representation, parents, data.observed)
    model = run_model(config, codec.representation, data.observed, data.future, 2).to(device)
    return Run(config.name, model, codec, None, protocol, config, data.delay_frames, config.sample.sampler,
               config.sample.steps, device)


def training_update(config: RunConfig, device: torch.device, batch_size: int | None = None,
                    seed: int = 0) -> Callable[[], None]:
    """One training update of ``config`` (encode + model loss + joint-space losses + backward + clip + AdamW) on
    fixed random windows, to be called repeatedly: its model and optimizer persist between calls."""
    from kinpred.representations import Normalizer

    run = untrained_run(config, device)
    generator = torch.Generator().manual_seed(seed)
    frames = config.data.observed + config.data.future
    states = tuple(random_states(batch_size or config.train.batch_size, frames, generator).to(device)
                   for _ in run.roles)
    with torch.no_grad():
        normalizer = Normalizer.fit(run.codec.encode(*states)[0], min_std=run.codec.representation.feature_floor)
    masks = window_masks(frames, config.data.observed,
                         config.data.delay_frames if config.data.delayed else None).to(device)
    pairs, mask = training_pairs(states, masks, trains_every_mask(config))
    step_module = _TrainingStep(run.model).train()
    optimizer = torch.optim.AdamW(run.model.parameters(), lr=config.train.lr,
                                  weight_decay=config.train.weight_decay)

    def update() -> None:
        losses = window_losses(step_module, run.codec, normalizer, config.losses, pairs, mask,
                               config.data.observed)
        optimizer_update(losses["loss"], run.model, optimizer, config.train.grad_clip, DistContext())

    return update


def bench_train(configs: Sequence[RunConfig], device: torch.device, batch_size: int | None = None,
                updates: int = 3, rounds: int = 1, seed: int = 0) -> list[dict]:
    """Seconds per training update and windows/s of each config (data loading excluded), in one process: one
    warm-up update each, then ``rounds`` rounds, each timing ``updates`` updates of every config in turn, so that
    a machine whose load changes slows them alike; the median over all rounds, and the ratio of each config's
    time per update to the first config's ("ratio_to_first")."""
    steps = [training_update(config, device, batch_size, seed) for config in configs]
    for update in steps:
        update()
    seconds: list[list[float]] = [[] for _ in configs]
    for _ in range(rounds):
        for update, timed in zip(steps, seconds):
            for _ in range(updates):
                _synchronize(device)
                started = time.perf_counter()
                update()
                _synchronize(device)
                timed.append(time.perf_counter() - started)
    medians = [statistics.median(timed) for timed in seconds]
    results = []
    for config, median in zip(configs, medians):
        size = batch_size or config.train.batch_size
        results.append({"config": config.name, "model": config.model_name,
                        "representation": config.representation.name, "device": str(device),
                        "threads": torch.get_num_threads(), "batch_size": size, "updates": updates * rounds,
                        "seconds_per_update": median, "windows_per_s": size / median,
                        "ratio_to_first": median / medians[0]})
    return results


def bench_sample(run: Run, device: torch.device, samplers=DEFAULT_SAMPLERS, samples: int = 1,
                 aggregate: str = "mean", configured: bool = False, min_repeats: int = 3,
                 min_seconds: float = 1.0, seed: int = 0) -> dict:
    """Batch-1 latency (ms, median of repeats) of ``Run.predict`` for one window of every agent (random, on the
    run's tree): encode, normalize, sample, aggregate, decode. Each (sampler, steps) runs once to warm up, then
    at least ``min_repeats`` times and for at least ``min_seconds``. Deterministic models are timed once, under
    the key "direct".
    configured: also time the run's own sampler and steps (its config's [sample]), key "configured"."""
    generator = torch.Generator().manual_seed(seed)
    frames = run.protocol.observed + run.protocol.future
    parents = run.codec.representation.parents  # a loaded run's own tree and agents, e.g. a one-person dataset's
    states = tuple(random_states(1, frames, generator, parents).to(device) for _ in run.roles)
    own = (("configured", run.default_sampler, run.default_steps),) if configured else ()
    settings = own + tuple((f"{sampler}-{steps}", sampler, steps) for sampler, steps in samplers)
    if not run.model.is_stochastic:
        settings = (("direct", None, None),)
    latency = {}
    for key, sampler, steps in settings:
        def predict() -> None:
            run.predict(*states, samples=samples, steps=steps, sampler=sampler, aggregate=aggregate)

        predict()
        seconds: list[float] = []
        while len(seconds) < min_repeats or sum(seconds) < min_seconds:
            _synchronize(device)
            started = time.perf_counter()
            predict()
            _synchronize(device)
            seconds.append(time.perf_counter() - started)
        latency[key] = 1000 * statistics.median(seconds)
    return {"run": run.name, "model": run.config.model_name if run.config else run.name,
            "representation": run.representation, "device": str(device), "threads": torch.get_num_threads(),
            "samples": samples, "aggregate": aggregate,
            "configured": f"{run.default_sampler}-{run.default_steps}" if configured else None,
            "latency_ms": latency}


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
