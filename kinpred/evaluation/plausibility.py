"""Physical plausibility of predicted motion, measured the same way on the ground truth as a reference.

- **joint-limit violations**: the share of frame-DOFs (future frames x URDF revolutes) outside the URDF's limits
  (:func:`kinpred.skeleton.limits.joint_limits`), each rotation on the Euler branch nearer its limits, and the
  largest excess in degrees. Position models get their angles from the export's IK
  (:func:`kinpred.skeleton.ik.fit_urdf_angles`), run with the wide limits so that it does not hide a violation,
  on the first :data:`IK_WINDOWS` windows only (the IK costs ~10 ms a frame on a CPU core); the ground truth's
  angle figures are over every window.
- **peak joint angular velocity / acceleration**: per window the largest |omega| (rad/s) and |d omega / dt|
  (rad/s^2) over the non-root joints, omega from the relative rotation of consecutive frames (the last observed
  frame and the future), averaged over windows.
- **foot skating**: the mean horizontal speed (mm/s) of the contact joints (the toes, else the feet) over the
  frame pairs where the joint is within :data:`CONTACT_HEIGHT_M` of the floor in both frames.
- **floor penetration**: per window, how far (mm) the lowest foot or toe joint goes below the floor (0 if
  never), averaged over windows, and the largest.

The floor is the plane y = 0 (Y up), as in the recordings' world frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from kinpred.skeleton.limits import JointLimits, branch_within_limits, joint_limits, limit_excess
from kinpred.skeleton.rotations import rotmat_to_rotvec
from kinpred.skeleton.skeleton import AgentState, Skeleton
from kinpred.skeleton.urdf import rotations_to_urdf_angles, urdf_angles_to_rotations

CONTACT_HEIGHT_M = 0.05
UP_AXIS = 1
MM_PER_M = 1000.0
# Fewer steps than the export's: the metric needs the angles, not a residual to 1e-4 mm.
IK_ITERATIONS = 10
IK_WINDOWS = 32


def contact_joints(names: Sequence[str]) -> list[int]:
    """Indices of the toe joints (names containing "toe"), else of the foot joints ("foot")."""
    for word in ("toe", "foot"):
        found = [j for j, name in enumerate(names) if word in name.lower()]
        if found:
            return found
    return []


def foot_joints(names: Sequence[str]) -> list[int]:
    """Indices of every foot and toe joint."""
    return [j for j, name in enumerate(names) if "foot" in name.lower() or "toe" in name.lower()]


def limit_violations(angles: np.ndarray, limits: JointLimits) -> tuple[np.ndarray, np.ndarray]:
    """(..., N) URDF angles -> (..., N) bool outside the limits and (..., N) excess in degrees, each joint's
    rotation on its Euler branch nearer the limits."""
    excess = np.rad2deg(limit_excess(branch_within_limits(angles, limits.lower, limits.upper),
                                     limits.lower, limits.upper))
    return excess > 1e-6, excess


def angular_velocities(local_rotations: torch.Tensor, fps: float) -> torch.Tensor:
    """(..., T, J, 3, 3) local rotations -> (..., T-1, J-1, 3) angular velocity (rad/s) of each non-root joint
    between consecutive frames, in the joint's frame: log(R_t^T R_t+1) * fps."""
    relative = local_rotations[..., :-1, 1:, :, :].transpose(-1, -2) @ local_rotations[..., 1:, 1:, :, :]
    return rotmat_to_rotvec(relative) * fps


