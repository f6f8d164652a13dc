"""Tiny HHI-Assist-style datasets for the kinpred.data tests: BVH files with random motion, real names.

The motion is kept as Euler angles so that tests can compute reference positions with scipy, independently
of kinpred's BVH reader and FK.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from kinpred.skeleton.bvh import write_bvh
from kinpred.skeleton.hhi import HHI_PARENTS, hhi_skeleton
from kinpred.skeleton.skeleton import Motion, Skeleton

# Rest offsets (m) of a ~1.7 m person in the Motive layout, Y up, the person facing +Z.
BASE_OFFSETS = np.array([
    [0, 0, 0], [0, 0.10, 0], [0, 0.16, 0], [0, 0.20, 0], [0, 0.10, 0.02],
    [0.04, 0.14, 0], [0.13, 0, 0], [0.28, 0, 0], [0.25, 0, 0],
    [-0.04, 0.14, 0], [-0.13, 0, 0], [-0.28, 0, 0], [-0.25, 0, 0],
    [0.09, 0, 0], [0, -0.42, 0], [0, -0.41, 0], [0, -0.05, 0.13],
    [-0.09, 0, 0], [0, -0.42, 0], [0, -0.41, 0], [0, -0.05, 0.13],
])
END_SITES = {4: np.array([0, 0.12, 0]), 8: np.array([0.08, 0, 0]), 12: np.array([-0.08, 0, 0]),
             16: np.array([0, 0, 0.05]), 20: np.array([0, 0, 0.05])}


@dataclass
class WrittenFile:
    """A BVH file written by :func:`write_person`, with the numbers it was made from."""

    path: Path
    angles_deg: np.ndarray   # (F, J, 3) ZXY intrinsic
    root_translation: np.ndarray  # (F, 3)
    offsets: np.ndarray      # (J, 3)


def subject_offsets(rng: np.random.Generator) -> np.ndarray:
    """Plausible per-subject offsets: the base scaled by a height factor, with small per-segment variation."""
    return BASE_OFFSETS * rng.uniform(0.9, 1.1) * rng.uniform(0.97, 1.03, size=(len(BASE_OFFSETS), 1))


def write_person(path: Path, rng: np.random.Generator, frames: int, fps: float = 120.0,
                 skeleton: Skeleton | None = None) -> WrittenFile:
    """Write random smooth-ish motion of one person (HHI skeleton unless ``skeleton``) to ``path``."""
    skeleton = skeleton or hhi_skeleton(subject_offsets(rng), END_SITES)
    joints = skeleton.num_joints
    angles = np.cumsum(rng.normal(0, 2.0, size=(frames, joints, 3)), axis=0) + rng.uniform(-30, 30, (1, joints, 3))
    angles[..., 1] = np.clip(angles[..., 1], -80, 80)  # keep the middle (X) angle away from gimbal lock
    translation = np.cumsum(rng.normal(0, 0.005, size=(frames, 3)), axis=0) + np.array([0.0, 0.95, 0.0])
    rotations = Rotation.from_euler("ZXY", angles.reshape(-1, 3), degrees=True).as_matrix()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bvh(path, Motion(skeleton, translation, rotations.reshape(frames, joints, 3, 3), fps))
    return WrittenFile(path, angles, translation, np.asarray(skeleton.offsets))


def take_file_names(cg: str, cr: str, token: str, take: int, date: str | None = "2023-07-26",
                    tags: tuple[str, str] = ("CG", "CR")) -> tuple[str, str]:
    """The two file names of a take in the HHI-Assist pattern (CG's file first)."""
    when = f" [{date}]" if date else ""
    stem = f"{cg}({tags[0]})_{cr}({tags[1]})_{token}_Take {take}{when}"
    return f"{stem}_{cg}_50.bvh", f"{stem}_{cr}_50.bvh"


def write_take(root: Path, folder: str, cg: str, cr: str, token: str, take: int, rng: np.random.Generator,
               frames: int = 300, cr_frames: int | None = None, cr_fps: float = 120.0,
               tags: tuple[str, str] = ("CG", "CR"), date: str | None = "2023-07-26",
               cr_skeleton: Skeleton | None = None) -> tuple[WrittenFile, WrittenFile]:
    """Write both files of one take under ``root/folder``; returns (CG file, CR file)."""
    cg_name, cr_name = take_file_names(cg, cr, token, take, date, tags)
    return (write_person(root / folder / cg_name, rng, frames),
            write_person(root / folder / cr_name, rng, cr_frames or frames, cr_fps, cr_skeleton))


def reference_positions(written: WrittenFile) -> np.ndarray:
    """(F, J, 3) joint positions by per-joint scipy rotations: p_j = p_parent + R_parent(offset_j)."""
    frames, joints = written.angles_deg.shape[:2]
    local = [Rotation.from_euler("ZXY", written.angles_deg[:, j], degrees=True) for j in range(joints)]
    world: list[Rotation] = []
    positions = np.zeros((frames, joints, 3))
    for joint, parent in enumerate(HHI_PARENTS):
        if parent < 0:
            world.append(local[0])
            positions[:, 0] = written.root_translation + written.offsets[0]
        else:
            world.append(world[parent] * local[joint])
            positions[:, joint] = positions[:, parent] + world[parent].apply(written.offsets[joint])
    return positions
