"""Export a prediction for a robot: per agent a URDF, a motion CSV, a ROS-style trajectory JSON, a BVH and a
JSON sidecar, validated; for angle models also the joint torques (pinocchio RNEA) as a CSV.

Angle models export their rotations directly; position models go through inverse kinematics
(:mod:`kinpred.skeleton.ik`) within the joint limits, warm-started from the last observed pose. Every export is
replayed through pinocchio (an FK independent of ours): ``replay_consistent`` says whether it reproduces what
the files stand for, ``fit_within_tolerance`` whether the IK fit came within a stated distance of the
prediction (None for angle models, which are not fitted).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from kinpred.errors import KinpredError
from kinpred.export.continuity import continuous_angles
from kinpred.export.dynamics import inverse_dynamics, write_torques_csv
from kinpred.export.replay import pinocchio_replay
from kinpred.export.trajectory import write_trajectory_json
from kinpred.skeleton.bvh import write_bvh
from kinpred.skeleton.ik import IKConfig, IKFit, fit_urdf_angles
from kinpred.skeleton.inertia import DEFAULT_BODY_MASS_KG
from kinpred.skeleton.limits import VELOCITY_LIMIT_RAD_S, JointLimits, joint_limits, limit_excess
from kinpred.skeleton.motion_csv import MotionTable, write_motion_table
from kinpred.skeleton.rotations import rotmat_to_quat
from kinpred.skeleton.skeleton import AgentState, Motion, Skeleton
from kinpred.skeleton.urdf import (body_model_warnings, rotations_to_urdf_angles, urdf_angles_to_rotations,
                                   urdf_joint_names, urdf_xml, write_urdf)

# pinocchio must reproduce an angle model's positions to this (float32 predictions, float64 replay).
ANGLE_TOLERANCE_M = 1e-5
# ... and a fitted motion's IK residual to this (the residual is what the fit could not explain).
RESIDUAL_TOLERANCE_MM = 1e-2
# An IK fit is "within tolerance" when no predicted frame's mean joint distance to the prediction exceeds this.
FIT_TOLERANCE_MM = 10.0


@dataclass(frozen=True)
class ExportConfig:
    """max_joint_velocity: joint speed (rad/s) above which frames are reported; ik: the IK settings;
    limits: "anatomical" or "wide" (:func:`kinpred.skeleton.limits.joint_limits`); body_mass: kg, for the
    URDF's segment masses; fit_tolerance_mm: the largest per-frame IK residual a fit may leave."""

    max_joint_velocity: float = VELOCITY_LIMIT_RAD_S
    ik: IKConfig = field(default_factory=IKConfig)
    limits: str = "anatomical"
    body_mass: float = DEFAULT_BODY_MASS_KG
    fit_tolerance_mm: float = FIT_TOLERANCE_MM


@dataclass(frozen=True)
class AgentInfo:
    """Who and what is exported: the subject (HHI-Assist: initials), the role (lower case; HHI-Assist: cg, cr),
    the model and its representation, fps, the time of the first exported frame in the take (seconds), and
    the source (e.g. the take)."""

    subject: str
    role: str
    model: str
    representation: str
    fps: float
    start_time: float = 0.0
    source: str = ""


@dataclass
class AgentExport:
    """The files written for one agent and what validation found (the JSON sidecar holds the same)."""

    urdf: Path
    motion_csv: Path
    bvh: Path
    json: Path
    sidecar: dict
    trajectory: Path | None = None
    torques: Path | None = None