def peak_velocity_acceleration(local_rotations: torch.Tensor, fps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., T, J, 3, 3) -> per sequence (...,) the largest joint angular speed (rad/s) and the largest
    |change of angular velocity| * fps (rad/s^2) over frames and non-root joints."""
    omega = angular_velocities(local_rotations, fps)
    speed = omega.norm(dim=-1).flatten(-2).amax(-1)
    acceleration = ((omega[..., 1:, :, :] - omega[..., :-1, :, :]).norm(dim=-1) * fps).flatten(-2).amax(-1)
    return speed, acceleration


def foot_skating(positions: torch.Tensor, joints: Sequence[int], fps: float,
                 threshold: float = CONTACT_HEIGHT_M) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., T, J, 3) meters -> (sum of horizontal speeds in mm/s, number of frame pairs) over the frame pairs
    where a ``joints`` joint is below ``threshold`` above the floor in both frames; (...,) each."""
    feet = positions[..., list(joints), :]
    height = feet[..., UP_AXIS]
    contact = (height[..., 1:, :] < threshold) & (height[..., :-1, :] < threshold)
    step = feet[..., 1:, :, :] - feet[..., :-1, :, :]
    horizontal = [axis for axis in range(3) if axis != UP_AXIS]
    speed = step[..., horizontal].norm(dim=-1) * fps * MM_PER_M
    return (speed * contact).flatten(-2).sum(-1), contact.flatten(-2).sum(-1)


def floor_penetration_mm(positions: torch.Tensor, joints: Sequence[int]) -> torch.Tensor:
    """(..., T, J, 3) meters -> (...,) how far below the floor (mm, >= 0) the lowest of ``joints`` goes."""
    lowest = positions[..., list(joints), UP_AXIS].flatten(-2).amin(-1)
    return (-lowest).clamp_min(0.0) * MM_PER_M


def fitted_rotations(future: AgentState, last_observed: torch.Tensor, skeleton: Skeleton,
                     limits: JointLimits) -> tuple[torch.Tensor, torch.Tensor]:
    """Local rotations (B, F, J, 3, 3) of a position prediction (B, F, J, 3) by the export's IK within
    ``limits``, each window warm-started from its last observed rotations (B, J, 3, 3); and the IK residual
    (B, F) in mm."""
    from kinpred.skeleton.ik import IKConfig, fit_urdf_angles

    windows, frames, joints = future.positions.shape[:3]
    start = rotations_to_urdf_angles(last_observed.double(), skeleton)             # (B, N)
    repeat = lambda t: t[:, None].expand(windows, frames, *t.shape[1:]).flatten(0, 1)  # noqa: E731
    offsets = future.offsets.double()
    offsets = offsets[:, None].expand(windows, frames, joints, 3) if offsets.dim() == 3 else offsets
    fit = fit_urdf_angles(future.positions.double().flatten(0, 1), offsets.flatten(0, 1), skeleton,
                          repeat(last_observed[:, 0].double()), repeat(start), IKConfig(IK_ITERATIONS), limits)
    rotations = urdf_angles_to_rotations(fit.angles, fit.root_rotations, skeleton)
    return rotations.unflatten(0, (windows, frames)), fit.residual_mm.unflatten(0, (windows, frames))


class _Sums:
    """Running sums of one motion's plausibility figures."""

    def __init__(self):
        self.values: dict[str, float] = {}

    def add(self, key: str, value) -> None:
        self.values[key] = self.values.get(key, 0.0) + float(value)

    def peak(self, key: str, value) -> None:
        self.values[key] = max(self.values.get(key, 0.0), float(value))


