"""Training seeds: a plan entry trained once per seed (a plan's ``training_seeds``), its figures averaged over the
seeds and its comparisons made seed by seed.

A row trained with several seeds holds the mean of every figure (:func:`mean_over_seeds`) and, under ``seeds``,
each seed's own row with its ``training_seed``; any other row stands for itself at every seed.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence


def mean_over_seeds(rows: Sequence[dict]) -> dict:
    """One row from the rows of one entry trained with different seeds: every number their mean (kept as it is
    where all are equal), lists entry by entry, tables key by key; any other value kept where the rows agree and
    None where they differ (each seed's row keeps its own)."""
    return _mean(list(rows))


def _mean(values: list):
    first = values[0]
    if all(isinstance(v, dict) for v in values) and all(v.keys() == first.keys() for v in values):
        return {key: _mean([v[key] for v in values]) for key in first}
    if all(isinstance(v, list) for v in values) and all(len(v) == len(first) for v in values):
        return [_mean(list(items)) for items in zip(*values)]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return first if all(v == first for v in values) else sum(values) / len(values)
    return first if all(v == first for v in values) else None


def seed_rows(row: dict) -> list[dict]:
    """The rows of each training seed of ``row`` (``row["seeds"]``), or ``[row]`` for a row of one run."""
    return row.get("seeds") or [row]


def training_seeds(row: dict) -> list[int | None]:
    """The training seed of each of :func:`seed_rows` (None: the config's own, one run)."""
    return [seeded.get("training_seed") for seeded in seed_rows(row)]


def mpjpe_ratios(row: dict, reference: dict, agent: str) -> list[float]:
    """Average MPJPE of ``row`` over ``reference``'s for ``agent``, seed by seed: each training seed's row over the
    reference's of the same seed, or over the reference itself where it is one run (a baseline)."""
    rows, references = seed_rows(row), seed_rows(reference)
    if len(references) == 1:
        references = references * len(rows)
    elif len(rows) == 1:
        rows = rows * len(references)
    return [r["mpjpe_mm"][agent]["avg"] / ref["mpjpe_mm"][agent]["avg"] for r, ref in zip(rows, references)]


def mean_and_spread(values: Sequence[float]) -> tuple[float, float | None]:
    """(mean, sample standard deviation) of ``values``; the deviation None for one value."""
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else None