def _trajectory_angles(observed: AgentState, predicted: AgentState, skeleton: Skeleton, config: ExportConfig,
                       limits: JointLimits) -> tuple[np.ndarray, np.ndarray, IKFit | None]:
    """URDF angles (T, N) and root rotations (T, 3, 3) of observed + predicted frames, float64, and the
    IK fit of the predicted frames when the prediction has no rotations."""
    if observed.local_rotations is None:
        raise KinpredError("the observed frames must have local rotations (they come from the data)")
    observed_rot = observed.local_rotations.double()
    observed_angles = rotations_to_urdf_angles(observed_rot, skeleton)
    if predicted.local_rotations is not None:
        predicted_rot = predicted.local_rotations.double()
        angles = torch.cat([observed_angles, rotations_to_urdf_angles(predicted_rot, skeleton)])
        return angles.numpy(), torch.cat([observed_rot[:, 0], predicted_rot[:, 0]]).numpy(), None
    fit = fit_urdf_angles(predicted.positions, torch.from_numpy(skeleton.offsets), skeleton, observed_rot[-1, 0],
                          observed_angles[-1], config.ik, limits)
    angles = torch.cat([observed_angles, fit.angles.cpu()])
    return angles.numpy(), torch.cat([observed_rot[:, 0], fit.root_rotations.cpu()]).numpy(), fit


def _velocity_warnings(angles: np.ndarray, names: list[str], fps: float, limit: float) -> list[dict]:
    """One entry per URDF joint whose speed exceeds ``limit`` rad/s somewhere: how fast, how often, when."""
    speed = np.abs(np.diff(angles, axis=0)) * fps
    warnings = []
    for column in np.flatnonzero((speed > limit).any(axis=0)):
        frames = np.flatnonzero(speed[:, column] > limit)
        warnings.append({"joint": names[column], "max_rad_s": float(speed[:, column].max()),
                         "frames_over_limit": int(len(frames)), "first_frame": int(frames[0] + 1)})
    return warnings


def _limit_warnings(angles: np.ndarray, names: list[str], limits: JointLimits) -> list[dict]:
    """One entry per URDF joint outside its limits somewhere: the largest excess (degrees), how often, when."""
    excess = limit_excess(angles, limits.lower, limits.upper)
    warnings = []
    for column in np.flatnonzero((excess > 1e-9).any(axis=0)):
        frames = np.flatnonzero(excess[:, column] > 1e-9)
        warnings.append({"joint": names[column], "max_excess_deg": float(np.rad2deg(excess[:, column].max())),
                         "frames_outside": int(len(frames)), "first_frame": int(frames[0])})
    return warnings


def _stats(values: np.ndarray) -> dict:
    return {"mean": float(values.mean()), "max": float(values.max()), "std": float(values.std())}


def _validation(replayed: np.ndarray, target: np.ndarray, frames_observed: int, fit: IKFit | None,
                fit_tolerance_mm: float) -> dict:
    """Compare pinocchio's replay (T, J, 3) of the exported files with the positions they stand for
    (T, J, 3): an angle model's must be reproduced; a fitted motion must leave exactly the IK residual
    (our FK's, re-measured by pinocchio), its observed frames reproduced (``replay_consistent``); and the
    residual must stay within ``fit_tolerance_mm`` (``fit_within_tolerance``; None without a fit)."""
    error = np.linalg.norm(replayed - target, axis=-1)
    if fit is None:
        max_error = float(error.max())
        return {"max_error_m": max_error, "tolerance_m": ANGLE_TOLERANCE_M,
                "replay_consistent": max_error <= ANGLE_TOLERANCE_M, "fit_within_tolerance": None}
    observed_error = float(error[:frames_observed].max())
    gap = float(np.abs(error[frames_observed:, 1:].mean(-1) * 1000 - fit.residual_mm.numpy()).max())
    return {"observed_max_error_m": observed_error, "residual_gap_mm": gap, "tolerance_mm": RESIDUAL_TOLERANCE_MM,
            "replay_consistent": gap <= RESIDUAL_TOLERANCE_MM and observed_error <= ANGLE_TOLERANCE_M,
            "fit_tolerance_mm": fit_tolerance_mm,
            "fit_within_tolerance": bool(fit.residual_mm.max() <= fit_tolerance_mm)}


