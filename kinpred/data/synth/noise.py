"""Small mocap-like measurement noise: joint-angle jitter and root position jitter, a few frames long."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from kinpred.skeleton.rotations import rotvec_to_rotmat
from kinpred.skeleton.skeleton import Motion

from kinpred.data.synth.profiles import smooth_noise


@dataclass(frozen=True)
class MocapNoise:
    """Std of the jitter a marker-based solve adds: per joint angle (degrees) and root position (m)."""

    angle_deg: float = 0.04
    position_m: float = 0.0005
    timescale_s: float = 0.015


def with_mocap_noise(motion: Motion, rng: np.random.Generator, noise: MocapNoise = MocapNoise()) -> Motion:
    """``motion`` with each local rotation turned by a small random rotation and the root jittered."""
    frames, joints = motion.local_rotations.shape[:2]
    rotvec = np.deg2rad(noise.angle_deg) * smooth_noise(rng, frames, motion.fps, (joints, 3), noise.timescale_s)
    jitter = rotvec_to_rotmat(torch.from_numpy(rotvec)).numpy()
    shift = noise.position_m * smooth_noise(rng, frames, motion.fps, (3,), noise.timescale_s)
    return Motion(motion.skeleton, motion.root_translation + shift, motion.local_rotations @ jitter, motion.fps)
