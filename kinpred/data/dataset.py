"""A dataset description (``dataset.toml`` beside ``manifest.csv``) for any BVH recordings, one or two people.

``dataset.toml``::

    name = "my-walks"
    unit = "cm"            # m, cm, mm, inch, or meters per file unit (CMU: 0.0564)
    up = "y"               # the files' up axis, y or z (z-up data is turned to kinpred's y-up at load)
    pelvis = "Hips"        # optional: the joint the metrics align on (default: found in the tree)
    [[agents]]             # one or two, in order; role names are free
    role = "person"
    column = "file"        # the manifest column with this agent's BVH file
    [splits]
    column = "group"       # the manifest column that decides the split
    train = ["s01", ...]   # ... by lists of its values; without lists the column holds train/val/test
    [skeleton]             # optional: the files are position files (CSV/NPZ), not BVH (kinpred.data.keypoints);
    pelvis = "pelvis"      # the table of kinpred.data.keypoints without unit and up (the top-level ones)
    [skeleton.parents]
    ...
    [fit]                  # optional, with [skeleton]: how positions become motion (PositionFitSpec)
    tolerance_mm = 10.0

The manifest then has the columns ``take``, the agents' file columns, ``frames``, ``fps`` and any others
(such as a ``group`` or ``subject`` column). HHI-Assist is the built-in description :data:`HHI_ASSIST`
(its own manifest, roles CG/CR, tasks, maneuvers and official splits) and needs no file.
``draft_dataset`` (``kinpred index DIR --agents N [--skeleton S.toml]``) writes both files for a folder of BVH
files (or of position files; kinpred.data.keypoint_dataset turns their takes into window arrays).
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

from kinpred.choices import DEFAULT_PAIR_PATTERN, POSITION_FIT_TOLERANCE_MM, POSITION_PAIR_PATTERN
from kinpred.data.gaps import GapConfig
from kinpred.data.keypoints import KeypointSkeleton, read_keypoints, skeleton_from_table
from kinpred.data.manifest import parse_frames_and_fps, write_csv_atomically
from kinpred.errors import KinpredError
from kinpred.skeleton.bvh import UNITS, read_bvh_header, unit_scale
from kinpred.skeleton.skeleton import PLAUSIBLE_SIZE_M, rest_size_m
from kinpred.toml_config import typed_dataclass

DESCRIPTION_NAME = "dataset.toml"
MANIFEST_NAME = "manifest.csv"
DATASET_SPLITS = ("train", "val", "test")
# One file's rest-pose size may differ from the dataset's median by this factor (children, adults), no more.
MAX_SIZE_RATIO = 1.8


@dataclass(frozen=True)
class AgentSpec:
    """One agent: its role name, the manifest column holding its file (relative to the dataset) and, for
    position files, optionally the manifest column naming its subject: the takes of one subject (in any
    agent's column) share one skeleton, fitted over all their valid frames; without it each take's agent is
    a subject of its own."""

    role: str
    column: str
    subject: str | None = None


@dataclass(frozen=True)
class SplitSpec:
    """The split of every take: the value of ``column`` in ``train``/``val``/``test``, or, with no lists,
    the column's value itself (train, val or test)."""

    column: str = "split"
    train: tuple[str, ...] = ()
    val: tuple[str, ...] = ()
    test: tuple[str, ...] = ()

    @property
    def by_lists(self) -> bool:
        return bool(self.train or self.val or self.test)


@dataclass(frozen=True)
class PositionFitSpec:
    """How a keypoint dataset's position files become motion (``[fit]``; README "Bring your own keypoints").

    tolerance_mm: a take whose fit residual p95 (any agent) exceeds it is flagged; max_gap_s: longest gap
    filled; min_confidence: samples below it are missing; min_segment_s: shorter runs of valid frames are
    dropped; positions_only: ignore the files' orientations (fit by IK); refine: with orientations, also
    refine the rotations by IK toward the positions (kinpred.data.gaps, kinpred.skeleton.fit).
    """

    tolerance_mm: float = POSITION_FIT_TOLERANCE_MM
    max_gap_s: float = GapConfig.max_gap_s
    min_confidence: float = GapConfig.min_confidence
    min_segment_s: float = GapConfig.min_segment_s
    positions_only: bool = False
    refine: bool = False


_FIT_RANGES = {("fit", "tolerance_mm"): (lambda v: v > 0, "positive"),
               ("fit", "max_gap_s"): (lambda v: v >= 0, ">= 0"), ("fit", "min_segment_s"): (lambda v: v >= 0, ">= 0")}


@dataclass(frozen=True)
class DatasetDescription:
    """What kinpred needs to know about a dataset's files (see the module docstring).

    skeleton: for position files, their skeleton (kinpred.data.keypoints, with this unit and up); None for BVH
    files; fit: how positions become motion.
    """

    name: str = "dataset"
    agents: tuple[AgentSpec, ...] = (AgentSpec("person", "file"),)
    unit: str | float = "m"
    up: Literal["y", "z"] = "y"
    pelvis: str | None = None
    splits: SplitSpec = field(default_factory=SplitSpec)
    builtin: bool = False
    skeleton: KeypointSkeleton | None = None
    fit: PositionFitSpec = field(default_factory=PositionFitSpec)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(agent.role for agent in self.agents)


HHI_ASSIST = DatasetDescription("HHI-Assist", (AgentSpec("CG", "cg_file"), AgentSpec("CR", "cr_file")), "m", "y",
                                "Hips", SplitSpec("pair"), builtin=True)


@dataclass(frozen=True)
class DatasetTake:
    """One take of a described dataset: its files (one per agent, relative paths), manifest values and, per
    agent, the manifest column naming its subject (None where there is none)."""

    take: str
    files: tuple[str, ...]
    frames: int
    fps: float
    values: dict[str, str] = field(default_factory=dict, compare=False)
    subject_columns: tuple[str | None, ...] = field(default=(), compare=False)

    @property
    def name(self) -> str:
        return self.take

    def subjects(self, roles: tuple[str, ...]) -> tuple[str, ...]:
        """A name per agent for exported files: its subject column's value, else ``<take>-<role>``."""
        columns = self.subject_columns or (None,) * len(roles)
        return tuple(self.values[column] if column else f"{self.take}-{role.lower()}"
                     for role, column in zip(roles, columns))


def dataset_state(description: DatasetDescription) -> dict:
    """What a checkpoint keeps of a description, so that new files are read as the training data were."""
    state = {"name": description.name, "roles": list(description.roles), "unit": description.unit,
             "up": description.up, "pelvis": description.pelvis, "builtin": description.builtin}
    if description.skeleton is not None:
        state.update(skeleton=skeleton_table(description.skeleton), fit=asdict(description.fit))
    return state


def description_from_state(state: dict | None) -> DatasetDescription:
    """The description of :func:`dataset_state` (HHI-Assist for checkpoints that have none); the agents'
    manifest columns are not kept (a run reads files given to it)."""
    if state is None or state.get("builtin"):
        return HHI_ASSIST
    agents = tuple(AgentSpec(role, f"{role.lower()}_file") for role in state["roles"])
    skeleton = state.get("skeleton")
    if skeleton is not None:
        skeleton = skeleton_from_table({**skeleton, "unit": state["unit"], "up": state["up"]})
    return DatasetDescription(state["name"], agents, state["unit"], state["up"], state["pelvis"],
                              skeleton=skeleton, fit=PositionFitSpec(**state.get("fit", {})))


def skeleton_table(skeleton: KeypointSkeleton) -> dict:
    """The ``[skeleton]`` table of a dataset description (no unit and up: the description's own)."""
    table: dict = {"pelvis": skeleton.names[0],
                   "parents": {name: skeleton.names[skeleton.parents[skeleton.names.index(name)]]
                               for name in skeleton.declared[1:]}}
    if skeleton.heading is not None:
        table["heading"] = [skeleton.names[j] for j in skeleton.heading]
    if skeleton.fps is not None:
        table["fps"] = skeleton.fps
    return table


def _keypoint_skeleton(table, top: DatasetDescription, path: Path) -> KeypointSkeleton:
    """The ``[skeleton]`` table read with the description's unit and up (which it must not contradict)."""
    if not isinstance(table, dict):
        raise KinpredError("[skeleton] must be a table", path=path)
    for key in ("unit", "up"):
        if key in table and table[key] != getattr(top, key):
            raise KinpredError(f"skeleton.{key}: {table[key]!r} differs from the dataset's {key} "
                               f"{getattr(top, key)!r}; give it once, at the top", path=path)
    if top.unit not in UNITS:
        raise KinpredError(f"unit: a dataset of position files has a unit among {', '.join(UNITS)}, got "
                           f"{top.unit!r}", path=path)
    return skeleton_from_table({**table, "unit": top.unit, "up": top.up}, path)


def _check_description(description: DatasetDescription, path: Path) -> DatasetDescription:
    if len(description.agents) not in (1, 2):
        raise KinpredError(f"agents: one or two agents, got {len(description.agents)}", path=path)
    for key, values in (("agents.role", description.roles), ("agents.column", [a.column for a in description.agents])):
        if len(set(values)) != len(values) or not all(values):
            raise KinpredError(f"{key}: names must be non-empty and distinct, got {list(values)}", path=path)
    if description.skeleton is None and any(agent.subject for agent in description.agents):
        raise KinpredError("agents.subject: only for position files (a [skeleton] table); a BVH file has its "
                           "subject's offsets", path=path)
    try:
        unit_scale(description.unit)
    except KinpredError as error:
        raise KinpredError(f"unit: {error.message}", path=path) from None
    lists = {name: getattr(description.splits, name) for name in DATASET_SPLITS}
    seen: dict[str, str] = {}
    for split, groups in lists.items():
        for group in groups:
            if group in seen:
                raise KinpredError(f"splits: {group!r} is in both {seen[group]} and {split}", path=path)
            seen[group] = split
    return description


def load_description(path: str | Path) -> DatasetDescription:
    """Read ``dataset.toml``; an unknown key, a bad type or value raises KinpredError naming the key."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise KinpredError(f"cannot read: {error.strerror}", path=path) from None
    except tomllib.TOMLDecodeError as error:
        raise KinpredError(f"not valid TOML: {error}", path=path) from None
    agents = document.pop("agents", None)
    if not isinstance(agents, list) or not agents:
        raise KinpredError("agents: expected one or two [[agents]] tables with role and column", path=path)
    specs = tuple(typed_dataclass(AgentSpec, table, f"agents[{i}]", path) for i, table in enumerate(agents))
    splits = typed_dataclass(SplitSpec, document.pop("splits", {}), "splits", path)
    skeleton_document, fit_document = document.pop("skeleton", None), document.pop("fit", None)
    top = typed_dataclass(DatasetDescription, document, "dataset", path)
    if top.builtin:
        raise KinpredError("builtin: only for kinpred's own description of HHI-Assist", path=path)
    if fit_document is not None and skeleton_document is None:
        raise KinpredError("[fit] goes with a [skeleton] table (position files)", path=path)
    skeleton = None if skeleton_document is None else _keypoint_skeleton(skeleton_document, top, path)
    fit = typed_dataclass(PositionFitSpec, fit_document or {}, "fit", path, _FIT_RANGES)
    return _check_description(DatasetDescription(top.name, specs, top.unit, top.up, top.pelvis, splits,
                                                 skeleton=skeleton, fit=fit), path)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def write_description(path: str | Path, description: DatasetDescription) -> Path:
    """Write ``description`` as TOML that :func:`load_description` reads back to an equal description."""
    path = Path(path)
    lines = [f"name = {_toml(description.name)}", f"unit = {_toml(description.unit)}",
             f"up = {_toml(description.up)}"]
    if description.pelvis is not None:
        lines.append(f"pelvis = {_toml(description.pelvis)}")
    for agent in description.agents:
        lines += ["", "[[agents]]", f"role = {_toml(agent.role)}", f"column = {_toml(agent.column)}"]
        lines += [] if agent.subject is None else [f"subject = {_toml(agent.subject)}"]
    lines += ["", "[splits]", f"column = {_toml(description.splits.column)}"]
    lines += [f"{name} = {_toml(list(getattr(description.splits, name)))}" for name in DATASET_SPLITS
              if description.splits.by_lists]
    if description.skeleton is not None:
        table = skeleton_table(description.skeleton)
        parents = table.pop("parents")
        lines += ["", "[skeleton]", *(f"{key} = {_toml(value)}" for key, value in table.items()),
                  "", "[skeleton.parents]", *(f"{_toml(joint)} = {_toml(parent)}" for joint, parent in parents.items()),
                  "", "[fit]", *(f"{key} = {_toml(value)}" for key, value in asdict(description.fit).items())]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def read_dataset_manifest(path: str | Path, description: DatasetDescription) -> list[DatasetTake]:
    """The takes of a described dataset's ``manifest.csv``; errors name the line (missing file, bad number,
    a take listed twice, a split value that is not train/val/test)."""
    path = Path(path)
    required = ["take", *(agent.column for agent in description.agents), "frames", "fps",
                *(agent.subject for agent in description.agents if agent.subject)]
    if not description.splits.by_lists:
        required.append(description.splits.column)
    takes: list[DatasetTake] = []
    try:
        with open(path, newline="", encoding="utf-8") as file:
            reader = csv.DictReader(file)
            columns = list(reader.fieldnames or ())
            missing = [column for column in dict.fromkeys(required + [description.splits.column]) if column not in columns]
            if missing:
                raise KinpredError(f"missing column(s) {', '.join(missing)} (has {', '.join(columns)})", path, 1)
            seen: dict[str, int] = {}
            for row in reader:
                takes.append(_dataset_row(row, description, path, reader.line_num, seen))
    except FileNotFoundError:
        raise KinpredError("no such manifest", path=path) from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise KinpredError(f"cannot read manifest: {error}", path=path) from None
    return takes


def _dataset_row(row: dict, description: DatasetDescription, path: Path, line: int,
                 seen: dict[str, int]) -> DatasetTake:
    if None in row or None in row.values():
        raise KinpredError(f"expected {len(row)} values", path, line)
    name = row["take"].strip()
    if not name:
        raise KinpredError("take is empty", path, line)
    if name in seen:
        raise KinpredError(f"take {name} is listed twice (also line {seen[name]})", path, line)
    seen[name] = line
    files = tuple(row[agent.column].strip() for agent in description.agents)
    empty = [agent.subject for agent in description.agents if agent.subject and not row[agent.subject].strip()]
    if empty:
        raise KinpredError(f"{empty[0]} is empty: name the subject", path, line)
    for agent, file in zip(description.agents, files):
        if not (path.parent / file).is_file():
            raise KinpredError(f"{agent.column} {file!r} does not exist under {path.parent}", path, line)
    frames, fps = parse_frames_and_fps(row, path, line)
    if not description.splits.by_lists and row[description.splits.column].strip() not in DATASET_SPLITS:
        raise KinpredError(f"{description.splits.column} must be one of {', '.join(DATASET_SPLITS)}, got "
                           f"{row[description.splits.column]!r}", path, line)
    return DatasetTake(name, files, frames, fps, {k: v.strip() for k, v in row.items()},
                       tuple(agent.subject for agent in description.agents))


def write_dataset_manifest(path: str | Path, takes: list[DatasetTake], columns: list[str]) -> None:
    """Write ``takes`` with ``columns`` (values from each take's ``values``), atomically."""
    write_csv_atomically(path, columns, ([take.values.get(column, "") for column in columns] for take in takes))


def dataset_split(takes: list[DatasetTake], split: str, description: DatasetDescription) -> list[DatasetTake]:
    """The takes of ``split`` (train, val or test) by the description's [splits]."""
    if split not in DATASET_SPLITS:
        raise KinpredError(f"unknown split {split!r}; a described dataset has {', '.join(DATASET_SPLITS)}")
    column = description.splits.column
    if description.splits.by_lists:
        chosen = set(getattr(description.splits, split))
        return [take for take in takes if take.values.get(column) in chosen]
    return [take for take in takes if take.values.get(column) == split]


def draft_split(groups: list[str]) -> dict[str, tuple[str, ...]]:
    """A deterministic 80/10/10 split of ``groups`` (at least 3): ordered by the sha1 of their names,
    the first tenth (at least one) is test, the next val, the rest train."""
    unique = sorted(set(groups))
    if len(unique) < 3:
        raise KinpredError(f"an 80/10/10 split needs at least 3 groups, got {len(unique)} ({', '.join(unique)}); "
                           "split by another column (--split-by take) or write [splits] by hand")
    ordered = sorted(unique, key=lambda g: hashlib.sha1(g.encode()).hexdigest())
    tenth = max(1, round(len(ordered) / 10))
    return {"test": tuple(sorted(ordered[:tenth])), "val": tuple(sorted(ordered[tenth:2 * tenth])),
            "train": tuple(sorted(ordered[2 * tenth:]))}


def check_dataset_files(root: Path, takes: list[DatasetTake], description: DatasetDescription) -> list[str]:
    """Read every file's header; all must have one skeleton tree (names and parents) and a plausible size in
    the description's unit, each take's files one frame rate. Raise KinpredError naming the first file that
    does not; return warnings (frame counts of a take's files that differ, trimmed)."""
    import numpy as np

    reference, sizes, warnings = None, [], []
    for take in takes:
        headers = []
        for file in take.files:
            skeleton, frames, fps = read_bvh_header(root / file, description.unit)
            tree = (skeleton.names, skeleton.parents)
            if reference is None:
                reference = (tree, file)
            elif tree != reference[0]:
                raise KinpredError(f"its skeleton ({skeleton.num_joints} joints {skeleton.names[0]}..) differs from "
                                   f"{reference[1]}'s ({len(reference[0][0])} joints); one dataset, one skeleton",
                                   path=root / file)
            size = rest_size_m(skeleton)
            low, high = PLAUSIBLE_SIZE_M
            if not low <= size <= high:
                raise KinpredError(f"with unit {description.unit!r} this skeleton measures {size:.3g} m across; "
                                   "a person measures about 1-2 m: is the unit right?", path=root / file)
            sizes.append((size, file))
            headers.append((frames, fps, file))
        if len({fps for _, fps, _ in headers}) > 1:
            raise KinpredError(f"take {take.take}: its files have different frame rates "
                               f"({', '.join(f'{fps:g}' for _, fps, _ in headers)} fps)", path=root / headers[-1][2])
        if take.frames > min(frames for frames, _, _ in headers):
            raise KinpredError(f"take {take.take}: manifest.csv says {take.frames} frames, the files have "
                               f"{min(frames for frames, _, _ in headers)}", path=root / headers[0][2])
        if take.fps != headers[0][1]:
            raise KinpredError(f"take {take.take}: manifest.csv says {take.fps:g} fps, the files "
                               f"{headers[0][1]:g} fps", path=root / headers[0][2])
    median = float(np.median([size for size, _ in sizes])) if sizes else 0.0
    for size, file in sizes:
        if max(size / median, median / size) > MAX_SIZE_RATIO:
            raise KinpredError(f"its skeleton measures {size:.3g} m across, the dataset's median {median:.3g} m: "
                               "a different length unit in one dataset?", path=root / file)
    return warnings


POSITION_SUFFIXES = (".csv", ".npz")


def data_files(root: Path, suffixes: tuple[str, ...] = (".bvh",)) -> list[Path]:
    """The files ending in ``suffixes`` under ``root`` (relative paths), not in hidden folders such as the
    cache, and not the manifest."""
    return sorted(path.relative_to(root) for path in root.rglob("*")
                  if path.suffix.lower() in suffixes and path.is_file() and path != root / MANIFEST_NAME
                  and not any(part.startswith(".") for part in path.relative_to(root).parts))


def _frames_and_fps(path: Path, unit, skeleton: KeypointSkeleton | None) -> tuple[int, float]:
    """A BVH file's (frames, fps) from its header, a position file's by reading it."""
    if skeleton is None:
        _, frames, fps = read_bvh_header(path, unit)
        return frames, fps
    recording = read_keypoints(path, skeleton)
    return recording.num_frames, recording.fps


def draft_dataset(root: str | Path, agents: int, unit: str | float = "m", up: str = "y",
                  split_by: str = "group", roles: tuple[str, ...] | None = None,
                  pair_pattern: str | None = None, skeleton: KeypointSkeleton | None = None
                  ) -> tuple[DatasetDescription, list[DatasetTake], list[str]]:
    """Draft the description, the takes and the manifest columns for the BVH files under ``root`` (or, with
    ``skeleton``, its position files, .csv or .npz; their unit and up axis are the skeleton's).

    One agent: every file is a take. Two agents: files are paired by ``pair_pattern`` (a regex on the file
    name with the groups ``take`` and ``agent``; the two agent values, sorted, are the agents in order;
    default ``<take>_<agent>.bvh``, or ``.csv``/``.npz``). Each take's ``group`` is its folder under ``root``
    (the take's name for files directly in ``root``); the split is a deterministic 80/10/10 by ``split_by``
    (a manifest column: group or take).
    """
    root = Path(root)
    if agents not in (1, 2):
        raise KinpredError(f"--agents must be 1 or 2, got {agents}")
    if skeleton is not None:
        unit, up = skeleton.unit, skeleton.up
        if up not in ("y", "z"):
            raise KinpredError(f"skeleton.up: a dataset's up axis is y or z, got {up!r}")
    pair_pattern = pair_pattern or (DEFAULT_PAIR_PATTERN if skeleton is None else POSITION_PAIR_PATTERN)
    files = data_files(root) if skeleton is None else data_files(root, POSITION_SUFFIXES)
    if not files:
        raise KinpredError("no BVH files found" if skeleton is None else "no position files (.csv, .npz) found",
                           path=root)
    if agents == 1:
        roles = roles or ("person",)
        grouped = {path.with_suffix("").as_posix(): {roles[0]: path} for path in files}
    else:
        grouped, tokens = _pair_files(root, files, pair_pattern)
        roles = roles or tokens
    if len(roles) != agents:
        raise KinpredError(f"--roles names {len(roles)} roles for {agents} agents")
    columns_of = {role: f"{_column_name(role)}_file" for role in roles}
    takes = []
    for name, by_role in sorted(grouped.items()):
        first = next(iter(by_role.values()))
        headers = [_frames_and_fps(root / path, unit, skeleton) for path in by_role.values()]
        values = {"take": name, "group": first.parts[0] if len(first.parts) > 1 else name,
                  "frames": str(min(h[0] for h in headers)), "fps": f"{headers[0][1]:g}"}
        values.update({columns_of[role]: by_role[token].as_posix()
                       for role, token in zip(roles, sorted(by_role))})
        takes.append(DatasetTake(name, tuple(values[columns_of[r]] for r in roles), int(values["frames"]),
                                 headers[0][1], values))
    columns = ["take", "group", *columns_of.values(), "frames", "fps"]
    if split_by not in columns:
        raise KinpredError(f"--split-by must be a manifest column ({', '.join(columns)}), got {split_by!r}")
    lists = draft_split([take.values[split_by] for take in takes])
    description = DatasetDescription(root.resolve().name, tuple(AgentSpec(r, columns_of[r]) for r in roles), unit,
                                     up, None, SplitSpec(split_by, lists["train"], lists["val"], lists["test"]),
                                     skeleton=skeleton)
    return _check_description(description, root / DESCRIPTION_NAME), takes, columns


def _column_name(role: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", role.lower()).strip("_") or "agent"


def _pair_files(root: Path, files: list[Path], pattern: str) -> tuple[dict, tuple[str, ...]]:
    """Files grouped into takes by ``pattern``: {take: {agent value: path}}, and the two agent values."""
    try:
        regex = re.compile(pattern)
    except re.error as error:
        raise KinpredError(f"--pair-pattern is not a regular expression: {error}") from None
    if not {"take", "agent"} <= set(regex.groupindex):
        raise KinpredError("--pair-pattern needs the named groups (?P<take>...) and (?P<agent>...)")
    grouped: dict[str, dict[str, Path]] = {}
    for path in files:
        match = regex.fullmatch(path.name)
        if match is None:
            raise KinpredError(f"file name does not match the pair pattern {pattern!r}", path=root / path)
        take = (path.parent / match["take"]).as_posix()
        if match["agent"] in grouped.setdefault(take, {}):
            raise KinpredError(f"take {take} has two files of agent {match['agent']}", path=root / path)
        grouped[take][match["agent"]] = path
    tokens = tuple(sorted({agent for by_agent in grouped.values() for agent in by_agent}))
    if len(tokens) != 2:
        raise KinpredError(f"the pair pattern finds {len(tokens)} agents ({', '.join(tokens)}); expected 2")
    for take, by_agent in grouped.items():
        if len(by_agent) != 2:
            raise KinpredError(f"take {take} has only the file of agent {next(iter(by_agent))}", path=root)
    return grouped, tokens