def _warning_lines(sidecar: dict, model_warnings: list[str]) -> list[str]:
    """The sidecar's findings as one line each, for the terminal and the JSON's ``warnings``."""
    lines = list(model_warnings)
    validation = sidecar["validation"]
    if validation["fit_within_tolerance"] is False:
        lines.append(f"IK fit leaves up to {max(sidecar['ik']['residual_mm']['per_frame_mm']):.1f} mm, over the "
                     f"tolerance of {validation['fit_tolerance_mm']:g} mm")
    lines += [f"{w['joint']} outside its {sidecar['joint_limits']['kind']} limits by up to "
              f"{w['max_excess_deg']:.1f} deg in {w['frames_outside']} frames" for w in sidecar["beyond_joint_limit"]]
    lines += [f"{w['joint']} reaches {w['max_rad_s']:.1f} rad/s (over {sidecar['max_joint_velocity_rad_s']:g}) in "
              f"{w['frames_over_limit']} frames" for w in sidecar["velocity_warnings"]]
    return lines


def _write_motion_extras(out_dir: Path, stem: str, xml: str, table: MotionTable, fps: float,
                         with_torques: bool) -> tuple[Path, Path | None]:
    """``<stem>.trajectory.json`` and, ``with_torques``, ``<stem>.torques.csv`` (pinocchio RNEA on ``xml``)."""
    frames = len(table.times)
    # Central differences, as the dynamics' (the angles are continuous, so plain differences are right).
    velocities = np.gradient(table.angles, 1.0 / fps, axis=0) if frames > 1 else np.zeros_like(table.angles)
    trajectory_path = write_trajectory_json(out_dir / f"{stem}.trajectory.json", table, velocities)
    if not with_torques:
        return trajectory_path, None
    names, forces = inverse_dynamics(xml, table, fps)
    return trajectory_path, write_torques_csv(out_dir / f"{stem}.torques.csv", table.times, names, forces)


