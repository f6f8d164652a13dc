"""Joint-position recordings (markerless keypoints, marker-based segments): the skeleton description and
the readers of the position format.

One file per take and agent, in one of two forms (README "Bring your own keypoints"):
- CSV: a ``frame`` (integer) or ``time`` (seconds) column, then ``<joint>_x,<joint>_y,<joint>_z`` for every
  joint, optionally ``<joint>_qx,_qy,_qz,_qw`` (orientation quaternion, for every joint or none) and
  ``<joint>_conf`` (confidence). Empty cells and ``nan`` are missing values; frame numbers (or times) that
  skip frames leave missing rows.
- NPZ: ``positions (F, J, 3)``, optional ``orientations (F, J, 4)`` (x, y, z, w), ``confidence (F, J)``,
  ``fps`` and ``joints`` (names; without it the joints are in the skeleton description's order).

The skeleton description (:class:`KeypointSkeleton`) is a TOML table (``[skeleton]``): ``pelvis`` (the root),
``[skeleton.parents]`` (``joint = "parent"`` for every other joint), ``unit``, ``up`` and optionally
``heading`` (a left and a right joint, e.g. the hips or shoulders) and ``fps``.
Readers return a :class:`KeypointRecording` in kinpred's world frame (meters, Y up), missing values NaN.
"""

from __future__ import annotations

import csv
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from kinpred.data.gaps import GapConfig, GapReport, fill_gaps, missing_mask
from kinpred.errors import KinpredError
from kinpred.skeleton.bvh import UNITS
from kinpred.skeleton.fit import FitConfig, SkeletonFit, fit_skeleton, rest_offsets
from kinpred.skeleton.rotations import quat_to_rotmat

UP_AXES = ("x", "y", "z")
POSITION_SUFFIXES = ("x", "y", "z")
QUATERNION_SUFFIXES = ("qx", "qy", "qz", "qw")
CONFIDENCE_SUFFIX = "conf"
# Rotation taking the recording's up axis to kinpred's +Y, a proper rotation (x, y, z columns).
_TO_Y_UP = {
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),  # (x, y, z) -> (x, z, -y)
    "x": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),  # (x, y, z) -> (-y, x, z)
}
# Sample times within this fraction of a frame of the frame grid count as on it.
_TIME_TOLERANCE = 0.25