class PlausibilityAccumulator:
    """The plausibility figures of one agent's predictions and of its ground truth, over batches of windows."""

    def __init__(self, skeleton: Skeleton, fps: float):
        self.skeleton, self.fps = skeleton, fps
        self.limits = joint_limits(skeleton)
        self.wide = joint_limits(skeleton, "wide")
        self.contact = contact_joints(skeleton.names)
        self.feet = foot_joints(skeleton.names)
        # ground_truth_ik_windows: the ground truth's angle figures on the windows a position model's IK covers.
        self.sums = {"model": _Sums(), "ground_truth": _Sums(), "ground_truth_ik_windows": _Sums()}
        self.fitted = False

    def _add_angles(self, sums: _Sums, rotations: torch.Tensor) -> None:
        """rotations (B, 1 + F, J, 3, 3): the last observed frame, then the future."""
        angles = rotations_to_urdf_angles(rotations[:, 1:].double(), self.skeleton).cpu().numpy()
        outside, excess = limit_violations(angles, self.limits)
        sums.add("dofs", outside.size)
        sums.add("outside", outside.sum())
        sums.peak("max_excess_deg", excess.max())
        speed, acceleration = peak_velocity_acceleration(rotations.double(), self.fps)
        sums.add("angle_windows", len(speed))
        sums.add("peak_velocity", speed.sum())
        sums.add("peak_acceleration", acceleration.sum())

    def _add_positions(self, sums: _Sums, positions: torch.Tensor) -> None:
        """positions (B, 1 + F, J, 3): the last observed frame, then the future."""
        sums.add("windows", len(positions))
        if self.contact:
            skate, pairs = foot_skating(positions.double(), self.contact, self.fps)
            sums.add("skate_mm_s", skate.sum())
            sums.add("contact_pairs", pairs.sum())
        if self.feet:
            penetration = floor_penetration_mm(positions[:, 1:].double(), self.feet)
            sums.add("penetration_mm", penetration.sum())
            sums.peak("penetration_max_mm", penetration.max())

    def add(self, predicted: AgentState, truth: AgentState, observed: int) -> None:
        """predicted: the future (B, F, ...); truth: the whole window (B, T, ...) with rotations."""
        future = predicted.positions.shape[1]
        predicted, truth = predicted.to("cpu"), truth.to("cpu")
        window = slice(observed - 1, observed + future)
        last = truth.local_rotations[:, observed - 1]
        model = self.sums["model"]
        self._add_positions(model, torch.cat([truth.positions[:, observed - 1:observed],
                                              predicted.positions.to(truth.positions.dtype)], dim=1))
        self._add_positions(self.sums["ground_truth"], truth.positions[:, window])
        self._add_angles(self.sums["ground_truth"], truth.local_rotations[:, window])
        first = self.sums["ground_truth_ik_windows"]
        count = IK_WINDOWS - int(first.values.get("angle_windows", 0))
        if count > 0:
            self._add_positions(first, truth.positions[:count, window])
            self._add_angles(first, truth.local_rotations[:count, window])
        rotations = predicted.local_rotations
        if rotations is None:
            self.fitted = True
            count = IK_WINDOWS - int(model.values.get("angle_windows", 0))
            if count <= 0:
                return
            subset = predicted.map_tensors(lambda t: t[:count])
            rotations, residual = fitted_rotations(subset, last[:count], self.skeleton, self.wide)
            model.add("ik_residual_mm", residual.mean(-1).sum())
            last = last[:count]
        self._add_angles(model, torch.cat([last[:, None].to(rotations.dtype), rotations], dim=1))

    def summary(self) -> dict:
        """{"model": {...}, "ground_truth": {...}, "ground_truth_ik_windows": {...}} (the last: the first
        :data:`IK_WINDOWS` windows, those of a position model's angle figures): windows, angle_windows (those of
        the angle figures),
        limit_kind, limit_violation_share, limit_max_excess_deg, peak_velocity_rad_s, peak_acceleration_rad_s2
        (means of the per-window peaks), foot_skating_mm_s, floor_penetration_mm (mean over windows),
        floor_penetration_max_mm; the model's also fitted (bool) and ik_residual_mm (the fitted windows' mean,
        or None)."""
        out = {}
        for key, sums in self.sums.items():
            v = sums.values
            windows, angle_windows = v["windows"], v["angle_windows"]
            out[key] = {
                "windows": int(windows), "angle_windows": int(angle_windows),
                "limit_kind": self.limits.kind,
                "limit_violation_share": v["outside"] / v["dofs"],
                "limit_max_excess_deg": v["max_excess_deg"],
                "peak_velocity_rad_s": v["peak_velocity"] / angle_windows,
                "peak_acceleration_rad_s2": v["peak_acceleration"] / angle_windows,
                "foot_skating_mm_s": v["skate_mm_s"] / v["contact_pairs"] if v.get("contact_pairs") else None,
                "floor_penetration_mm": v["penetration_mm"] / windows if "penetration_mm" in v else None,
                "floor_penetration_max_mm": v.get("penetration_max_mm"),
            }
        out["model"]["fitted"] = self.fitted
        model = self.sums["model"].values
        out["model"]["ik_residual_mm"] = model["ik_residual_mm"] / model["angle_windows"] if self.fitted else None
        return out

