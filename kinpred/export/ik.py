"""Inverse kinematics: URDF joint angles (and the free-flyer root rotation) fitted to joint positions.

Position models predict joint positions only; a robot needs joint angles. The fit runs our differentiable
FK on all frames at once (frames are independent, so one L-BFGS problem over the batch is the same as F
small ones), warm-started from a given pose (the last observed one), with every angle kept within its
limits by the parametrization angle = limit * sin(u).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from kinpred.errors import KinpredError
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.rotations import rotvec_to_rotmat
from kinpred.skeleton.skeleton import Skeleton
from kinpred.skeleton.urdf import JOINT_LIMIT, urdf_angles_to_rotations


@dataclass(frozen=True)
class IKConfig:
    """iterations: L-BFGS iterations (each with a strong-Wolfe line search); limit: |angle| bound in
    radians (the URDF's)."""

    iterations: int = 200
    limit: float = JOINT_LIMIT


@dataclass
class IKFit:
    """angles (F, 3*(J-1)) radians; root_rotations (F, 3, 3); residual_mm (F,): mean distance of the
    non-root joints to their targets, millimetres (the root joint is placed exactly)."""

    angles: torch.Tensor
    root_rotations: torch.Tensor
    residual_mm: torch.Tensor


def fit_urdf_angles(target_positions: torch.Tensor, offsets: torch.Tensor, skeleton: Skeleton,
                    init_root_rotation: torch.Tensor, init_angles: torch.Tensor,
                    config: IKConfig = IKConfig()) -> IKFit:
    """Fit URDF angles and root rotations to ``target_positions`` (F, J, 3) meters, world frame.

    offsets: (J, 3) the subject's offsets; init_root_rotation: (3, 3) or (F, 3, 3); init_angles:
    (3*(J-1),) or (F, 3*(J-1)), within the limits. The root joint's position is the target's. Runs in
    float64 on the targets' device.
    """
    frames, joints = target_positions.shape[0], skeleton.num_joints
    if target_positions.shape[1:] != (joints, 3):
        raise KinpredError(f"IK targets must be (F, {joints}, 3), got {tuple(target_positions.shape)}")
    device = target_positions.device
    as64 = lambda t: torch.as_tensor(t, dtype=torch.float64, device=device)  # noqa: E731
    target, offsets = as64(target_positions), as64(offsets)
    init_angles = as64(init_angles).expand(frames, 3 * (joints - 1))
    init_root = as64(init_root_rotation).expand(frames, 3, 3)
    if (init_angles.abs() > config.limit).any():
        raise KinpredError(f"IK initial angles exceed the joint limit of {config.limit} rad")
    # angle = limit * sin(u) keeps every angle within its limits; the root turns by a rotation vector
    # relative to its initial rotation (far from the rotation vector's singularity at pi).
    u = torch.asin(init_angles / config.limit).clone().requires_grad_()
    root_delta = torch.zeros(frames, 3, dtype=torch.float64, device=device, requires_grad=True)
    fk = ForwardKinematics(skeleton.parents)
    root_translation = target[:, 0] - offsets[0]

    def positions() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        angles = config.limit * torch.sin(u)
        root = init_root @ rotvec_to_rotmat(root_delta)
        return fk.positions(urdf_angles_to_rotations(angles, root, skeleton), offsets, root_translation), angles, root

    optimizer = torch.optim.LBFGS([u, root_delta], lr=1.0, max_iter=config.iterations,
                                  tolerance_grad=1e-12, tolerance_change=1e-15, history_size=20,
                                  line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        # Squared error in mm^2, summed over frames: each frame's own least-squares problem.
        loss = ((positions()[0] - target) * 1000).square().sum(-1).mean(-1).sum()
        loss.backward()
        return loss

    optimizer.step(closure)
    with torch.no_grad():
        fitted, angles, root = positions()
        residual = ((fitted - target).norm(dim=-1)[:, 1:] * 1000).mean(-1)
    return IKFit(angles.detach(), root.detach(), residual)


def unwrap_angles(angles: np.ndarray) -> np.ndarray:
    """(F, N) angles made continuous in time (np.unwrap per column), each column then shifted by a
    multiple of 2 pi so that its mean lies within [-pi, pi] (single values may still pass +-pi)."""
    unwrapped = np.unwrap(angles, axis=0)
    return unwrapped - 2 * np.pi * np.round(unwrapped.mean(axis=0) / (2 * np.pi))
