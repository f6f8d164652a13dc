"""Metrics, evaluation rows, experiment plans, the report with plots, and the embedded demo.

The report, plots, experiments and demo live in their submodules (``kinpred.evaluation.experiment``,
``.report``, ``.plots``, ``.demo``) and are imported from there, so that importing the metrics stays light.
"""

from kinpred.evaluation.evaluate import evaluate
from kinpred.evaluation.metrics import (HORIZONS_MS, calibrated_link_lengths, horizon_frames, link_length_deviation,
                                        link_lengths, mpjpe_at_horizons, mpjpe_per_frame, pose_errors_mm)

__all__ = ["HORIZONS_MS", "calibrated_link_lengths", "evaluate", "horizon_frames", "link_length_deviation",
           "link_lengths", "mpjpe_at_horizons", "mpjpe_per_frame", "pose_errors_mm"]
