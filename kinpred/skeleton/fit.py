"""A rigid skeleton and its local rotations, fitted to one subject's recorded joint positions.

Input: positions (F, J, 3) in kinpred's world frame (meters, Y up), no NaN (kinpred.data.gaps fills or
splits), joints in depth-first order (``parents``), and, where the recording has them, every joint's
world orientation (F, J, 3, 3).

Link lengths: the median over frames of each joint's distance to its parent.

Rest pose (the pose with every local rotation the identity), two conventions:
- with orientations: each offset is the median over frames of the child's position in its parent's frame,
  R_parent⁻¹ (p_child - p_parent) (scaled to the median length); local rotations are R_parent⁻¹ R_child,
  the root's the root's orientation. Nothing is fitted: the residual is how far the recording's own
  segments are from rigid.
- positions only: the subject's median posture seen in its heading frame (origin at the joint, axes:
  x = lateral, from the right to the left ``heading`` joint, flattened to the floor; y = up; z = x × y,
  forward, kinpred's BVH convention): each joint's children keep their median shape (Procrustes-aligned
  over frames, so a rigid group such as pelvis-hips stays rigid). The rotations start from an analytic
  guess (per joint, the rotation that best turns its children's rest offsets onto the recorded ones; for
  one child the smallest such turn from the parent's frame, so a bone inherits its parent's twist) and
  are refined by kinpred's one IK (kinpred.skeleton.ik, batched Levenberg-Marquardt over all frames), with a
  small pull toward the start that settles the twist positions cannot see.
Residuals: per frame and non-root joint, the distance in millimetres between the FK of the fitted motion
and the recorded position (the root is placed exactly).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import roma
import torch
from tqdm import tqdm

from kinpred.choices import POSITION_FIT_TOLERANCE_MM
from kinpred.errors import KinpredError
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.ik import IKConfig, fit_urdf_angles
from kinpred.skeleton.rotations import rotvec_to_rotmat
from kinpred.skeleton.skeleton import Motion, Skeleton
from kinpred.skeleton.urdf import rotations_to_urdf_angles, urdf_angles_to_rotations

# Every fitted joint rotates in this Euler order in BVH/URDF (HHI-Assist's).
CHANNEL_ORDER = "ZXY"
# Frames per IK batch: bounds the (F, 3J, 3J) normal matrices' memory.
_IK_CHUNK = 512


@dataclass(frozen=True)
class FitConfig:
    """ik: the IK's settings for position-only fits (and ``refine``); refine: with orientations, also
    refine the rotations by IK toward the positions (the start being the recorded rotations);
    tolerance_mm: a fit whose residual p95 exceeds this is flagged; positions_only: readers of recordings
    with orientations ignore them (fit by IK, as markerless keypoints are)."""

    ik: IKConfig = field(default_factory=lambda: IKConfig(iterations=30, prior_weight=1e-3))
    refine: bool = False
    tolerance_mm: float = POSITION_FIT_TOLERANCE_MM
    positions_only: bool = False


@dataclass
class SkeletonFit:
    """motion: the fitted motion (world frame, meters, Y up); residual_mm: (F, J) distances of FK to
    the recording, millimetres (column 0, the root, is 0 by construction); method: "orientations",
    "orientations+ik" or "ik"."""

    motion: Motion
    residual_mm: np.ndarray
    method: str
    tolerance_mm: float

    def summary(self) -> dict:
        """JSON-ready residual figures over every non-root joint in every frame, and per joint."""
        values = self.residual_mm[:, 1:]
        names = self.motion.skeleton.names
        p95 = float(np.percentile(values, 95))
        return {"method": self.method, "frames": int(values.shape[0]), "mean_mm": float(values.mean()),
                "p95_mm": p95, "max_mm": float(values.max()), "tolerance_mm": self.tolerance_mm,
                "flagged": p95 > self.tolerance_mm,
                "per_joint_p95_mm": {names[j]: float(np.percentile(self.residual_mm[:, j], 95))
                                     for j in range(1, len(names))},
                "per_frame_mean_mm": values.mean(axis=1).round(4).tolist(),
                "link_lengths_m": dict(zip(names[1:], self.motion.skeleton.link_lengths().round(6).tolist()))}


def _check(positions: np.ndarray, parents: tuple[int, ...]) -> None:
    if positions.ndim != 3 or positions.shape[1:] != (len(parents), 3):
        raise KinpredError(f"fit: positions must be (F, {len(parents)}, 3), got {positions.shape}")
    if not np.isfinite(positions).all():
        raise KinpredError("fit: positions hold NaN; fill or split the gaps first (kinpred.data.gaps)")


def median_lengths(positions: np.ndarray, parents: tuple[int, ...]) -> np.ndarray:
    """(J,) median over frames of each joint's distance to its parent (0 for the root); positions (F, J, 3)."""
    lengths = np.zeros(len(parents))
    for joint, parent in enumerate(parents[1:], start=1):
        lengths[joint] = np.median(np.linalg.norm(positions[:, joint] - positions[:, parent], axis=-1))
    return lengths


