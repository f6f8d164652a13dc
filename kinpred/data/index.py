"""Index a dataset folder in the HHI-Assist layout ``<root>/<pair>/<two BVH files per take>``.

When ``<root>/manifest.csv`` exists it is authoritative: its takes are checked, nothing is guessed from
file names. Otherwise the takes, roles, task and maneuver come from the file names (kinpred.data.names).
Either way every take is checked (both roles, one frame rate, the 21-joint skeleton, frame counts) and a
take that fails stops the index, or with ``skip_bad`` is listed in ``IndexResult.skipped``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from kinpred.data.dataset import (DESCRIPTION_NAME, MANIFEST_NAME, DatasetDescription, DatasetTake, check_dataset_files,
                                  load_description, read_dataset_manifest)
from kinpred.data.keypoint_dataset import check_position_files
from kinpred.data.manifest import Take, read_manifest
from kinpred.data.names import TakeFileName, maneuver_from_token, normalize_pair, parse_take_filename
from kinpred.errors import KinpredError
from kinpred.skeleton.bvh import read_bvh_header
from kinpred.skeleton.hhi import HHI_JOINT_NAMES, is_hhi_skeleton

# The two people's files of a take may differ by a few frames (about 40 ms at 120 Hz), where one
# recording's export stopped a little earlier; that much is trimmed from the longer one, more is an error.
MAX_TRIM_FRAMES = 5


@dataclass
class IndexResult:
    """The takes found, those skipped as (take name, reason), and warnings, each one line."""

    takes: list[Take]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    from_manifest: bool = False


def _bvh_files(root: Path) -> list[Path]:
    """BVH files under ``root`` (relative paths), not inside hidden folders such as the cache."""
    return sorted(path.relative_to(root) for path in root.rglob("*")
                  if path.suffix.lower() == ".bvh" and path.is_file()
                  and not any(part.startswith(".") for part in path.relative_to(root).parts))


def check_take_files(root: Path, cg_file: str, cr_file: str) -> tuple[int, float, str | None]:
    """Check one take's two BVH headers; return (common frame count, fps, a warning or None).

    Both must have the HHI-Assist skeleton and the same fps; frame counts differing by at most
    MAX_TRIM_FRAMES give the shorter count and a warning, a larger difference raises KinpredError.
    """
    headers = {}
    for role, name in (("CG", cg_file), ("CR", cr_file)):
        skeleton, frames, fps = read_bvh_header(root / name)
        if not is_hhi_skeleton(skeleton):
            raise KinpredError(f"{role} file {name} does not have the 21-joint HHI-Assist skeleton "
                               f"({len(HHI_JOINT_NAMES)} joints {HHI_JOINT_NAMES[0]}..{HHI_JOINT_NAMES[-1]} in "
                               f"Motive order); it has {skeleton.num_joints} joints")
        headers[role] = (frames, fps)
    (cg_frames, cg_fps), (cr_frames, cr_fps) = headers["CG"], headers["CR"]
    if cg_fps != cr_fps:
        raise KinpredError(f"frame rates differ: CG {cg_fps:g} fps, CR {cr_fps:g} fps")
    difference = abs(cg_frames - cr_frames)
    if difference > MAX_TRIM_FRAMES:
        raise KinpredError(f"frame counts differ by {difference} (CG {cg_frames}, CR {cr_frames}); at most "
                           f"{MAX_TRIM_FRAMES} are trimmed")
    frames = min(cg_frames, cr_frames)
    if frames < 1:
        raise KinpredError("the files have no frames")
    warning = None if difference == 0 else (f"frame counts differ by {difference} (CG {cg_frames}, CR "
                                            f"{cr_frames}); trimmed to {frames}")
    return frames, cg_fps, warning


class _Collector:
    """Accumulates takes, skipped takes and warnings; raises at the first bad take unless skipping."""

    def __init__(self, skip_bad: bool):
        self.skip_bad = skip_bad
        self.result = IndexResult([])

    def fail(self, name: str, error: KinpredError, what: str = "take") -> None:
        """Record that take (or file, ``what="file"``) ``name`` is bad, or raise if not skipping."""
        if not self.skip_bad:
            raise KinpredError(f"{what} {name}: {error}") from None
        self.result.skipped.append((name, str(error)))


def _manifest_takes(root: Path, collector: _Collector) -> None:
    """Check every take of the manifest against its files; the manifest's values are kept."""
    collector.result.from_manifest = True
    takes = read_manifest(root / MANIFEST_NAME)
    for take in takes:
        name = f"{take.pair}/{take.take}"
        try:
            frames, fps, warning = check_take_files(root, take.cg_file, take.cr_file)
            if fps != take.fps:
                raise KinpredError(f"manifest.csv says {take.fps:g} fps, the files {fps:g} fps")
            if take.frames > frames:
                raise KinpredError(f"manifest.csv says {take.frames} frames, the files have {frames}")
        except KinpredError as error:
            collector.fail(name, error)
            continue
        if warning:
            collector.result.warnings.append(f"take {name}: {warning}")
        collector.result.takes.append(take)
    listed = {Path(name) for take in takes for name in (take.cg_file, take.cr_file)}
    unlisted = [path for path in _bvh_files(root) if path not in listed]
    if unlisted:
        collector.result.warnings.append(
            f"{len(unlisted)} BVH files are not in {MANIFEST_NAME} and were not indexed (first: {unlisted[0]}); "
            "add them to it, or index from the file names again (kinpred index --rebuild)")


