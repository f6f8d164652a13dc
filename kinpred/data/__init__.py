"""Datasets: HHI-Assist (manifest, index, splits) or any BVH or joint-position recordings described by a
dataset.toml (kinpred.data.dataset, kinpred.data.keypoint_dataset); the windowing protocol, windows, and the
synthetic generator."""

from kinpred.data.index import MANIFEST_NAME, MAX_TRIM_FRAMES, IndexResult, index_dataset
from kinpred.data.inspect import format_dataset_report, inspect_dataset
from kinpred.data.manifest import MANIFEST_COLUMNS, TASKS, Take, read_manifest, write_manifest
from kinpred.data.names import TakeFileName, maneuver_from_token, parse_take_filename
from kinpred.data.protocol import Protocol, official_window_count
from kinpred.data.splits import OFFICIAL_SPLITS, SPLIT_NAMES, split_takes
from kinpred.data.windows import WindowSet, load_take, load_windows

__all__ = ["IndexResult", "MANIFEST_COLUMNS", "MANIFEST_NAME", "MAX_TRIM_FRAMES", "OFFICIAL_SPLITS", "Protocol",
           "SPLIT_NAMES", "TASKS", "Take", "TakeFileName", "WindowSet", "format_dataset_report", "index_dataset",
           "inspect_dataset", "load_take", "load_windows", "maneuver_from_token", "official_window_count",
           "parse_take_filename", "read_manifest", "split_takes", "write_manifest"]
