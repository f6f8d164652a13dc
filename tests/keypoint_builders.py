"""A 34-keypoint skeleton kinpred has never seen, and its motion, built here with scipy's rotations and a
numpy forward kinematics of the test's own (independent of kinpred's)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# (joint, parent): pelvis, spine and head with six face points, arms with hand and thumb, legs with heel and toe.
JOINTS = (
    ("pelvis", None), ("spine1", "pelvis"), ("spine2", "spine1"), ("spine3", "spine2"), ("neck", "spine3"),
    ("head", "neck"), ("nose", "head"), ("leye", "head"), ("reye", "head"), ("lear", "head"), ("rear", "head"),
    ("headtop", "head"),
    ("lclav", "spine3"), ("lshoulder", "lclav"), ("lelbow", "lshoulder"), ("lwrist", "lelbow"), ("lhand", "lwrist"),
    ("lthumb", "lwrist"),
    ("rclav", "spine3"), ("rshoulder", "rclav"), ("relbow", "rshoulder"), ("rwrist", "relbow"), ("rhand", "rwrist"),
    ("rthumb", "rwrist"),
    ("lhip", "pelvis"), ("lknee", "lhip"), ("lankle", "lknee"), ("lheel", "lankle"), ("ltoe", "lankle"),
    ("rhip", "pelvis"), ("rknee", "rhip"), ("rankle", "rknee"), ("rheel", "rankle"), ("rtoe", "rankle"),
)
NAMES = tuple(name for name, _ in JOINTS)
PARENTS = tuple(-1 if parent is None else NAMES.index(parent) for _, parent in JOINTS)
FPS = 30.0


def skeleton_toml(unit: str = "mm", up: str = "z", fps: float = FPS) -> str:
    """The [skeleton] table of this skeleton, parents listed in a shuffled (but valid) order."""
    lines = ["[skeleton]", f'unit = "{unit}"', f'up = "{up}"', f"fps = {fps}", 'pelvis = "pelvis"',
             'heading = ["lhip", "rhip"]', "", "[skeleton.parents]"]
    lines += [f'{name} = "{parent}"' for name, parent in reversed(JOINTS[1:])]
    return "\n".join(lines) + "\n"


def true_offsets(seed: int = 0) -> np.ndarray:
    """(J, 3) offsets, meters, in the parent's frame: random directions, lengths 5-40 cm."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(len(NAMES), 3))
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    offsets = directions * rng.uniform(0.05, 0.40, size=(len(NAMES), 1))
    offsets[0] = 0.0
    return offsets


