"""Robot-ready export: URDF + motion CSV (+ BVH + JSON for predictions), inverse kinematics, validation."""

from kinpred.export.motion import export_motion
from kinpred.export.replay import pinocchio_replay, plot_replay, replay_motion_csv

__all__ = ["export_motion", "pinocchio_replay", "plot_replay", "replay_motion_csv"]
