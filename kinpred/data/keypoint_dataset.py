"""Takes of position files (a dataset.toml with a ``[skeleton]`` table) as the arrays the windows are cut from.

Per take and agent the file is read (kinpred.data.keypoints), its gaps marked and the short ones filled
(kinpred.data.gaps), and a rigid skeleton fitted (kinpred.skeleton.fit): one set of median link lengths per
subject, over the valid frames of all its takes where the description names the agents' subjects
(``[[agents]] subject``), else over this take's; local rotations from the orientations where the files have
them, else by the IK. Two agents: only the frames where both are valid are kept (the agents' segments intersected). Each
kept run of frames is resampled to the protocol rate on its own, so no window spans a gap.

The arrays, per role (lower case): ``root_translation``, ``local_rotations``, ``positions`` (the FK of the
fitted motion: what every model trains on), ``offsets``, and ``recorded`` (the recorded positions, short gaps
filled: what predictions are scored against); ``segments`` (S, 2) the kept runs as [start, stop) at the
protocol rate in the kept frames; ``fit_report`` a JSON text (:func:`fit_report`) with each agent's residual
(mean, p95, max mm over the kept frames, at the file's rate), whether it is above the tolerance, and the gap
counts. Nothing non-finite is ever returned.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from kinpred.data.dataset import MANIFEST_NAME, DatasetDescription, DatasetTake, read_dataset_manifest, skeleton_table
from kinpred.data.gaps import GapConfig, missing_mask
from kinpred.data.keypoints import KeypointRecording, RecordingFit, fit_recording, read_keypoints, subject_offsets
from kinpred.data.protocol import Protocol
from kinpred.data.resample import resample_take
from kinpred.errors import KinpredError
from kinpred.skeleton.fit import CHANNEL_ORDER, FitConfig
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.skeleton import PLAUSIBLE_SIZE_M, Skeleton

ROLE_FIELDS = ("root_translation", "local_rotations", "positions", "offsets", "recorded")
# Bump when the fitted arrays change meaning (part of the cache key of position takes).
FIT_FORMAT = 1


def subject_takes(root: Path, take: DatasetTake,
                  description: DatasetDescription) -> list[list[tuple[str, DatasetTake]]]:
    """Per agent of ``take``, (file, take) of every take of its subject (any agent's column, in manifest
    order: so every take of the subject gets the same skeleton), or just its own where the description names
    no subject column for it."""
    if not any(agent.subject for agent in description.agents):
        return [[(file, take)] for file in take.files]
    takes = read_dataset_manifest(root / MANIFEST_NAME, description)
    peers = []
    for agent, file in zip(description.agents, take.files):
        subject = take.values[agent.subject] if agent.subject else None
        peers.append([(file, take)] if subject is None else
                     [(t.files[i], t) for t in takes for i, a in enumerate(description.agents)
                      if a.subject and t.values[a.subject] == subject])
    return peers


def cache_parameters(root: Path, take: DatasetTake, description: DatasetDescription) -> tuple[tuple[Path, ...], dict]:
    """The files a position take's arrays are made from (its own and its subjects' other takes') and what
    else they depend on beyond the protocol."""
    peers = subject_takes(root, take, description)
    files = tuple(dict.fromkeys(root / file for agent in peers for file, _ in agent))
    return files, {"positions": FIT_FORMAT, "unit": description.unit, "up": description.up,
                   "skeleton": skeleton_table(description.skeleton), "fit": asdict(description.fit),
                   "subject_frames": [[t.frames for _, t in agent] for agent in peers]}


def fitted_skeleton(description: DatasetDescription, offsets: np.ndarray | None = None) -> Skeleton:
    """The kinpred skeleton of a position dataset: its joints, every one rotating in CHANNEL_ORDER, with
    ``offsets`` (J, 3) (default zeros: replace them with a subject's)."""
    skeleton = description.skeleton
    offsets = np.zeros((skeleton.num_joints, 3)) if offsets is None else np.asarray(offsets, dtype=np.float64)
    return Skeleton(skeleton.names, skeleton.parents, offsets, (CHANNEL_ORDER,) * skeleton.num_joints)


def _read(path: Path, take: DatasetTake, description: DatasetDescription) -> KeypointRecording:
    recording = read_keypoints(path, description.skeleton)
    if recording.fps != take.fps:
        raise KinpredError(f"take {take.take}: manifest.csv says {take.fps:g} fps, the file {recording.fps:g} fps",
                           path)
    if recording.num_frames < take.frames:
        raise KinpredError(f"take {take.take}: manifest.csv says {take.frames} frames, the file has "
                           f"{recording.num_frames}", path)
    keep = slice(0, take.frames)
    return replace(recording, positions=recording.positions[keep],
                   orientations=None if recording.orientations is None else recording.orientations[keep],
                   confidence=None if recording.confidence is None else recording.confidence[keep])


def common_segments(segment_lists: list[list[tuple[int, int]]]) -> list[tuple[int, int]]:
    """The [start, stop) frame ranges inside one segment of every list (each sorted and disjoint)."""
    common = segment_lists[0]
    for segments in segment_lists[1:]:
        common = [(max(a, c), min(b, d)) for a, b in common for c, d in segments if max(a, c) < min(b, d)]
    return common


def _agent_part(fit: RecordingFit, start: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fitted local rotations, root translation, recorded positions and residuals (mm) of frames
    [start, stop), which lie in one of ``fit``'s segments."""
    for (first, last), segment in zip(fit.gaps.segments, fit.segments):
        if first <= start and stop <= last:
            part = slice(start - first, stop - first)
            motion = segment.motion
            return (motion.local_rotations[part], motion.root_translation[part], fit.positions[start:stop],
                    segment.residual_mm[part])
    raise AssertionError(f"frames {start}-{stop} are in no segment")  # common_segments makes this impossible


def _residual(residuals: list[np.ndarray], tolerance_mm: float, method: str) -> dict:
    values = np.concatenate([r[:, 1:].reshape(-1) for r in residuals]) if residuals else np.zeros(0)
    if not len(values):
        return {"method": method, "mean_mm": None, "p95_mm": None, "max_mm": None, "flagged": False}
    p95 = float(np.percentile(values, 95))
    return {"method": method, "mean_mm": float(values.mean()), "p95_mm": p95, "max_mm": float(values.max()),
            "flagged": p95 > tolerance_mm}


def read_position_take_arrays(root: Path, take: DatasetTake, protocol: Protocol,
                              description: DatasetDescription) -> dict[str, np.ndarray]:
    """Every agent of a position take, fitted, at the protocol rate (the module docstring's arrays)."""
    spec = description.fit
    gap_config = GapConfig(spec.max_gap_s, spec.min_confidence, spec.min_segment_s)
    fit_config = FitConfig(refine=spec.refine, tolerance_mm=spec.tolerance_mm, positions_only=spec.positions_only)
    fits, subjects = [], subject_takes(root, take, description)
    for file, peers in zip(take.files, subjects):
        offsets = None if len(peers) == 1 else subject_offsets([_read(root / f, t, description) for f, t in peers],
                                                                gap_config, spec.positions_only)
        fits.append(fit_recording(_read(root / file, take, description), gap_config, fit_config, offsets=offsets))
    kept = common_segments([fit.gaps.segments for fit in fits])
    parents = description.skeleton.parents
    fk = ForwardKinematics(parents)
    arrays: dict[str, np.ndarray] = {}
    report = {"tolerance_mm": spec.tolerance_mm, "frames": take.frames,
              "kept_frames": sum(stop - start for start, stop in kept), "agents": {}}
    for role, fit, file, peers in zip(description.roles, fits, take.files, subjects):
        offsets = fit.segments[0].motion.skeleton.offsets
        pieces, residuals = [], []
        for start, stop in kept:
            rotations, translation, recorded, residual = _agent_part(fit, start, stop)
            # One call resamples both: the recorded positions ride along as extra translation columns.
            moving = np.concatenate([translation, recorded.reshape(len(recorded), -1)], axis=1)
            rotations, moving = resample_take(rotations, moving, take.fps, protocol.fps)
            pieces.append((rotations, moving[:, :3], moving[:, 3:].reshape(len(moving), -1, 3)))
            residuals.append(residual)
        joints = len(parents)
        rotations = np.concatenate([p[0] for p in pieces]) if pieces else np.zeros((0, joints, 3, 3))
        translation = np.concatenate([p[1] for p in pieces]) if pieces else np.zeros((0, 3))
        recorded = np.concatenate([p[2] for p in pieces]) if pieces else np.zeros((0, joints, 3))
        positions = fk.positions(torch.from_numpy(np.ascontiguousarray(rotations)), torch.from_numpy(offsets),
                                 torch.from_numpy(np.ascontiguousarray(translation))).numpy()
        values = {"root_translation": translation, "local_rotations": rotations, "positions": positions,
                  "offsets": offsets, "recorded": recorded}
        for name, value in values.items():
            if not np.isfinite(value).all():
                raise KinpredError(f"take {take.take}: the fitted {name} are not finite", root / file)
            arrays[f"{role.lower()}_{name}"] = value.astype(np.float32)
        report["agents"][role] = {**_residual(residuals, spec.tolerance_mm, fit.segments[0].method),
                                  "valid_frames": sum(b - a for a, b in fit.gaps.segments),
                                  "skeleton_from_takes": len(peers),
                                  "gaps": {k: v for k, v in fit.gaps.as_dict().items() if k != "segments"}}
    lengths = [protocol.frames_at_fps(stop - start, take.fps) for start, stop in kept]
    ends = np.cumsum(lengths, dtype=np.int64)
    arrays["segments"] = np.stack([ends - np.array(lengths, dtype=np.int64), ends], axis=1).reshape(-1, 2)
    arrays["parents"] = np.array(parents, dtype=np.int64)
    arrays["names"] = np.array(description.skeleton.names)
    arrays["fit_report"] = np.array(json.dumps(report))
    return arrays


def fit_report(arrays: dict[str, np.ndarray]) -> dict:
    """The ``fit_report`` of a position take's arrays: {"tolerance_mm", "frames", "kept_frames", "agents":
    {role: {"method", "mean_mm", "p95_mm", "max_mm", "flagged", "valid_frames", "skeleton_from_takes" (the
    subject's takes its link lengths come from), "gaps": {counts}}}}."""
    return json.loads(str(arrays["fit_report"]))


def check_position_files(root: Path, takes: list[DatasetTake], description: DatasetDescription) -> list[str]:
    """Read every position file of ``takes``: each must parse with the description's skeleton, have the
    manifest's frame rate and at least its frames, and measure like a person in the description's unit
    (the median over frames of the recorded joints' extent). Raise KinpredError naming the first file that
    does not; return warnings (none so far)."""
    low, high = PLAUSIBLE_SIZE_M
    for take in takes:
        for file in take.files:
            size = _recorded_size(_read(root / file, take, description).positions)
            if not low <= size <= high:
                raise KinpredError(f"with unit {description.unit!r} the recorded joints span {size:.3g} m; "
                                   "a person measures about 1-2 m: is the unit right?", root / file)
    return []


def _recorded_size(positions: np.ndarray) -> float:
    """Median over frames with two or more recorded joints of their largest extent along an axis, meters;
    positions (F, J, 3), NaN where missing (0 if no frame has two)."""
    missing = missing_mask(positions)
    frames = np.where(missing[..., None], np.nan, positions)[(~missing).sum(axis=1) >= 2]
    if not len(frames):
        return 0.0
    extent = np.nanmax(frames, axis=1) - np.nanmin(frames, axis=1)
    return float(np.median(extent.max(axis=1)))