@dataclass(frozen=True)
class KeypointSkeleton:
    """A position recording's skeleton.

    names: joints in depth-first order from the pelvis (the order of every array kinpred returns);
    parents: parent index per joint, -1 for the pelvis; declared: the joints in the TOML's order (the
    order of an NPZ without ``joints``); unit: length unit of the files (kinpred.skeleton.bvh.UNITS);
    up: the files' up axis, ``"x"``, ``"y"`` or ``"z"``; heading: (left, right) joint indices whose
    difference gives the body's lateral axis, or None; fps: frames per second when files do not say.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    declared: tuple[str, ...]
    unit: str = "m"
    up: str = "y"
    heading: tuple[int, int] | None = None
    fps: float | None = None

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)


def _depth_first(pelvis: str, parent_of: dict[str, str], key: str, path: Path | None) -> list[str]:
    """Joints in depth-first order from ``pelvis``; a joint that does not reach it is a cycle."""
    for joint in parent_of:
        seen, current = {joint}, parent_of[joint]
        while current != pelvis:
            if current not in parent_of:
                raise KinpredError(f"{key}.parents.{joint}: parent {current!r} is not a joint", path)
            if current in seen:
                raise KinpredError(f"{key}.parents.{joint}: the parents form a cycle through {current!r}", path)
            seen.add(current)
            current = parent_of[current]
    children: dict[str, list[str]] = {}
    for joint, parent in parent_of.items():
        children.setdefault(parent, []).append(joint)
    order, todo = [], [pelvis]
    while todo:
        joint = todo.pop()
        order.append(joint)
        todo.extend(reversed(children.get(joint, [])))
    return order


def skeleton_from_table(table: dict, path: str | Path | None = None, key: str = "skeleton") -> KeypointSkeleton:
    """The :class:`KeypointSkeleton` of a parsed TOML table ``table`` (found at ``key`` in the file
    ``path``); errors name the key."""
    path = None if path is None else Path(path)
    known = {"pelvis", "parents", "unit", "up", "heading", "fps"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise KinpredError(f"{key}.{unknown[0]}: unknown key (known: {', '.join(sorted(known))})", path)
    pelvis = table.get("pelvis")
    if not isinstance(pelvis, str) or not pelvis:
        raise KinpredError(f"{key}.pelvis: give the root joint's name", path)
    parent_of = table.get("parents")
    if not isinstance(parent_of, dict) or not parent_of:
        raise KinpredError(f"{key}.parents: give a table joint = \"parent\" for every joint but the pelvis", path)
    for joint, parent in parent_of.items():
        if not isinstance(parent, str):
            raise KinpredError(f"{key}.parents.{joint}: the parent must be a joint name", path)
        if len(joint.split()) != 1 or ":" in joint or "," in joint:
            raise KinpredError(f"{key}.parents.{joint}: joint names are single words without ':' or ','", path)
    if pelvis in parent_of:
        raise KinpredError(f"{key}.parents.{pelvis}: the pelvis is the root and has no parent", path)
    names = _depth_first(pelvis, parent_of, key, path)
    unit = table.get("unit", "m")
    if unit not in UNITS:
        raise KinpredError(f"{key}.unit: {unit!r} is not one of {', '.join(UNITS)}", path)
    up = table.get("up", "y")
    if up not in UP_AXES:
        raise KinpredError(f"{key}.up: {up!r} is not one of {', '.join(UP_AXES)}", path)
    heading = table.get("heading")
    if heading is not None:
        if (not isinstance(heading, list) or len(heading) != 2 or heading[0] == heading[1]
                or any(joint not in names for joint in heading)):
            raise KinpredError(f"{key}.heading: give two joints [left, right], e.g. the hips or shoulders", path)
        heading = (names.index(heading[0]), names.index(heading[1]))
    fps = table.get("fps")
    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, (int, float)) or not fps > 0):
        raise KinpredError(f"{key}.fps: must be a positive number", path)
    parents = tuple(-1 if joint == pelvis else names.index(parent_of[joint]) for joint in names)
    return KeypointSkeleton(tuple(names), parents, (pelvis, *parent_of), unit, up, heading,
                            None if fps is None else float(fps))


def load_skeleton(path: str | Path, key: str = "skeleton") -> KeypointSkeleton:
    """The skeleton description in the TOML file ``path`` (its table ``key``)."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise KinpredError(f"cannot read: {error.strerror}", path) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise KinpredError(f"not valid TOML: {error}", path) from None
    if not isinstance(document.get(key), dict):
        raise KinpredError(f"{key}: no [{key}] table", path)
    return skeleton_from_table(document[key], path, key)


@dataclass
class KeypointRecording:
    """One agent's take, in kinpred's world frame (meters, Y up).

    positions: (F, J, 3), NaN where missing; orientations: (F, J, 4) x, y, z, w world rotations of the
    joints' frames, NaN where missing, or None; confidence: (F, J) or None; joints in ``skeleton.names``
    order; fps; path: the file it came from.
    """

    skeleton: KeypointSkeleton
    positions: np.ndarray
    orientations: np.ndarray | None
    confidence: np.ndarray | None
    fps: float
    path: Path

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])