def _scaled(vectors: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Vectors (..., 3) scaled to ``lengths`` (...)."""
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True) * lengths[..., None]


def offsets_from_orientations(positions: np.ndarray, rotations: np.ndarray, parents: tuple[int, ...]) -> np.ndarray:
    """(J, 3) rest offsets: median over frames of R_parent⁻¹ (p_child - p_parent), at the median length.

    positions (F, J, 3); rotations (F, J, 3, 3) world orientations.
    """
    offsets = np.zeros((len(parents), 3))
    parent_index = list(parents[1:])
    local = np.einsum("fjba,fjb->fja", rotations[:, parent_index], positions[:, 1:] - positions[:, parent_index])
    offsets[1:] = _scaled(np.median(local, axis=0), median_lengths(positions, parents)[1:])
    return offsets


def heading_frames(positions: np.ndarray, left: int, right: int) -> np.ndarray:
    """(F, 3, 3) heading frames, columns x = lateral (right -> left joint, on the floor), y = up, z = forward.

    positions (F, J, 3), Y up.
    """
    lateral = positions[:, left] - positions[:, right]
    lateral[:, 1] = 0.0
    norm = np.linalg.norm(lateral, axis=-1)
    if (norm < 1e-6).any():
        raise KinpredError(f"fit: the heading joints are above one another in frame {int(np.argmax(norm < 1e-6))}")
    lateral /= norm[:, None]
    up = np.broadcast_to(np.array([0.0, 1.0, 0.0]), lateral.shape)
    return np.stack([lateral, up, np.cross(lateral, up)], axis=-1)


def _register(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations R minimizing sum |R source_i - target_i|²; source, target (..., N, 3)."""
    as_tensor = lambda a: torch.from_numpy(np.ascontiguousarray(a))  # noqa: E731
    return roma.rigid_vectors_registration(as_tensor(source), as_tensor(target)).numpy()


def offsets_from_positions(positions: np.ndarray, parents: tuple[int, ...], heading: np.ndarray) -> np.ndarray:
    """(J, 3) rest offsets, positions-only convention (module docstring); heading (F, 3, 3) from
    :func:`heading_frames`."""
    lengths = median_lengths(positions, parents)
    offsets = np.zeros((len(parents), 3))
    for joint in range(len(parents)):
        children = [c for c, p in enumerate(parents) if p == joint]
        if not children:
            continue
        seen = np.einsum("fba,fcb->fca", heading, positions[:, children] - positions[:, joint, None])
        shape = np.median(seen, axis=0)
        if len(children) > 1:
            # The children's common shape: each frame's turned onto the first frame's, then the median,
            # turned back to the median orientation.
            aligned = np.einsum("fab,fcb->fca", _register(seen, np.broadcast_to(seen[0], seen.shape)), seen)
            common = np.median(aligned, axis=0)
            shape = common @ _register(common, shape).T
        offsets[children] = _scaled(shape, lengths[children])
    return offsets


def _smallest_turns(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(F, 3, 3) smallest rotations turning directions ``source`` (F, 3) onto ``target`` (F, 3)."""
    source = source / np.linalg.norm(source, axis=-1, keepdims=True)
    target = target / np.linalg.norm(target, axis=-1, keepdims=True)
    axis = np.cross(source, target)
    sine, cosine = np.linalg.norm(axis, axis=-1), (source * target).sum(-1)
    rotvec = axis / np.maximum(sine, 1e-12)[:, None] * np.arctan2(sine, cosine)[:, None]
    return rotvec_to_rotmat(torch.from_numpy(rotvec)).numpy()


def analytic_rotations(positions: np.ndarray, offsets: np.ndarray, parents: tuple[int, ...],
                       lateral: np.ndarray) -> np.ndarray:
    """(F, J, 3, 3) local rotations of the IK's start (module docstring).

    positions (F, J, 3); offsets (J, 3); lateral (F, 3) the recorded lateral direction, which with the
    root's children fixes the root's rotation (rest lateral: +x).
    """
    frames, joints = positions.shape[:2]
    world = np.zeros((frames, joints, 3, 3))
    for joint in range(joints):
        children = [c for c, p in enumerate(parents) if p == joint]
        recorded = positions[:, children] - positions[:, joint, None]
        if joint == 0:
            rest = np.concatenate([offsets[children], [[1.0, 0.0, 0.0]]])
            recorded = np.concatenate([recorded, lateral[:, None]], axis=1)
            world[:, 0] = _register(np.broadcast_to(rest, recorded.shape), recorded)
        elif len(children) > 1:
            world[:, joint] = _register(np.broadcast_to(offsets[children], recorded.shape), recorded)
        elif children:
            parent = world[:, parents[joint]]
            world[:, joint] = _smallest_turns(parent @ offsets[children[0]], recorded[:, 0]) @ parent
        else:
            world[:, joint] = world[:, parents[joint]]
    local = world.copy()
    local[:, 1:] = np.swapaxes(world[:, list(parents[1:])], -1, -2) @ world[:, 1:]
    return local


def residuals_mm(motion: Motion, positions: np.ndarray) -> np.ndarray:
    """(F, J) distances, millimetres, between the FK of ``motion`` and ``positions`` (F, J, 3)."""
    skeleton = motion.skeleton
    fitted = ForwardKinematics(skeleton.parents).positions(
        torch.from_numpy(motion.local_rotations), torch.from_numpy(skeleton.offsets),
        torch.from_numpy(motion.root_translation)).numpy()
    return np.linalg.norm(fitted - positions, axis=-1) * 1000


def _refine(positions: np.ndarray, local: np.ndarray, skeleton: Skeleton, config: IKConfig,
            progress: bool) -> np.ndarray:
    """Local rotations (F, J, 3, 3) refined by the IK from ``local``, in chunks of frames."""
    refined = np.empty_like(local)
    chunks = range(0, len(positions), _IK_CHUNK)
    for start in tqdm(chunks, desc="IK", unit="chunk", disable=not progress or len(chunks) < 2):
        part = slice(start, start + _IK_CHUNK)
        start_rotations = torch.from_numpy(local[part])
        fit = fit_urdf_angles(torch.from_numpy(positions[part]), torch.from_numpy(skeleton.offsets), skeleton,
                              start_rotations[:, 0], rotations_to_urdf_angles(start_rotations, skeleton), config)
        refined[part] = urdf_angles_to_rotations(fit.angles, fit.root_rotations, skeleton).numpy()
    return refined


def rest_offsets(parents: tuple[int, ...], positions: np.ndarray, orientations: np.ndarray | None = None,
                 heading: tuple[int, int] | None = None) -> np.ndarray:
    """(J, 3) a subject's rest offsets from its frames ``positions`` (F, J, 3) (e.g. every valid frame of
    its takes), with their ``orientations`` (F, J, 3, 3) or else the ``heading`` (left, right) joints."""
    positions = np.asarray(positions, dtype=np.float64)
    _check(positions, parents)
    if orientations is not None:
        return offsets_from_orientations(positions, np.asarray(orientations, dtype=np.float64), parents)
    if heading is None:
        raise KinpredError("fit: without orientations the skeleton needs heading joints (skeleton.heading)")
    return offsets_from_positions(positions, parents, heading_frames(positions, *heading))


def fit_skeleton(names: tuple[str, ...], parents: tuple[int, ...], positions: np.ndarray, fps: float,
                 orientations: np.ndarray | None = None, heading: tuple[int, int] | None = None,
                 config: FitConfig = FitConfig(), offsets: np.ndarray | None = None,
                 progress: bool = False) -> SkeletonFit:
    """Fit a skeleton and motion to ``positions`` (F, J, 3) (module docstring).

    orientations: (F, J, 3, 3) world rotations of the joints' frames, or None (then ``heading``, the
    (left, right) joints, is needed); offsets: (J, 3) the subject's rest offsets (:func:`rest_offsets`),
    by default those of these frames.
    """
    positions = np.asarray(positions, dtype=np.float64)
    _check(positions, parents)
    if offsets is None:
        offsets = rest_offsets(parents, positions, orientations, heading)
    if orientations is not None:
        orientations = np.asarray(orientations, dtype=np.float64)
        local = orientations.copy()
        local[:, 1:] = np.swapaxes(orientations[:, list(parents[1:])], -1, -2) @ orientations[:, 1:]
        method = "orientations"
    else:
        if heading is None:
            raise KinpredError("fit: without orientations the skeleton needs heading joints (skeleton.heading)")
        local = analytic_rotations(positions, offsets, parents, heading_frames(positions, *heading)[:, :, 0])
        method = "ik"
    skeleton = Skeleton(tuple(names), tuple(parents), np.asarray(offsets, dtype=np.float64),
                        (CHANNEL_ORDER,) * len(names))
    if method == "ik" or config.refine:
        local = _refine(positions, local, skeleton, config.ik, progress)
        method = "orientations+ik" if orientations is not None else "ik"
    motion = Motion(skeleton, positions[:, 0] - skeleton.offsets[0], local, float(fps))
    return SkeletonFit(motion, residuals_mm(motion, positions), method, config.tolerance_mm)
