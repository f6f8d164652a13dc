"""The run configuration: typed dataclasses read from and written to TOML.

A config file has top-level ``name`` and ``seed`` and the sections ``[data]``, ``[representation]``,
``[model]`` (``name = "idd"`` plus the fields of that model's config dataclass,
``kinpred.models.MODEL_CONFIGS[name]``), ``[losses]`` (``kinpred.losses.LossWeights``), ``[train]`` and
``[sample]``. Every key is checked against the dataclass it fills: an unknown key or a value of the wrong
type raises :class:`KinpredError` naming the file and the key. A key left out takes the default.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from kinpred.errors import KinpredError
from kinpred.toml_config import convert as _convert
from kinpred.toml_config import range_violation as _range_violation
from kinpred.toml_config import typed_dataclass

REPRESENTATIONS = ("position", "rotmat", "rot6d", "quat")
SPLITS = ("train", "val", "test", "generalization_train", "generalization_test", "pretrain")


@dataclass(frozen=True)
class DataConfig:
    """Windowing protocol and which windows to train on.

    observed, future: frames at ``fps``; observed_s, future_s: the same in seconds, which, when given,
        set observed and future (round(seconds * fps)).
    source_fps: the default recording rate; each take is resampled from its own rate to ``fps``.
    delay_s: how much longer the partner is observed under delayed coupling (the paper's 0.5 s), turned into
        frames at ``fps`` (12 at 24 fps).
    delayed_networks: under delayed coupling, "one" network predicts every target agent (its mask tells which)
        or "per_agent": each target agent has a network of its own (kinpred.models.per_agent).
    max_train_windows: use only this many training windows (evenly spaced over the split), None = all.
    max_val_windows: validation windows scored after each validation epoch (evenly spaced), None = all.
    partners: "recorded" (each window's own), or "strangers": in training and in every evaluation of the run,
        each partner taken from another window and placed where the recorded partner stood
        (kinpred.data.WindowSet.with_stranger_partners): the model without its partner's information.
    """

    observed: int = 24
    future: int = 24
    fps: float = 24.0
    source_fps: float = 120.0
    stride: int = 3
    delayed: bool = False
    delay_s: float = 0.5
    delayed_networks: Literal["one", "per_agent"] = "one"
    train_split: Literal["train", "val", "test", "generalization_train", "generalization_test",
                         "pretrain"] = "train"
    val_split: Literal["train", "val", "test", "generalization_train", "generalization_test",
                       "pretrain"] = "val"
    max_train_windows: int | None = None
    max_val_windows: int | None = None
    partners: Literal["recorded", "strangers"] = "recorded"
    observed_s: float | None = None
    future_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("observed", "future"):
            seconds = getattr(self, f"{name}_s")
            if seconds is not None:
                frames = round(seconds * self.fps)
                if frames < 1:
                    raise KinpredError(f"{name}_s = {seconds} s is less than one frame at {self.fps:g} fps")
                object.__setattr__(self, name, frames)

    @property
    def delay_frames(self) -> int:
        return round(self.delay_s * self.fps)


@dataclass(frozen=True)
class RepresentationConfig:
    """rotations (angle representations): each joint's rotation relative to its parent ("local") or in the
    pair's canonical frame ("global"); joint_positions (angle representations): the features also hold each
    joint's pelvis-relative position, which the model sees and predicts beside the rotations, decoding reading
    the rotations only (kinpred.representations.RotationRepresentation)."""

    name: Literal["position", "rotmat", "rot6d", "quat"] = "position"
    projection: Literal["svd", "gram_schmidt"] = "svd"
    rotations: Literal["local", "global"] = "local"
    joint_positions: bool = False


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation. milestones are fractions of ``epochs`` at which the learning rate is multiplied by gamma;
    validation runs every ``val_every`` epochs. (No loader workers: windows are gathered from memory.)
    bf16: the denoiser under bf16 autocast; compile: torch.compile the denoiser (both for GPUs, default off;
    kinpred.training.precision). ema_decay > 0: the run predicts with an exponential moving average of the
    weights (kinpred.training.ema; 0 = the last weights). mirror: the share of training windows mirrored left to
    right (both agents alike; kinpred.skeleton.mirror; 0 = none)."""

    epochs: int = 50
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-5
    milestones: tuple[float, ...] = (0.75, 0.9)
    gamma: float = 0.1
    grad_clip: float = 1.0
    val_every: int = 1
    bf16: bool = False
    compile: bool = False
    ema_decay: float = 0.0
    mirror: float = 0.0


@dataclass(frozen=True)
class SampleConfig:
    """How a trained run predicts by default (``Run.predict`` and validation MPJPE)."""

    sampler: Literal["ddpm", "ddim"] = "ddim"
    steps: int = 10
    samples: int = 1
    aggregate: Literal["mean", "median"] = "mean"


def _default_loss_weights():
    from kinpred.losses import LossWeights

    return LossWeights()


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines a training run. ``model`` is an instance of ``MODEL_CONFIGS[model_name]``."""

    name: str = "run"
    seed: int = 0
    data: DataConfig = field(default_factory=DataConfig)
    representation: RepresentationConfig = field(default_factory=RepresentationConfig)
    model_name: str = "idd"
    model: Any = None
    losses: Any = field(default_factory=_default_loss_weights)
    train: TrainConfig = field(default_factory=TrainConfig)
    sample: SampleConfig = field(default_factory=SampleConfig)


# Value checks beyond types: (section, key) -> (predicate, what it must be).
_RANGES = {
    ("data", "observed"): (lambda v: v >= 1, "at least 1"),
    ("data", "future"): (lambda v: v >= 1, "at least 1"),
    ("data", "fps"): (lambda v: v > 0, "positive"),
    ("data", "source_fps"): (lambda v: v > 0, "positive"),
    ("data", "stride"): (lambda v: v >= 1, "at least 1"),
    ("data", "delay_s"): (lambda v: v >= 0, "non-negative"),
    ("data", "observed_s"): (lambda v: v is None or v > 0, "positive"),
    ("data", "future_s"): (lambda v: v is None or v > 0, "positive"),
    ("data", "max_train_windows"): (lambda v: v is None or v >= 1, "at least 1"),
    ("data", "max_val_windows"): (lambda v: v is None or v >= 1, "at least 1"),
    ("train", "epochs"): (lambda v: v >= 1, "at least 1"),
    ("train", "batch_size"): (lambda v: v >= 1, "at least 1"),
    ("train", "lr"): (lambda v: v > 0, "positive"),
    ("train", "weight_decay"): (lambda v: v >= 0, "non-negative"),
    ("train", "milestones"): (lambda v: all(0 < m <= 1 for m in v) and list(v) == sorted(v),
                              "increasing fractions in (0, 1]"),
    ("train", "gamma"): (lambda v: v > 0, "positive"),
    ("train", "grad_clip"): (lambda v: v > 0, "positive"),
    ("train", "val_every"): (lambda v: v >= 1, "at least 1"),
    ("train", "ema_decay"): (lambda v: 0.0 <= v < 1.0, "in [0, 1)"),
    ("train", "mirror"): (lambda v: 0.0 <= v <= 1.0, "in [0, 1]"),
    ("sample", "steps"): (lambda v: v >= 1, "at least 1"),
    ("sample", "samples"): (lambda v: v >= 1, "at least 1"),
}


def range_violation(section: str, key: str, value) -> str | None:
    """What ``value`` of ``section.key`` must be where it is out of its range (``_RANGES``); None where it is in
    range or the key has none."""
    return _range_violation(_RANGES, section, key, value)


def dataclass_from_dict(cls, values: dict, section: str, path: Path):
    """An instance of the dataclass ``cls`` from a TOML table; unknown keys, bad types and values out of
    their range (``_RANGES``) raise."""
    return typed_dataclass(cls, values, section, path, _RANGES)


_SECTIONS = ("data", "representation", "train", "sample")


def config_from_dict(document: dict, path: Path | str = "<config>") -> RunConfig:
    """A RunConfig from a parsed TOML document (see the module docstring for the layout)."""
    from kinpred.losses import LossWeights
    from kinpred.models import MODEL_CONFIGS
    from kinpred.representations import check_angle_options

    path = Path(path)
    known = {"name", "seed", "model", "losses", *_SECTIONS}
    for key in document:
        if key not in known:
            raise KinpredError(f"unknown key {key!r} (known: {', '.join(sorted(known))})", path=path)
    top = {k: _convert(document[k], t, k, path) for k, t in (("name", str), ("seed", int)) if k in document}
    sections = {s: dataclass_from_dict(typing.get_type_hints(RunConfig)[s], document.get(s, {}), s, path)
                for s in _SECTIONS}
    try:
        representation = sections["representation"]
        check_angle_options(representation.name, representation.rotations, representation.joint_positions)
    except KinpredError as error:
        raise KinpredError(f"representation.{error.message}", path=path) from None
    data = sections["data"]
    if data.delayed_networks == "per_agent" and not (data.delayed and data.delay_frames > 0):
        raise KinpredError("data.delayed_networks = 'per_agent' needs delayed coupling: data.delayed = true "
                           "and data.delay_s of at least one frame", path=path)
    model_table = dict(document.get("model", {}))
    model_name = model_table.pop("name", "idd")
    if model_name not in MODEL_CONFIGS:
        raise KinpredError(f"model.name must be one of {', '.join(map(repr, MODEL_CONFIGS))}, "
                           f"got {model_name!r}", path=path)
    model = dataclass_from_dict(MODEL_CONFIGS[model_name], model_table, "model", path)
    try:   # refused here, naming the file, not after the data are loaded
        model.validate(sections["data"].observed, sections["data"].future)
    except KinpredError as error:
        raise KinpredError(error.message, path=path) from None
    losses = dataclass_from_dict(LossWeights, document.get("losses", {}), "losses", path)
    return RunConfig(model_name=model_name, model=model, losses=losses, **top, **sections)


def load_config(path: str | Path) -> RunConfig:
    """Read a run config from a TOML file; bad files raise KinpredError naming the file and the key."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise KinpredError(f"cannot read config: {error.strerror}", path=path) from None
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise KinpredError(f"not valid TOML: {error}", path=path) from None
    return config_from_dict(document, path)


def config_to_dict(config: RunConfig) -> dict:
    """The TOML document of ``config``: plain values; None (TOML has no null) is written by leaving the
    key out, so only fields whose default is None may be None."""
    def table(instance) -> dict:
        for f in dataclasses.fields(instance):
            if getattr(instance, f.name) is None and f.default is not None:
                raise KinpredError(f"cannot save {type(instance).__name__}.{f.name} = None: its default is "
                                   f"{f.default!r}")
        return {f.name: _plain(getattr(instance, f.name)) for f in dataclasses.fields(instance)
                if getattr(instance, f.name) is not None}

    document = {"name": config.name, "seed": config.seed}
    for section in _SECTIONS[:2]:
        document[section] = table(getattr(config, section))
    document["model"] = {"name": config.model_name, **(table(config.model) if config.model is not None else {})}
    document["losses"] = table(config.losses)
    for section in _SECTIONS[2:]:
        document[section] = table(getattr(config, section))
    return document


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def dumps_toml(document: dict) -> str:
    """TOML text for a document of top-level scalars and one level of tables of scalars/arrays."""
    scalars = [f"{k} = {_toml_value(v)}" for k, v in document.items() if not isinstance(v, dict)]
    tables = [f"\n[{k}]\n" + "".join(f"{key} = {_toml_value(val)}\n" for key, val in v.items())
              for k, v in document.items() if isinstance(v, dict)]
    return "\n".join(scalars) + "\n" + "".join(tables)


def save_config(config: RunConfig, path: str | Path) -> Path:
    """Write ``config`` as TOML that :func:`load_config` reads back to an equal RunConfig."""
    path = Path(path)
    path.write_text(dumps_toml(config_to_dict(config)), encoding="utf-8")
    return path
