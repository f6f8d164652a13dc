"""The HHI-Assist paper's published figures (Saadatnejad et al., RA-L 2025), as data for the report.

These were measured on the real HHI-Assist dataset; the report prints them beside this project's
figures only with that label, never as comparable absolute numbers for generated data.
MPJPE in mm, pelvis-aligned; keys as in :func:`kinpred.evaluation.metrics.mpjpe_at_horizons`; a figure
the paper does not state is absent.
"""

from __future__ import annotations

PAPER_LABEL = "paper, real HHI-Assist"
ROLES = ("CG", "CR")  # the paper's agents: caregiver, care receiver

_HORIZON_KEYS = ("85", "330", "580", "750", "1000", "avg")


def _row(cg: tuple[float, ...], cr: tuple[float, ...]) -> dict[str, dict[str, float]]:
    return {"CG": dict(zip(_HORIZON_KEYS, cg)), "CR": dict(zip(_HORIZON_KEYS, cr))}


# Table III: MPJPE at 85/330/580/750/1000 ms and the average over the 24 future frames.
TABLE_III: dict[str, dict[str, dict[str, float]]] = {
    "Const-Vel": _row((5.2, 40.5, 89.3, 124.1, 176.6, 80.6), (5.4, 33.7, 72.8, 100.9, 143.9, 66.0)),
    "Zero-Vel": _row((14.5, 64.0, 92.9, 109.3, 123.8, 72.7), (10.8, 39.0, 62.8, 76.7, 95.4, 54.7)),
    "DSTFormer": _row((8.5, 32.7, 62.7, 81.2, 105.0, 54.8), (8.3, 24.4, 44.1, 57.3, 77.9, 39.9)),
    "siMLPe": _row((6.9, 30.9, 58.9, 76.8, 100.2, 51.7), (6.5, 23.1, 43.0, 56.0, 75.7, 38.5)),
    "TCD": _row((6.9, 31.8, 60.2, 78.1, 100.1, 52.0), (6.4, 23.9, 42.8, 55.5, 73.9, 37.5)),
    "IDD": _row((6.1, 29.8, 58.6, 74.6, 94.0, 50.4), (5.5, 21.7, 39.6, 49.5, 63.2, 34.3)),
}

# Table IV: IDD on positions vs on joint angles (rotation matrices); the paper states 1000 ms and avg,
# and the link-length consistency (mean |delta| and std vs the last observed frame, mm).
TABLE_IV: dict[str, dict] = {
    "IDD": {"CG": {"1000": 94.0, "avg": 50.4}, "CR": {"1000": 63.2, "avg": 34.3},
            "link_length": {"mean_abs": 7.1, "std": 14.84}},
    "IDD rotmat": {"CG": {"1000": 99.9, "avg": 54.0}, "CR": {"1000": 67.6, "avg": 36.8},
                   "link_length": {"mean_abs": 0.0, "std": 0.0}},
}

# Trained on tasks 1-2, tested on task 3 (lay-to-stand from the floor).
GENERALIZATION: dict[str, dict[str, dict[str, float]]] = {
    "IDD": {"CG": {"1000": 154.8, "avg": 89.3}, "CR": {"1000": 113.8, "avg": 62.5}},
}

# The partner observed 0.5 s longer than the agent (delayed coupling).
DELAYED: dict[str, dict[str, dict[str, float]]] = {
    "IDD": {"CG": {"1000": 89.9, "avg": 47.6}, "CR": {"1000": 60.0, "avg": 32.5}},
}