def _take_from_names(root: Path, folder: str, parsed: TakeFileName, files: dict[str, list[Path]],
                     ambiguities: Counter) -> tuple[Take, list[str]]:
    """One take from its parsed file names; raise KinpredError with the reason it is bad."""
    for role in ("cg", "cr"):
        if len(files[role]) != 1:
            found = ", ".join(path.name for path in files["cg"] + files["cr"])
            raise KinpredError(f"{len(files[role])} {role.upper()} files, expected one (found: {found})")
    cg_file, cr_file = files["cg"][0].as_posix(), files["cr"][0].as_posix()
    frames, fps, warning = check_take_files(root, cg_file, cr_file)
    guess = maneuver_from_token(parsed.maneuver_token)
    if guess.ambiguity:
        ambiguities[guess.ambiguity] += 1
    warnings = [warning] if warning else []
    pair = normalize_pair(folder)
    if pair != parsed.pair:
        warnings.append(f"the file names make {parsed.cg} the caregiver and {parsed.cr} the care receiver, "
                        f"the folder is {folder}; using pair {pair}, roles from the file names "
                        "(correct cg_file/cr_file in manifest.csv if they are swapped)")
    return Take(guess.task, guess.maneuver, pair, parsed.take_name, cg_file, cr_file, frames, fps), warnings


def _named_takes(root: Path, collector: _Collector) -> None:
    """Group BVH files into takes by their names, then check and classify each take."""
    # One take = one folder, one pair and one take name; the files differ only in whose motion they hold.
    groups: dict[tuple[str, str, str, str], tuple[TakeFileName, dict[str, list[Path]]]] = {}
    for path in _bvh_files(root):
        if len(path.parts) < 2:
            collector.fail(path.as_posix(), KinpredError("BVH file outside a pair folder <root>/<CG-CR>/"), "file")
            continue
        try:
            parsed = parse_take_filename(path.name)
        except KinpredError as error:
            collector.fail(path.as_posix(), KinpredError(error.message), "file")
            continue
        key = (path.parts[0], parsed.take_name, parsed.cg, parsed.cr)
        groups.setdefault(key, (parsed, {"cg": [], "cr": []}))[1][parsed.role].append(path)
    ambiguities: Counter = Counter()
    names: set[tuple[str, str]] = set()
    for (folder, take_name, _, _), (parsed, files) in sorted(groups.items()):
        name = f"{folder}/{take_name}"
        try:
            take, warnings = _take_from_names(root, folder, parsed, files, ambiguities)
            if (take.pair, take.take) in names:
                raise KinpredError(f"another take of pair {take.pair} has the same name")
        except KinpredError as error:
            collector.fail(name, error)
            continue
        names.add((take.pair, take.take))
        collector.result.warnings.extend(f"take {name}: {warning}" for warning in warnings)
        collector.result.takes.append(take)
    collector.result.warnings.extend(f"{note} for {count} takes; correct task/maneuver in manifest.csv if needed"
                                     for note, count in sorted(ambiguities.items()))


def check_described_files(root: Path, takes: list[DatasetTake], description: DatasetDescription) -> list[str]:
    """Check a described dataset's files (BVH headers, or position files read whole); warnings."""
    check = check_dataset_files if description.skeleton is None else check_position_files
    return check(root, takes, description)


def index_dataset(root: str | Path, skip_bad: bool = False, use_manifest: bool = True) -> IndexResult:
    """Index ``root`` (see the module docstring). Writes nothing; ``kinpred index`` writes the manifest.

    A dataset with a ``dataset.toml`` (kinpred.data.dataset) is checked by its description: every file's
    skeleton and unit must agree (position files: parse with its skeleton and measure like a person); the first that does not raises (``skip_bad`` does not apply).

    ``use_manifest=False`` ignores an existing manifest and indexes from the file names.

    Raise KinpredError naming the first bad take and the reason, unless ``skip_bad``: then bad takes are
    listed in ``skipped`` and the others returned.
    """
    root = Path(root)
    if not root.is_dir():
        raise KinpredError("not a dataset folder", path=root)
    if (root / DESCRIPTION_NAME).is_file():
        description = load_description(root / DESCRIPTION_NAME)
        takes = read_dataset_manifest(root / MANIFEST_NAME, description)
        return IndexResult(takes, [], check_described_files(root, takes, description), from_manifest=True)
    collector = _Collector(skip_bad)
    if use_manifest and (root / MANIFEST_NAME).is_file():
        _manifest_takes(root, collector)
    else:
        _named_takes(root, collector)
    if not collector.result.takes and not collector.result.skipped:
        raise KinpredError("no takes found: expected <root>/<CG-CR>/<two BVH files per take>", path=root)
    return collector.result