def true_motion(frames: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(root_translation (F, 3), local rotations (F, J, 3, 3), world positions (F, J, 3)), meters, Z up:
    every joint swings smoothly (up to about 0.6 rad), the root turns about Z and walks."""
    rng = np.random.default_rng(seed + 1)
    t = np.arange(frames) / FPS
    amplitude = rng.uniform(0.2, 0.6, size=(len(NAMES), 3))
    frequency = rng.uniform(0.3, 1.2, size=(len(NAMES), 3))
    phase = rng.uniform(0, 2 * np.pi, size=(len(NAMES), 3))
    rotvec = amplitude * np.sin(2 * np.pi * frequency * t[:, None, None] + phase)
    rotvec[:, 0] = [0.0, 0.0, 0.0]
    local = Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(frames, len(NAMES), 3, 3)
    heading = Rotation.from_euler("z", 0.8 * t[:, None]).as_matrix()
    tilt = Rotation.from_rotvec(rotvec[:, 1] * 0.3).as_matrix()
    local[:, 0] = heading @ tilt
    root = np.stack([0.5 * t, 0.2 * np.sin(t), 0.95 + 0.02 * np.sin(3 * t)], axis=-1)
    return root, local, numpy_fk(PARENTS, true_offsets(seed), root, local)


def numpy_fk(parents, offsets: np.ndarray, root: np.ndarray, local: np.ndarray) -> np.ndarray:
    """World positions (F, J, 3) of local rotations (F, J, 3, 3), offsets (J, 3), root translation (F, 3)."""
    frames, joints = local.shape[:2]
    world_rot = np.zeros_like(local)
    positions = np.zeros((frames, joints, 3))
    for joint, parent in enumerate(parents):
        if parent < 0:
            world_rot[:, joint] = local[:, joint]
            positions[:, joint] = root + offsets[joint]
        else:
            world_rot[:, joint] = world_rot[:, parent] @ local[:, joint]
            positions[:, joint] = positions[:, parent] + world_rot[:, parent] @ offsets[joint]
    return positions


def z_up_to_y_up(points: np.ndarray) -> np.ndarray:
    """(..., 3) Z-up points seen in a Y-up frame: (x, y, z) -> (x, z, -y)."""
    return np.stack([points[..., 0], points[..., 2], -points[..., 1]], axis=-1)


def write_two_person_dataset(root, takes: int = 6, seconds: float = 8.0, noise_mm: float = 2.0,
                             seed: int = 0, noisy_take: int | None = None, noisy_mm: float = 8.0) -> dict:
    """A folder of two-person takes of this skeleton as the documented position CSVs (``take<k>_a.csv``,
    ``take<k>_b.csv``, millimetres, Z up, a ``frame`` column; the fps is the skeleton's), with ``noise_mm``
    of Gaussian noise per coordinate (``noisy_mm`` for agent b of take ``noisy_take``) and, in every take,
    dropouts: agent a loses its left wrist for 4 frames (filled) and agent b all joints for 12 frames (0.4 s:
    the take splits there). Agent a of every take is subject "a" (true_offsets(seed)), agent b subject "b"
    (true_offsets(seed + 1)), 1.5 m to the side.

    Returns {"skeleton": the TOML text, "offsets": {agent: (J, 3) meters}, "frames": frames per take,
    "b_gap": (start, stop) of agent b's dropout, "truth": {(k, agent): noise-free positions (F, J, 3) m, Z up},
    "written": {(k, agent): the positions written (F, J, 3) mm, NaN where dropped}}.
    """
    from pathlib import Path

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    frames = round(seconds * FPS)
    rng = np.random.default_rng(seed + 100)
    offsets = {"a": true_offsets(seed), "b": true_offsets(seed + 1)}
    b_gap = (frames // 2, frames // 2 + 12)
    truth, written = {}, {}
    for k in range(takes):
        for agent, shift in (("a", np.zeros(3)), ("b", np.array([0.0, 1.5, 0.0]))):
            root_translation, local, _ = true_motion(frames, seed + 10 * k + (agent == "b"))
            truth[k, agent] = numpy_fk(PARENTS, offsets[agent], root_translation + shift, local)
            noise = noisy_mm if (k, agent) == (noisy_take, "b") else noise_mm
            positions = truth[k, agent] * 1000 + rng.normal(scale=noise, size=truth[k, agent].shape)
            if agent == "a":
                positions[30:34, NAMES.index("lwrist")] = np.nan
            else:
                positions[b_gap[0]:b_gap[1]] = np.nan
            _write_csv(root / f"take{k}_{agent}.csv", positions)
            written[k, agent] = positions
    return {"skeleton": skeleton_toml(), "offsets": offsets, "frames": frames, "b_gap": b_gap, "truth": truth,
            "written": written}


def _write_csv(path, positions: np.ndarray) -> None:
    """The documented position CSV, written here without kinpred: ``frame``, then x, y, z per joint."""
    header = ["frame"] + [f"{name}_{axis}" for name in NAMES for axis in "xyz"]
    rows = [",".join(header)]
    for frame, values in enumerate(positions.reshape(len(positions), -1)):
        rows.append(",".join([str(frame)] + ["" if np.isnan(v) else f"{v:.4f}" for v in values]))
    path.write_text("\n".join(rows) + "\n")