def _quat_multiply(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (..., 4), x, y, z, w."""
    (x1, y1, z1, w1), (x2, y2, z2, w2) = np.moveaxis(left, -1, 0), np.moveaxis(right, -1, 0)
    return np.stack([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2], axis=-1)


def _rotmat_quat(rotation: np.ndarray) -> np.ndarray:
    """(4,) x, y, z, w quaternion of a proper rotation matrix whose trace is not -1 (the up-axis turns)."""
    w = np.sqrt(1.0 + np.trace(rotation)) / 2
    return np.array([(rotation[2, 1] - rotation[1, 2]) / (4 * w), (rotation[0, 2] - rotation[2, 0]) / (4 * w),
                     (rotation[1, 0] - rotation[0, 1]) / (4 * w), w])


def to_world(skeleton: KeypointSkeleton, positions: np.ndarray,
             orientations: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Positions (F, J, 3) in the files' unit and up axis -> meters, Y up; orientations (F, J, 4) x, y, z, w
    changed to the same basis (q -> t q t⁻¹, t the turn to Y up): the joints' own axes are relabelled like
    the world's, so a joint frame that is upright in the file (its local up the file's up) is upright here
    (local +y up), and a file's rest pose facing its forward faces kinpred's (+z)."""
    turn = _TO_Y_UP[skeleton.up]
    # The turns permute axes and flip signs: done so, a NaN coordinate stays in its own axis.
    axes = np.abs(turn).argmax(axis=1)
    world = positions[..., axes] * turn[np.arange(3), axes] * UNITS[skeleton.unit]
    if orientations is not None:
        quat = _rotmat_quat(turn)
        inverse = quat * np.array([-1.0, -1.0, -1.0, 1.0])
        orientations = _quat_multiply(_quat_multiply(np.broadcast_to(quat, orientations.shape), orientations),
                                      np.broadcast_to(inverse, orientations.shape))
    return world, orientations


def _split_column(column: str) -> tuple[str, str]:
    joint, _, suffix = column.rpartition("_")
    return joint, suffix


def _column_layout(header: list[str], skeleton: KeypointSkeleton, path: Path,
                   line: int) -> dict[tuple[str, str], int]:
    """(joint, suffix) -> column index of the header (at ``line``); every skeleton joint needs x, y, z;
    quaternions for all or none."""
    layout: dict[tuple[str, str], int] = {}
    suffixes = (*POSITION_SUFFIXES, *QUATERNION_SUFFIXES, CONFIDENCE_SUFFIX)
    for column_index, column in enumerate(header[1:], start=1):
        joint, suffix = _split_column(column.strip())
        if suffix not in suffixes or not joint:
            raise KinpredError(f"column {column!r}: expected <joint>_{{{','.join(suffixes)}}}", path, line)
        if joint not in skeleton.names:
            raise KinpredError(f"column {column!r}: unknown joint {joint!r} (not in the skeleton description)",
                               path, line)
        if (joint, suffix) in layout:
            raise KinpredError(f"column {column!r} appears twice", path, line)
        layout[joint, suffix] = column_index
    for joint in skeleton.names:
        missing = [s for s in POSITION_SUFFIXES if (joint, s) not in layout]
        if missing:
            raise KinpredError(f"no column {joint}_{missing[0]}: every joint of the skeleton needs x, y, z", path, line)
    with_quaternions = [joint for joint in skeleton.names if any((joint, s) in layout for s in QUATERNION_SUFFIXES)]
    if with_quaternions:
        incomplete = [joint for joint in skeleton.names if any((joint, s) not in layout for s in QUATERNION_SUFFIXES)]
        if incomplete:
            raise KinpredError(f"joint {incomplete[0]!r} lacks some of _qx,_qy,_qz,_qw: give orientations for "
                               "every joint or none", path, line)
    return layout


def _parse_rows(rows: list[tuple[int, list[str]]], header: list[str], path: Path) -> np.ndarray:
    """(N, C) float table of the data ``rows`` ((line number, cells) each); empty cells and 'nan' are NaN."""
    table = np.empty((len(rows), len(header)))
    for row_index, (line, row) in enumerate(rows):
        if len(row) != len(header):
            raise KinpredError(f"{len(row)} values, the header has {len(header)} columns", path, line)
        for column_index, cell in enumerate(row):
            text = cell.strip()
            try:
                table[row_index, column_index] = np.nan if text == "" else float(text)
            except ValueError:
                raise KinpredError(f"column {header[column_index]!r}: {text!r} is not a number", path, line) from None
    return table


def _frame_indices(first: np.ndarray, lines: np.ndarray, kind: str, fps: float | None,
                   path: Path) -> tuple[np.ndarray, float]:
    """Frame index per row (from 0) and the fps, from a ``frame`` or ``time`` column; ``lines``: each row's
    line number, for errors."""
    if np.isnan(first).any():
        raise KinpredError(f"the {kind} column is empty", path, int(lines[np.isnan(first)][0]))
    if kind == "frame":
        if fps is None:
            raise KinpredError("a `frame` column needs the fps (skeleton.fps or --fps)", path)
        if not np.array_equal(first, np.round(first)):
            raise KinpredError("frame numbers must be integers", path)
        indices = (first - first[0]).astype(np.int64)
    else:
        if fps is None:
            steps = np.diff(first)
            if len(steps) == 0 or not np.median(steps) > 0:
                raise KinpredError("cannot tell the fps from the `time` column; give skeleton.fps or --fps", path)
            fps = float(1.0 / np.median(steps))
        offsets = (first - first[0]) * fps
        indices = np.round(offsets).astype(np.int64)
        off_grid = np.abs(offsets - indices) > _TIME_TOLERANCE
        if off_grid.any():
            raise KinpredError(f"time {first[off_grid][0]:g} s is off the {fps:g} fps frame grid", path,
                               int(lines[off_grid][0]))
    not_increasing = np.flatnonzero(np.diff(indices) <= 0)
    if len(not_increasing):
        raise KinpredError(f"{kind} does not increase", path, int(lines[not_increasing[0] + 1]))
    return indices, fps


def read_keypoints_csv(path: str | Path, skeleton: KeypointSkeleton, fps: float | None = None) -> KeypointRecording:
    """Read a position CSV (module docstring); ``fps`` overrides the skeleton's."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = [row for row in csv.reader(handle)]
    except OSError as error:
        raise KinpredError(f"cannot read: {error.strerror}", path) from None
    except (UnicodeDecodeError, csv.Error) as error:
        raise KinpredError(f"not a CSV text file: {error}", path) from None
    # Blank lines (e.g. a trailing one) carry nothing.
    numbered = [(line, row) for line, row in enumerate(rows, start=1) if any(cell.strip() for cell in row)]
    if len(numbered) < 2:
        raise KinpredError("expected a header line and at least one data row", path)
    header = [cell.strip() for cell in numbered[0][1]]
    kind = header[0]
    if kind not in ("frame", "time"):
        raise KinpredError(f"the first column must be `frame` or `time`, not {kind!r}", path, numbered[0][0])
    layout = _column_layout(header, skeleton, path, numbered[0][0])
    table = _parse_rows(numbered[1:], header, path)
    lines = np.array([line for line, _ in numbered[1:]])
    indices, fps = _frame_indices(table[:, 0], lines, kind, fps or skeleton.fps, path)
    grid = np.full((int(indices[-1]) + 1, table.shape[1]), np.nan)
    grid[indices] = table

    def gather(suffixes: tuple[str, ...]) -> np.ndarray:
        return np.stack([grid[:, [layout[joint, s] for s in suffixes]] for joint in skeleton.names], axis=1)

    orientations = gather(QUATERNION_SUFFIXES) if (skeleton.names[0], "qx") in layout else None
    confidence = None
    if any((joint, CONFIDENCE_SUFFIX) in layout for joint in skeleton.names):
        confidence = np.stack([grid[:, layout[joint, CONFIDENCE_SUFFIX]] if (joint, CONFIDENCE_SUFFIX) in layout
                               else np.ones(len(grid)) for joint in skeleton.names], axis=1)
    positions, orientations = to_world(skeleton, gather(POSITION_SUFFIXES), orientations)
    return KeypointRecording(skeleton, positions, orientations, confidence, fps, path)


def _npz_array(data, key: str, shape: tuple, path: Path) -> np.ndarray:
    array = data[key]
    if array.ndim != len(shape) or any(want is not None and got != want for got, want in zip(array.shape, shape)):
        wanted = "(" + ", ".join("F" if want is None else str(want) for want in shape) + ")"
        raise KinpredError(f"key {key!r}: shape {array.shape}, expected {wanted}", path)
    if not np.issubdtype(array.dtype, np.number):
        raise KinpredError(f"key {key!r}: not numbers ({array.dtype})", path)
    return array.astype(np.float64)


def read_keypoints_npz(path: str | Path, skeleton: KeypointSkeleton, fps: float | None = None) -> KeypointRecording:
    """Read a position NPZ (module docstring); ``fps`` overrides the file's and the skeleton's."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise KinpredError(f"cannot read as NPZ: {error}", path) from None
    with data:
        unknown = sorted(set(data.files) - {"positions", "orientations", "confidence", "fps", "joints"})
        if unknown:
            raise KinpredError(f"key {unknown[0]!r}: unknown (known: positions, orientations, confidence, fps, "
                               "joints)", path)
        if "positions" not in data.files:
            raise KinpredError("key 'positions': missing", path)
        if "joints" in data.files:
            names = [str(name) for name in data["joints"].reshape(-1)]
            strangers = [name for name in names if name not in skeleton.names]
            if strangers:
                raise KinpredError(f"key 'joints': unknown joint {strangers[0]!r}", path)
            if sorted(names) != sorted(skeleton.names):
                lacking = sorted(set(skeleton.names) - set(names))
                raise KinpredError(f"key 'joints': {'lacks ' + lacking[0] if lacking else 'repeats a joint'}", path)
        else:
            names = list(skeleton.declared)
        order = [names.index(joint) for joint in skeleton.names]
        joints = skeleton.num_joints
        positions = _npz_array(data, "positions", (None, joints, 3), path)[:, order]
        orientations = (_npz_array(data, "orientations", (len(positions), joints, 4), path)[:, order]
                        if "orientations" in data.files else None)
        confidence = (_npz_array(data, "confidence", (len(positions), joints), path)[:, order]
                      if "confidence" in data.files else None)
        if fps is None and "fps" in data.files:
            fps = float(_npz_array(data, "fps", (), path))
    fps = fps or skeleton.fps
    if fps is None or not fps > 0:
        raise KinpredError("no positive fps (key 'fps', skeleton.fps or --fps)", path)
    if len(positions) == 0:
        raise KinpredError("key 'positions': no frames", path)
    positions, orientations = to_world(skeleton, positions, orientations)
    return KeypointRecording(skeleton, positions, orientations, confidence, float(fps), path)


def read_keypoints(path: str | Path, skeleton: KeypointSkeleton, fps: float | None = None) -> KeypointRecording:
    """Read a ``.csv`` or ``.npz`` position file."""
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        return read_keypoints_csv(path, skeleton, fps)
    if suffix == ".npz":
        return read_keypoints_npz(path, skeleton, fps)
    raise KinpredError("a position file ends in .csv or .npz", path)


def write_keypoints_csv(path: str | Path, names: tuple[str, ...] | list[str], positions: np.ndarray,
                        orientations: np.ndarray | None = None, confidence: np.ndarray | None = None) -> Path:
    """Write a position CSV with a ``frame`` column (the fps goes in the skeleton description): positions
    (F, J, 3), orientations (F, J, 4) x, y, z, w, confidence (F, J), joints in ``names`` order, in the
    files' unit and up axis; NaN becomes an empty cell."""
    path = Path(path)
    header, blocks = ["frame"], []
    for joint, name in enumerate(names):
        header += [f"{name}_{s}" for s in POSITION_SUFFIXES]
        blocks.append(positions[:, joint])
        if orientations is not None:
            header += [f"{name}_{s}" for s in QUATERNION_SUFFIXES]
            blocks.append(orientations[:, joint])
        if confidence is not None:
            header.append(f"{name}_{CONFIDENCE_SUFFIX}")
            blocks.append(confidence[:, joint, None])
    table = np.concatenate(blocks, axis=1)
    cell = lambda value: "" if np.isnan(value) else f"{value:.9g}"  # noqa: E731
    lines = [",".join(header)] + [",".join([str(frame), *map(cell, row)]) for frame, row in enumerate(table)]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as error:
        raise KinpredError(f"cannot write: {error.strerror}", path) from None
    return path


def _read_segment_file(path: Path, columns: tuple[str, ...]) -> np.ndarray:
    """(F, len(columns)) values of the named columns of one segment file (a header line, then numbers)."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = [(line, row) for line, row in enumerate(csv.reader(handle), start=1)
                    if any(cell.strip() for cell in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise KinpredError(f"cannot read: {error}", path) from None
    if len(rows) < 2:
        raise KinpredError("expected a header line and at least one data row", path)
    header = [cell.strip() for cell in rows[0][1]]
    missing = [column for column in columns if column not in header]
    if missing:
        raise KinpredError(f"no column {missing[0]!r} (the header has {', '.join(header)})", path, rows[0][0])
    table = _parse_rows(rows[1:], header, path)
    return table[:, [header.index(column) for column in columns]]


def read_segment_files(folder: str | Path, skeleton: KeypointSkeleton, pattern: str = "{agent}_{joint}.csv",
                       quaternion_columns: tuple[str, str, str, str] = QUATERNION_SUFFIXES
                       ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per agent, (positions (F, J, 3), orientations (F, J, 4) x, y, z, w) from one file per agent and
    segment, as marker systems export them: files named ``pattern`` (``{agent}`` and ``{joint}`` in it)
    in ``folder``, each with columns ``x, y, z`` and the quaternion's x, y, z, w columns named
    ``quaternion_columns``; values in the files' unit and up axis. Files not matching ``pattern`` are
    not read; a matching file of an unknown joint, or an agent without some joint's file, is an error."""
    folder = Path(folder)
    if "{agent}" not in pattern or "{joint}" not in pattern:
        raise KinpredError(f"the segment file pattern {pattern!r} needs {{agent}} and {{joint}}")
    regex = re.compile("".join("(?P<agent>.+?)" if part == "{agent}" else "(?P<joint>.+)" if part == "{joint}"
                               else re.escape(part) for part in re.split(r"(\{agent\}|\{joint\})", pattern)))
    files: dict[str, dict[str, Path]] = {}
    for path in sorted(folder.iterdir()) if folder.is_dir() else []:
        match = regex.fullmatch(path.name)
        if match:
            if match["joint"] not in skeleton.names:
                raise KinpredError(f"unknown joint {match['joint']!r} (not in the skeleton description)", path)
            files.setdefault(match["agent"], {})[match["joint"]] = path
    if not files:
        raise KinpredError(f"no files named {pattern!r}", folder)
    columns = (*POSITION_SUFFIXES, *quaternion_columns)
    agents = {}
    for agent, by_joint in files.items():
        lacking = [joint for joint in skeleton.names if joint not in by_joint]
        if lacking:
            raise KinpredError(f"agent {agent!r} has no file for joint {lacking[0]!r} "
                               f"({pattern.format(agent=agent, joint=lacking[0])})", folder)
        tables = [_read_segment_file(by_joint[joint], columns) for joint in skeleton.names]
        for joint, table in zip(skeleton.names, tables):
            if len(table) != len(tables[0]):
                raise KinpredError(f"{len(table)} frames, the {skeleton.names[0]} file has {len(tables[0])}",
                                   by_joint[joint])
        stacked = np.stack(tables, axis=1)
        agents[agent] = (stacked[..., :3], stacked[..., 3:])
    return agents


@dataclass
class RecordingFit:
    """A recording's gap report, one skeleton fit per kept segment (``segments[k]`` is the frame range
    ``gaps.segments[k]``) and the positions fitted (F, J, 3): the recording's with the short gaps filled,
    NaN outside the segments; all in kinpred's world frame."""

    gaps: GapReport
    segments: list[SkeletonFit]
    positions: np.ndarray


def _filled(recording: KeypointRecording, gap_config: GapConfig,
            positions_only: bool) -> tuple[GapReport, np.ndarray, np.ndarray | None, np.ndarray]:
    """(gap report, positions (F, J, 3) with the short gaps filled, world rotations (F, J, 3, 3) or None,
    valid (F,) bool: the frames of the report's segments, the only ones without NaN)."""
    orientations = None if positions_only else recording.orientations
    missing = missing_mask(recording.positions, orientations, recording.confidence, gap_config.min_confidence)
    positions, orientations, report = fill_gaps(recording.positions, missing, recording.fps, gap_config,
                                                orientations, recording.skeleton.names, recording.path)
    if not report.segments:
        raise KinpredError(f"no frame is usable ({report.describe()})", recording.path)
    rotations = None if orientations is None else np.full(orientations.shape[:2] + (3, 3), np.nan)
    valid = np.zeros(recording.num_frames, dtype=bool)
    for start, stop in report.segments:
        valid[start:stop] = True
        if rotations is not None:
            rotations[start:stop] = quat_to_rotmat(torch.from_numpy(orientations[start:stop])).numpy()
    return report, positions, rotations, valid


def subject_offsets(recordings: list[KeypointRecording], gap_config: GapConfig = GapConfig(),
                    positions_only: bool = False) -> np.ndarray:
    """(J, 3) one subject's rest offsets (kinpred.skeleton.fit.rest_offsets) from every valid frame of its
    ``recordings`` (one skeleton; all with orientations or all without)."""
    return _rest_offsets(recordings[0], [_filled(recording, gap_config, positions_only) for recording in recordings])


def _rest_offsets(recording: KeypointRecording, filled: list[tuple]) -> np.ndarray:
    """The rest offsets of the valid frames of :func:`_filled` results; errors name ``recording``'s file."""
    if len({rotations is None for _, _, rotations, _ in filled}) > 1:
        raise KinpredError("one subject's files must all have orientations or none", recording.path)
    positions = np.concatenate([p[valid] for _, p, _, valid in filled])
    rotations = None if filled[0][2] is None else np.concatenate([r[valid] for _, _, r, valid in filled])
    try:
        return rest_offsets(recording.skeleton.parents, positions, rotations, recording.skeleton.heading)
    except KinpredError as error:
        raise KinpredError(error.message, recording.path) from None


def fit_recording(recording: KeypointRecording, gap_config: GapConfig = GapConfig(),
                  fit_config: FitConfig = FitConfig(), progress: bool = False,
                  offsets: np.ndarray | None = None) -> RecordingFit:
    """Mark the missing samples, fill the short gaps, and fit each segment of valid frames
    (kinpred.skeleton.fit), all with one skeleton: ``offsets`` (J, 3), the subject's (:func:`subject_offsets`),
    by default the rest offsets of every valid frame of this recording; rotations from the orientations if
    the recording has them (and ``fit_config.positions_only`` is off), else by IK."""
    skeleton = recording.skeleton
    filled = _filled(recording, gap_config, fit_config.positions_only)
    report, positions, rotations, _ = filled
    offsets = _rest_offsets(recording, [filled]) if offsets is None else offsets
    fits = []
    for start, stop in report.segments:
        part = slice(start, stop)
        try:
            fits.append(fit_skeleton(skeleton.names, skeleton.parents, positions[part], recording.fps,
                                     None if rotations is None else rotations[part], skeleton.heading, fit_config,
                                     offsets, progress))
        except KinpredError as error:
            raise KinpredError(f"frames {start}-{stop - 1}: {error.message}", recording.path) from None
    return RecordingFit(report, fits, positions)