def export_agent(observed: AgentState, predicted: AgentState, skeleton: Skeleton, info: AgentInfo,
                 out_dir: str | Path, stem: str, config: ExportConfig = ExportConfig()) -> AgentExport:
    """Write ``<stem>.urdf``, ``.motion.csv``, ``.trajectory.json``, ``.bvh`` and ``.json`` (and for an angle
    model ``.torques.csv``) for one agent and validate them.

    observed: (O, ...) frames (with local rotations); predicted: (F, ...) frames, local_rotations None
    for a position model (then fitted by IK); skeleton: the subject's (its offsets are used for the URDF;
    the states' offsets must match them). The CSV's last column ``predicted`` is 0/1.
    """
    if not np.allclose(observed.offsets.detach().cpu().double().numpy(), skeleton.offsets, atol=1e-6):
        raise KinpredError(f"{stem}: the observed state's offsets differ from the skeleton's")
    out_dir = Path(out_dir)
    observed, predicted = observed.to("cpu"), predicted.to("cpu")
    limits = joint_limits(skeleton, config.limits)
    angles, root_rotations, fit = _trajectory_angles(observed, predicted, skeleton, config, limits)
    angles = continuous_angles(angles, limits.lower, limits.upper)
    names = urdf_joint_names(skeleton)
    frames_observed, frames = observed.positions.shape[0], angles.shape[0]
    target = torch.cat([observed.positions, predicted.positions]).double().numpy()
    root_positions = target[:, 0]
    is_predicted = (np.arange(frames) >= frames_observed).astype(np.int64)
    table = MotionTable(info.start_time + np.arange(frames) / info.fps, root_positions,
                        rotmat_to_quat(torch.from_numpy(root_rotations)).numpy(), angles, names,
                        {"predicted": is_predicted})

    xml = urdf_xml(skeleton, stem, config.limits, config.body_mass)
    urdf_path = write_urdf(out_dir / f"{stem}.urdf", skeleton, stem, config.limits, config.body_mass)
    csv_path = write_motion_table(out_dir / f"{stem}.motion.csv", table)
    trajectory_path, torques_path = _write_motion_extras(out_dir, stem, xml, table, info.fps, fit is None)
    rotations = urdf_angles_to_rotations(torch.from_numpy(angles), torch.from_numpy(root_rotations), skeleton)
    root_translation = root_positions - np.asarray(skeleton.offsets)[0]
    bvh_path = out_dir / f"{stem}.bvh"
    write_bvh(bvh_path, Motion(skeleton, root_translation, rotations.numpy(), info.fps), unit="m")

    _, replayed = pinocchio_replay(xml, table)
    residual = None if fit is None else {**_stats(fit.residual_mm.numpy()), "per_frame_mm": fit.residual_mm.tolist()}
    sidecar = {
        "subject": info.subject, "role": info.role, "fps": info.fps, "start_time_s": info.start_time,
        "source": info.source, "units": {"length": "m", "angle": "rad", "time": "s"},
        "joint_names": list(skeleton.names), "urdf_joint_names": names,
        "model": info.model, "representation": info.representation, "fitted": fit is not None,
        "observed_frames": frames_observed, "predicted_frames": frames - frames_observed,
        "ik": None if fit is None else {"config": asdict(config.ik), "iterations": fit.iterations,
                                        "residual_mm": residual},
        "validation": _validation(replayed, target, frames_observed, fit, config.fit_tolerance_mm),
        "joint_limits": {"kind": limits.kind, "lower_rad": limits.lower.tolist(), "upper_rad": limits.upper.tolist()},
        "body_mass_kg": config.body_mass,
        "beyond_joint_limit": _limit_warnings(angles, names, limits),
        "max_joint_velocity_rad_s": config.max_joint_velocity,
        "velocity_warnings": _velocity_warnings(angles, names, info.fps, config.max_joint_velocity),
        "files": {"urdf": urdf_path.name, "motion_csv": csv_path.name, "trajectory": trajectory_path.name,
                  "bvh": bvh_path.name, "torques_csv": None if torques_path is None else torques_path.name},
    }
    sidecar["warnings"] = _warning_lines(sidecar, body_model_warnings(skeleton, config.limits))
    json_path = out_dir / f"{stem}.json"
    try:
        json_path.write_text(json.dumps(sidecar, indent=2) + "\n")
    except OSError as error:
        raise KinpredError(f"cannot write: {error.strerror}", path=json_path) from None
    return AgentExport(urdf_path, csv_path, bvh_path, json_path, sidecar, trajectory_path, torques_path)


def export_prediction(observed: Sequence[AgentState], predicted: Sequence[AgentState],
                      skeletons: Sequence[Skeleton], infos: Sequence[AgentInfo],
                      out_dir: str | Path, config: ExportConfig = ExportConfig()) -> list[AgentExport]:
    """Export every agent of one prediction (one per role) into ``out_dir``, one stem per agent
    (``<source>_<role>_<subject>``, or ``<role>_<subject>`` without a source).

    observed[a]: (O, ...) frames; predicted[a]: (F, ...) frames, one window (no batch axis).
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise KinpredError(f"cannot create the output folder: {error.strerror}", path=out_dir) from None
    exports = []
    for obs, pred, skeleton, info in zip(observed, predicted, skeletons, infos):
        if obs.positions.ndim != 3 or pred.positions.ndim != 3:
            raise KinpredError("export one window at a time: states must be (T, J, 3), got "
                               f"{tuple(obs.positions.shape)} and {tuple(pred.positions.shape)}")
        stem = "_".join(part for part in (_safe(info.source), info.role, _safe(info.subject)) if part)
        exports.append(export_agent(obs, pred, skeleton, info, out_dir, stem, config))
    return exports


def _safe(text: str) -> str:
    """``text`` usable in a file name: each run of characters other than letters, digits, '-' and '.'
    becomes one underscore."""
    return re.sub(r"_+", "_", re.sub(r"[^\w.-]", "_", text)).strip("_")
