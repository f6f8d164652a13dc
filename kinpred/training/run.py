"""A trained (or parameter-free) predictor ready to use: states in, predicted future states out.

``load_run(run_dir)`` rebuilds a run from its checkpoint; ``baseline_run("zero_vel", protocol)`` wraps
a parameter-free baseline in the same interface, so evaluation, export and prediction treat both alike.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import torch

from kinpred.choices import BASELINES
from kinpred.data.dataset import HHI_ASSIST
from kinpred.devices import resolve_device
from kinpred.errors import KinpredError
from kinpred.skeleton.hhi import HHI_PARENTS
from kinpred.skeleton.skeleton import AgentState
from kinpred.training.checkpoint import CHECKPOINT_NAME, load_run_checkpoint
from kinpred.training.config import DataConfig, RepresentationConfig, RunConfig, config_from_dict

AGGREGATES = ("mean", "median", "none")


def window_masks(frames: int, observed: int, delay: int | None, agents: int = 2) -> torch.Tensor:
    """(M, T, A) observation masks: M = 1 (the plain setting, ``delay`` None) or M = A (delayed coupling,
    mask a predicts agent a with its partners observed ``delay`` frames longer)."""
    from kinpred.models.masks import delayed_masks, observed_mask

    if delay is None:
        return observed_mask(frames, observed, agents)[None]
    return delayed_masks(frames, observed, delay, agents)


def partnered_windows(windows, config: RunConfig | None):
    """The windows (a :class:`kinpred.data.WindowSet`) as a run of ``config`` sees them, in training and in every
    evaluation: with ``data.partners = "strangers"`` each partner a stranger
    (:meth:`kinpred.data.WindowSet.with_stranger_partners`); as they are otherwise and for baselines (None)."""
    if config is None or config.data.partners == "recorded" or windows is None:
        return windows
    return windows.with_stranger_partners()


def recorded_partner_note(run) -> str | None:
    """What a prediction of one take by ``run`` should tell its user when the run was trained with stranger partners
    (``data.partners = "strangers"``, a diagnostic): it sees the take's recorded partner, unlike in training and
    evaluation. None for any other run."""
    if run.config is None or run.config.data.partners == "recorded":
        return None
    return (f"run {run.name} was trained with stranger partners (data.partners = \"strangers\", a diagnostic "
            "without the partner's information); this prediction sees the take's recorded partner")


def run_model(config: RunConfig, representation, observed: int, future: int, agents: int):
    """The untrained predictor of ``config`` for windows of observed + future frames of ``agents`` agents: one
    model, or one per target agent (``data.delayed_networks = "per_agent"``)."""
    from kinpred.models import PerAgentModels, build_model

    def build():
        return build_model(config.model_name, config.model, representation.dim, representation.token_slices,
                           observed, future, agents)

    return PerAgentModels(build, agents) if config.data.delayed_networks == "per_agent" else build()


def predict_features(model, window: torch.Tensor, masks: torch.Tensor, samples: int, steps: int | None,
                     sampler: str) -> torch.Tensor:
    """(B, N, T, A, D) predicted normalized features from window (B, T, A, D) and masks (M, T, A).

    With M = 1 every agent comes from the one prediction; with M = A (delayed coupling) agent a comes
    from the prediction under mask a. Unobserved entries are zeroed first, so nothing about the future
    can reach the model, whatever it reads.
    """
    batch = window.shape[0]
    outputs = []
    for mask in masks:
        mask = mask.to(window.device).expand(batch, -1, -1)
        visible = torch.where(mask[..., None], window, torch.zeros((), dtype=window.dtype, device=window.device))
        outputs.append(model.predict(visible, mask, samples=samples, steps=steps, sampler=sampler))
    if len(outputs) == 1:
        return outputs[0]
    return torch.stack([outputs[a][:, :, :, a] for a in range(len(outputs))], dim=3)


def aggregate_samples(features: torch.Tensor, aggregate: str) -> torch.Tensor:
    """(B, N, T, A, D) samples combined to (B, 1, T, A, D) by "mean" or "median", or left as they are ("none")."""
    from kinpred.models import aggregate_samples as combine

    if aggregate == "none":
        return features
    if aggregate in ("mean", "median"):
        return combine(features, aggregate)[:, None]
    raise KinpredError(f"aggregate must be one of {', '.join(AGGREGATES)}, got {aggregate!r} "
                       "(the oracle best-of-N lives in kinpred.evaluation)")


@dataclass
class Run:
    """A predictor with its feature codec, normalization and protocol.

    name: the run's name; representation: the representation's name (``codec.representation`` is the
    object); config: the RunConfig it was trained with (None for baselines); normalizer: None = identity.
    """

    name: str
    model: torch.nn.Module
    codec: object
    normalizer: object | None
    protocol: object
    config: RunConfig | None = None
    delay_frames: int | None = None  # None: the config's default delay (0.5 s) at the protocol rate
    default_sampler: str = "ddim"
    default_steps: int | None = None
    device: torch.device = torch.device("cpu")
    roles: tuple[str, ...] = HHI_ASSIST.roles  # the roles of ``dataset``; with none, HHI-Assist's
    joint_names: tuple[str, ...] | None = None
    dataset: dict | None = None  # kinpred.data.dataset.dataset_state of the training data; None: HHI-Assist

    @property
    def representation(self) -> str:
        return self.codec.representation.name

    @property
    def rotations(self) -> str | None:
        """The frame of an angle representation's rotations ("local" or "global"); None for positions."""
        return self.codec.representation.rotations

    @property
    def joint_positions(self) -> bool:
        """Whether an angle representation's features hold the joints' positions too (False for positions)."""
        return self.codec.representation.joint_positions

    @property
    def delay(self) -> int:
        """Frames the partner is observed longer under delayed coupling."""
        if self.delay_frames is not None:
            return self.delay_frames
        return self.protocol.seconds_to_frames(DataConfig().delay_s)

    def predict(self, *states: AgentState, samples: int = 1, steps: int | None = None,
                sampler: str | None = None, aggregate: str = "mean",
                delayed: bool = False) -> tuple[AgentState, ...]:
        """Predict the future of every agent (HHI-Assist: cg, cr) from whole windows in the world frame.

        states: one per agent, (B, T = observed + future, ...) frames; only the observed frames are read
        (and, when ``delayed``, the partner's next ``delay`` frames).
        Returns the agents' future states (B, F, ...) in the world frame, or (B, N, F, ...) for
        aggregate="none". Samples are aggregated in feature space, then decoded.
        """
        return self.predict_with_samples(*states, samples=samples, steps=steps, sampler=sampler,
                                         aggregates=(aggregate,), delayed=delayed)[0]

    def predict_with_samples(self, *states: AgentState, samples: int = 1, steps: int | None = None,
                             sampler: str | None = None, aggregates: tuple[str, ...] = ("mean", "none"),
                             delayed: bool = False) -> list[tuple[AgentState, ...]]:
        """:meth:`predict` for each of ``aggregates`` from ONE draw of the N samples (e.g. the single
        prediction and the samples it came from)."""
        observed, future = self.protocol.observed, self.protocol.future
        frames = states[0].positions.shape[-3]
        if states[0].positions.ndim != 4 or frames != observed + future:
            raise KinpredError(f"run {self.name}: expected windows of shape (B, {observed + future}, J, 3), "
                               f"got {tuple(states[0].positions.shape)}")
        if samples < 1:
            raise KinpredError(f"samples must be at least 1, got {samples}")
        if delayed and len(states) < 2:
            raise KinpredError("delayed coupling observes a partner longer: it needs two agents")
        states = tuple(state.to(self.device) for state in states)
        masks = window_masks(frames, observed, self.delay if delayed else None, len(states))
        outputs = []
        with torch.no_grad():
            features, transform = self.codec.encode(*states)
            window = features if self.normalizer is None else self.normalizer.normalize(features)
            self.model.eval()
            drawn = predict_features(self.model, window, masks, samples, steps or self.default_steps,
                                     sampler or self.default_sampler)
            per_sample = type(transform)(transform.rotation[:, None], transform.translation[:, None])
            for aggregate in aggregates:
                predicted = aggregate_samples(drawn, aggregate)
                if self.normalizer is not None:
                    predicted = self.normalizer.denormalize(predicted)
                decoded = self.codec.decode(predicted, *(state.offsets[:, None] for state in states), per_sample)
                futures = tuple(state.frames(slice(observed, None)) for state in decoded)
                if aggregate != "none":
                    futures = tuple(_drop_sample_axis(state) for state in futures)
                outputs.append(futures)
        return outputs


