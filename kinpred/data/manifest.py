"""HHI-Assist's manifest (the built-in description's layout): one row per take, ``DIR/manifest.csv``;
authoritative when present. A described dataset's rows are kinpred.data.dataset.DatasetTake; the CSV helpers
here serve both."""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from kinpred.errors import KinpredError

MANIFEST_COLUMNS = ("task", "maneuver", "pair", "take", "cg_file", "cr_file", "frames", "fps")

# Table I of the paper: task number -> (name, maneuvers). Maneuver names as written in the manifest.
TASKS: dict[int, tuple[str, tuple[str, ...]]] = {
    1: ("sit-to-stand", ("side_assist", "lever", "front_assist")),
    2: ("lay-to-sit", ("full_assist", "side_assist", "front_assist")),
    3: ("lay-to-stand", ("full_assist",)),
    4: ("unconstrained", ("unconstrained",)),
}


@dataclass(frozen=True)
class Take:
    """One recorded take: two BVH files, one per role, paths relative to the dataset root."""

    task: int
    maneuver: str
    pair: str
    take: str
    cg_file: str
    cr_file: str
    frames: int
    fps: float

    @property
    def files(self) -> tuple[str, str]:
        """The agents' files in role order (CG, CR), as :class:`kinpred.data.dataset.DatasetTake` has them."""
        return (self.cg_file, self.cr_file)

    @property
    def name(self) -> str:
        return f"{self.pair}/{self.take}"

    def subjects(self, roles: tuple[str, ...]) -> tuple[str, ...]:
        """A name per agent of ``roles`` (as :meth:`kinpred.data.dataset.DatasetTake.subjects`): the pair's
        initials (``AA-RM`` -> AA, RM), else ``<pair>-<role>``."""
        parts = self.pair.split("-")
        return tuple(parts) if len(parts) == len(roles) else tuple(f"{self.pair}-{role.lower()}" for role in roles)


def _row_error(message: str, path: Path, line: int) -> KinpredError:
    return KinpredError(message, path=path, line=line)


def parse_frames_and_fps(row: dict[str, str], path: Path, line: int) -> tuple[int, float]:
    """A manifest row's ``frames`` (a positive whole number) and ``fps`` (positive); KinpredError at ``line``."""
    try:
        frames, fps = int(row["frames"]), float(row["fps"])
    except ValueError:
        raise _row_error(f"frames must be a whole number and fps a number, got {row['frames']!r} and "
                         f"{row['fps']!r}", path, line) from None
    if frames < 1 or not fps > 0:
        raise _row_error(f"frames and fps must be positive, got {frames} and {fps}", path, line)
    return frames, fps


def _parse_row(row: dict[str, str], root: Path, path: Path, line: int) -> Take:
    """One manifest row -> Take, checking every field and that both files exist under ``root``."""
    try:
        task = int(row["task"])
    except ValueError:
        raise _row_error(f"task must be a number 1-4, got {row['task']!r}", path, line) from None
    if task not in TASKS:
        raise _row_error(f"task must be a number 1-4, got {task}", path, line)
    maneuver = row["maneuver"].strip()
    if maneuver not in TASKS[task][1]:
        raise _row_error(f"maneuver {maneuver!r} is not one of task {task} ({TASKS[task][0]}): "
                         + ", ".join(TASKS[task][1]), path, line)
    for column in ("pair", "take", "cg_file", "cr_file"):
        if not row[column].strip():
            raise _row_error(f"{column} is empty", path, line)
    for column in ("cg_file", "cr_file"):
        if not (root / row[column]).is_file():
            raise _row_error(f"{column} {row[column]!r} does not exist under {root}", path, line)
    frames, fps = parse_frames_and_fps(row, path, line)
    return Take(task, maneuver, row["pair"].strip(), row["take"].strip(), row["cg_file"], row["cr_file"], frames, fps)


def read_manifest(path: str | Path) -> list[Take]:
    """Read and validate ``manifest.csv``; file paths are relative to its folder, which must hold them.

    Raise KinpredError naming the line of the first bad row (unknown task or maneuver, missing file,
    a take listed twice, ...).
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as file:
            reader = csv.DictReader(file)
            columns = tuple(reader.fieldnames or ())
            if sorted(columns) != sorted(MANIFEST_COLUMNS):
                raise _row_error(f"expected the columns {','.join(MANIFEST_COLUMNS)}, got {','.join(columns)}",
                                 path, 1)
            takes: list[Take] = []
            seen: dict[tuple[str, str], int] = {}
            for row in reader:
                if None in row or None in row.values():
                    raise _row_error(f"expected {len(MANIFEST_COLUMNS)} values", path, reader.line_num)
                take = _parse_row(row, path.parent, path, reader.line_num)
                key = (take.pair, take.take)
                if key in seen:
                    raise _row_error(f"take {take.pair}/{take.take} is listed twice (also line {seen[key]})",
                                     path, reader.line_num)
                seen[key] = reader.line_num
                takes.append(take)
    except FileNotFoundError:
        raise KinpredError("no such manifest", path=path) from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise KinpredError(f"cannot read manifest: {error}", path=path) from None
    return takes


def write_manifest(path: str | Path, takes: list[Take]) -> None:
    """Write ``takes`` as ``manifest.csv`` (columns MANIFEST_COLUMNS), replacing the file atomically."""
    write_csv_atomically(path, MANIFEST_COLUMNS, ([take.task, take.maneuver, take.pair, take.take, take.cg_file,
                                                  take.cr_file, take.frames, f"{take.fps:g}"] for take in takes))


def write_csv_atomically(path: str | Path, header: Sequence[str], rows: Iterable[Sequence]) -> None:
    """Write a manifest CSV (``header``, then ``rows``) to a temporary file, then rename it over ``path``."""
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    try:
        with open(temporary, "w", newline="", encoding="utf-8") as file:
            writer = csv.writer(file, lineterminator="\n")
            writer.writerow(header)
            writer.writerows(rows)
        os.replace(temporary, path)
    except OSError as error:
        raise KinpredError(f"cannot write manifest: {error.strerror}", path=path) from None
