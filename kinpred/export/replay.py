"""Replay an exported motion through pinocchio (an FK independent of kinpred's), and picture it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from kinpred.errors import KinpredError
from kinpred.skeleton.motion_csv import MotionTable, read_motion_csv


def _joint_links(urdf_root_link: str, angle_names: list[str]) -> list[str]:
    """The links named after skeleton joints: the root link, then ``J`` for each ``J_<axis>`` triple."""
    links = [urdf_root_link]
    for name in angle_names:
        if name[:-2] not in links:
            links.append(name[:-2])
    return links


def pinocchio_replay(urdf_xml: str, table: MotionTable) -> tuple[list[str], np.ndarray]:
    """World positions (F, J, 3) of the joint links of a URDF driven by ``table`` (the root placed by a
    pinocchio free-flyer at the table's root pose); returns (joint link names, positions)."""
    try:
        model = pin.buildModelFromXML(urdf_xml, pin.JointModelFreeFlyer())
    except (RuntimeError, ValueError) as error:
        raise KinpredError(f"pinocchio cannot load the URDF: {error}") from None
    missing = [name for name in table.joint_names if not model.existJointName(name)]
    if missing:
        raise KinpredError(f"the URDF has no joints {missing[:3]} named in the motion")
    # The URDF's root link is the first body on the free-flyer (joint 1).
    root_link = next(frame.name for frame in model.frames if frame.type == pin.BODY and frame.parentJoint == 1)
    links = _joint_links(root_link, table.joint_names)
    frame_ids = [model.getFrameId(name, pin.BODY) for name in links]
    columns = [model.joints[model.getJointId(name)].idx_q for name in table.joint_names]
    data = model.createData()
    q = pin.neutral(model)
    positions = np.zeros((len(table.times), len(links), 3))
    for f in range(len(table.times)):
        q[:3], q[3:7] = table.root_positions[f], table.root_quaternions[f]
        q[columns] = table.angles[f]
        pin.framesForwardKinematics(model, data, q)
        positions[f] = [data.oMf[frame].translation for frame in frame_ids]
    return links, positions


def replay_motion_csv(urdf_path: str | Path, csv_path: str | Path) -> np.ndarray:
    """Joint positions (F, J, 3), meters, of the exported motion ``csv_path`` replayed through pinocchio
    on the URDF ``urdf_path``; joints in skeleton order (root link first)."""
    try:
        xml = Path(urdf_path).read_text()
    except OSError as error:
        raise KinpredError(f"cannot read URDF: {error.strerror}", path=urdf_path) from None
    return pinocchio_replay(xml, read_motion_csv(csv_path))[1]


def plot_replay(positions_replayed: np.ndarray, positions_predicted: np.ndarray, path: str | Path,
                parents: tuple[int, ...] | None = None, frames: int = 4, title: str = "") -> Path:
    """PNG of a few frames of the motion replayed through pinocchio (solid) beside the prediction
    (dashed), both (F, J, 3) meters, Y up; with ``parents`` the bones are drawn, else only the joints."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = np.unique(np.linspace(0, len(positions_replayed) - 1, frames).astype(int))
    fig, axes = plt.subplots(1, 2, figsize=(10, 5), subplot_kw={"projection": "3d"})
    for ax, positions, label, style in ((axes[0], positions_replayed, "replayed in pinocchio", "-"),
                                        (axes[1], positions_predicted, "prediction", "--")):
        colors = plt.cm.viridis(np.linspace(0, 1, len(shown)))
        for color, f in zip(colors, shown):
            x, y, z = positions[f, :, 0], positions[f, :, 2], positions[f, :, 1]  # draw Y up
            ax.scatter(x, y, z, color=color, s=6)
            for j, parent in enumerate(parents or ()):
                if parent >= 0:
                    ax.plot([x[parent], x[j]], [y[parent], y[j]], [z[parent], z[j]], color=color, linestyle=style)
        ax.set_title(label)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")
        ax.set_zlabel("y (m)")
        ax.set_box_aspect(np.ptp(positions.reshape(-1, 3)[:, [0, 2, 1]], axis=0) + 1e-3)
    fig.suptitle(title or f"frames {', '.join(map(str, shown))}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