def _drop_sample_axis(state: AgentState) -> AgentState:
    """(B, 1, ...) -> (B, ...) for every tensor of the state."""
    squeeze = lambda t: None if t is None else t.squeeze(1)  # noqa: E731
    offsets = state.offsets.squeeze(1) if state.offsets.ndim == 4 else state.offsets
    return AgentState(squeeze(state.positions), squeeze(state.root_translation),
                      squeeze(state.local_rotations), offsets)


def make_codec(representation: RepresentationConfig, parents, observed: int, agents: int = 2):
    """The pair codec of a run config's ``[representation]`` for the tree ``parents``."""
    from kinpred.representations import PairCodec, get_representation

    return PairCodec(get_representation(representation.name, tuple(parents), representation.projection,
                                        representation.rotations, representation.joint_positions),
                     observed, agents)


def load_run(run_dir: str | Path, device: str | torch.device = "cpu") -> Run:
    """The run trained into ``run_dir`` (its ``checkpoint.pt``), on ``device``, in eval mode."""
    from kinpred.data.protocol import Protocol
    from kinpred.representations import Normalizer

    run_dir = Path(run_dir)
    device = resolve_device(device)
    state = load_run_checkpoint(run_dir / CHECKPOINT_NAME)
    config = config_from_dict(tomllib.loads(state["config_toml"]), run_dir / CHECKPOINT_NAME)
    protocol = Protocol(**state["protocol"])
    roles = tuple(state.get("roles", HHI_ASSIST.roles))  # checkpoints before kinpred took any data: HHI-Assist
    codec = make_codec(config.representation, state["parents"], protocol.observed, len(roles))
    representation = codec.representation
    model = run_model(config, representation, protocol.observed, protocol.future, len(roles))
    model.load_state_dict(state["model"])
    model.to(device).eval()
    normalizer = Normalizer.from_state_dict(state["normalizer"])  # on the CPU: it moves to the features' device
    names = state.get("joint_names")
    return Run(config.name, model, codec, normalizer, protocol, config, config.data.delay_frames,
               config.sample.sampler, config.sample.steps, device, roles, None if names is None else tuple(names),
               state.get("dataset"))


def baseline_run(name: str, protocol=None, parents=HHI_PARENTS, device: str | torch.device = "cpu",
                 roles: tuple[str, ...] = HHI_ASSIST.roles) -> Run:
    """Zero-Vel or Const-Vel on the position representation, with the Run interface (no normalization:
    both baselines are affine-equivariant, so normalizing would not change their predictions); one agent
    per role (a dataset's ``WindowSet.roles``) on the tree ``parents`` (by default HHI-Assist's tree and
    roles, for callers without a dataset)."""
    from kinpred.data.protocol import Protocol
    from kinpred.models import MODEL_CONFIGS, build_model

    if name not in BASELINES:
        raise KinpredError(f"baseline must be one of {', '.join(BASELINES)}, got {name!r}")
    protocol = Protocol() if protocol is None else protocol
    codec = make_codec(RepresentationConfig(), parents, protocol.observed, len(roles))
    representation = codec.representation
    model = build_model(name, MODEL_CONFIGS[name](), representation.dim, representation.token_slices,
                        protocol.observed, protocol.future, agents=len(roles))
    device = resolve_device(device)
    return Run(name, model.to(device), codec, None, protocol, None, None, "ddim", None, device, tuple(roles))
