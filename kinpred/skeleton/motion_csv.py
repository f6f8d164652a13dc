"""Motion CSV: a URDF joint trajectory with its free-flyer root pose, one row a frame.

Header: ``time,root_x,root_y,root_z,root_qx,root_qy,root_qz,root_qw,<URDF joint names>[,<extra columns>]``.
Seconds; root_xyz is the world position of the root joint (meters); the root rotation is a unit quaternion
(x, y, z, w); joint angles in radians, columns in :func:`kinpred.skeleton.urdf.urdf_joint_names` order.
Extra columns (e.g. ``predicted`` 0/1 in exports of predictions) come last.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from kinpred.errors import KinpredError
from kinpred.skeleton.rotations import quat_to_rotmat, rotmat_to_quat
from kinpred.skeleton.skeleton import Motion
from kinpred.skeleton.urdf import rotations_to_urdf_angles, urdf_joint_names

ROOT_COLUMNS = ("time", "root_x", "root_y", "root_z", "root_qx", "root_qy", "root_qz", "root_qw")


@dataclass
class MotionTable:
    """A motion CSV in memory (numpy float64).

    times: (F,) seconds; root_positions: (F, 3) meters; root_quaternions: (F, 4) x, y, z, w;
    angles: (F, N) radians; joint_names: the N URDF joint names; extra_columns: name -> (F,) values.
    """

    times: np.ndarray
    root_positions: np.ndarray
    root_quaternions: np.ndarray
    angles: np.ndarray
    joint_names: list[str]
    extra_columns: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def root_rotations(self) -> np.ndarray:
        """(F, 3, 3) root rotation matrices."""
        return quat_to_rotmat(torch.from_numpy(self.root_quaternions)).numpy()


def motion_to_table(motion: Motion) -> MotionTable:
    """A BVH motion as a URDF trajectory: the root joint's world pose plus the URDF joint angles."""
    rotations = torch.from_numpy(np.asarray(motion.local_rotations, dtype=np.float64))
    times = np.arange(motion.num_frames) / motion.fps
    root_positions = motion.root_translation + np.asarray(motion.skeleton.offsets)[0]
    return MotionTable(times, root_positions, rotmat_to_quat(rotations[:, 0]).numpy(),
                       rotations_to_urdf_angles(rotations, motion.skeleton).numpy(),
                       urdf_joint_names(motion.skeleton))


def write_motion_csv(path: str | Path, times: np.ndarray, root_positions: np.ndarray,
                     root_rotations: np.ndarray, angles: np.ndarray, names: list[str],
                     extra_columns: dict[str, np.ndarray] | None = None) -> Path:
    """Write a motion CSV. times (F,), root_positions (F, 3), root_rotations (F, 3, 3), angles (F, N),
    names the N joint names; extra_columns name -> (F,) values (integers are written as integers)."""
    quats = rotmat_to_quat(torch.as_tensor(np.asarray(root_rotations, dtype=np.float64))).numpy()
    return write_motion_table(path, MotionTable(np.asarray(times), np.asarray(root_positions), quats,
                                                np.asarray(angles), list(names), dict(extra_columns or {})))


def write_motion_table(path: str | Path, table: MotionTable) -> Path:
    """Write ``table`` as a motion CSV at ``path``; returns the path."""
    frames = len(table.times)
    extras = {name: np.asarray(values) for name, values in table.extra_columns.items()}
    shapes = [table.root_positions.shape, table.root_quaternions.shape, table.angles.shape,
              *[v.shape for v in extras.values()]]
    if shapes != [(frames, 3), (frames, 4), (frames, len(table.joint_names)), *[(frames,)] * len(extras)]:
        raise KinpredError(f"motion CSV columns disagree in shape: {shapes} for {frames} frames", path=path)
    numeric = np.concatenate([table.times[:, None], table.root_positions, table.root_quaternions,
                              table.angles], axis=1)
    path = Path(path)
    try:
        with path.open("w", newline="") as file:
            writer = csv.writer(file)
            writer.writerow([*ROOT_COLUMNS, *table.joint_names, *extras])
            for f in range(frames):
                writer.writerow([repr(float(v)) for v in numeric[f]] + [
                    str(v[f].item()) if np.issubdtype(v.dtype, np.integer) else repr(float(v[f]))
                    for v in extras.values()])
    except OSError as error:
        raise KinpredError(f"cannot write motion CSV: {error.strerror}", path=path) from None
    return path


def read_motion_csv(path: str | Path, joint_names: list[str] | None = None) -> MotionTable:
    """Read a motion CSV. Columns after the root columns are joint angles; with ``joint_names`` given,
    exactly those are angles (in that order) and any further columns are extra columns; without, the
    angle columns are those named ``<Joint>_<x|y|z>`` and what follows them is extra."""
    path = Path(path)
    try:
        with path.open(newline="") as file:
            rows = list(csv.reader(file))
    except OSError as error:
        raise KinpredError(f"cannot read motion CSV: {error.strerror}", path=path) from None
    if not rows or tuple(rows[0][:len(ROOT_COLUMNS)]) != ROOT_COLUMNS:
        raise KinpredError(f"not a motion CSV: the header must start with {','.join(ROOT_COLUMNS)}",
                           path=path, line=1)
    header = rows[0]
    rest = header[len(ROOT_COLUMNS):]
    if joint_names is None:
        count = next((i for i, name in enumerate(rest) if name[-2:] not in ("_x", "_y", "_z")), len(rest))
        joint_names = rest[:count]
    elif rest[:len(joint_names)] != list(joint_names):
        raise KinpredError("motion CSV joint columns differ from the URDF's joint names", path=path, line=1)
    values = np.zeros((len(rows) - 1, len(header)))
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise KinpredError(f"expected {len(header)} values, got {len(row)}", path=path, line=line)
        try:
            values[line - 2] = [float(v) for v in row]
        except ValueError:
            raise KinpredError("non-numeric value", path=path, line=line) from None
        if not np.isfinite(values[line - 2]).all():
            raise KinpredError("NaN or infinite value", path=path, line=line)
    angles_end = len(ROOT_COLUMNS) + len(joint_names)
    extras = {name: values[:, i] for i, name in enumerate(header[angles_end:], start=angles_end)}
    return MotionTable(values[:, 0], values[:, 1:4], values[:, 4:8], values[:, len(ROOT_COLUMNS):angles_end],
                       list(joint_names), extras)
