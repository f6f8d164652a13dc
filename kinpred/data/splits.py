"""Splits by participant pair: the official HHI-Assist lists, the generalization split and pre-training."""

from __future__ import annotations

from collections.abc import Iterable

from kinpred.data.manifest import Take
from kinpred.errors import KinpredError

OFFICIAL_SPLITS: dict[str, tuple[str, ...]] = {
    "train": ("AA-RM", "AB-JB", "BC-CC", "BC-HKG", "BC-JH", "SL-JH", "BC-LPR", "ED-GG", "ED-MT", "JB-BC",
              "RM-ED", "SR-LPR", "SL-LPR", "PH-BC", "ED-EC"),
    "val": ("SC-PH",),
    "test": ("GR-JW", "OP-MF", "KT-MA"),
}
SPLIT_NAMES = ("train", "val", "test", "generalization_train", "generalization_test", "pretrain")

# Tasks 1-2 (sit-to-stand, lay-to-sit) are the benchmark; 3 (lay-to-stand) only tests generalization;
# 4 (unconstrained) is only for pre-training.
BENCHMARK_TASKS = (1, 2)
GENERALIZATION_TEST_TASKS = (3,)
PRETRAIN_TASKS = (4,)


def split_takes(takes: Iterable[Take], split: str) -> list[Take]:
    """The takes of ``split`` (one of SPLIT_NAMES), in their given order.

    train / val / test: tasks 1-2 of that split's pairs; generalization_train: tasks 1-2 of the train and
    val pairs; generalization_test: task 3; pretrain: task 4 (any pair).
    """
    if split in OFFICIAL_SPLITS:
        pairs, tasks = set(OFFICIAL_SPLITS[split]), BENCHMARK_TASKS
    elif split == "generalization_train":
        pairs, tasks = set(OFFICIAL_SPLITS["train"] + OFFICIAL_SPLITS["val"]), BENCHMARK_TASKS
    elif split == "generalization_test":
        pairs, tasks = None, GENERALIZATION_TEST_TASKS
    elif split == "pretrain":
        pairs, tasks = None, PRETRAIN_TASKS
    else:
        raise KinpredError(f"unknown split {split!r}; expected one of {', '.join(SPLIT_NAMES)}")
    return [take for take in takes if take.task in tasks and (pairs is None or take.pair in pairs)]


def unassigned_takes(takes: Iterable[Take]) -> list[Take]:
    """Takes that no split uses (tasks 1-2 of a pair in no official list), so that reports can list them."""
    takes = list(takes)
    used = {id(take) for split in SPLIT_NAMES for take in split_takes(takes, split)}
    return [take for take in takes if id(take) not in used]
