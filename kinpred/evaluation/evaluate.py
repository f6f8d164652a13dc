"""Evaluate a run (a trained model or a baseline) on a set of windows: the JSON row of the report.

The row's schema is fixed (see the README's "Evaluation" section)::

    {"model", "representation", "rotations", "split", "samples", "aggregate", "sampler", "steps", "delayed", "oracle",
     "windows", "fps", "ablate", "mpjpe_mm": {"CG": {"85", "330", "580", "750", "1000", "avg"}, "CR": {...}},
     (one key per agent, named by the dataset's roles; HHI-Assist: CG and CR)
     "best_of_n_mm", "apd_mm", "energy_score_mm": each {"CG": {the horizons}, "CR": ...} over the N samples,
     "link_length_mm": {"CG": {"mean_abs", "std", "mean_abs_vs_calibrated", "std_vs_calibrated"}, "CR": ...},
     "mpjpe_per_frame_mm": {"CG": [F values], "CR": [...]},
     "link_length_per_link_mm": {"CG": {"<parent>-<child>": {the four link figures}}, "CR": ...},
     "link_length_trace_mm": {"windows", "observed", "CG": {"<link>": {"mean": [T], "std": [T]}}, "CR": ...},
     "plausibility": {"CG": {"model": {...}, "ground_truth": {...}}, "CR": ...},
     two agents only: "root_mm": {"CG": {horizons, "avg"}, "CR": ...}, "relative_pelvis_mm": {horizons, "avg"},
     "contact_mm": {"avg", "windows", "threshold_m"},
     datasets of position files only: "fit_residual_mm": {"CG": {the horizons}, "CR": ...}}

On a dataset of position files (kinpred.data.keypoint_dataset) models see and learn the fitted motion, but
every position figure (MPJPE, the probabilistic and interaction metrics) is scored against the recorded
positions; ``fit_residual_mm`` is the fitted motion's own MPJPE against them on the same windows and frames
(what a perfect angle model would score), so that fitting error is not read as prediction error. The link
and plausibility figures use the fitted skeleton.

``mean_abs``/``std`` follow the paper: |length at a predicted frame - length at the last observed frame|,
mean and std over all windows, future frames and links; the ``_vs_calibrated`` pair compares with the
subject's calibrated lengths (the norms of the offsets) instead. The interaction metrics (global frame,
not pelvis-aligned) are defined in :mod:`kinpred.evaluation.interaction`. The trace holds the signed deviation
from the last observed length over every frame of the window (observed frames from the ground truth,
future frames from the prediction) for a few links, on up to ``trace_windows`` random windows (the
paper's Fig. 4). ``plausibility`` is :mod:`kinpred.evaluation.plausibility`'s, for the predictions and for the
ground truth of the same windows.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tqdm.auto import tqdm

from kinpred.choices import ABLATIONS, AGGREGATES
from kinpred.errors import KinpredError
from kinpred.evaluation.aggregate import best_of_n
from kinpred.evaluation.interaction import InteractionAccumulator
from kinpred.evaluation.metrics import (MM_PER_M, calibrated_link_lengths, link_lengths, link_names,
                                        mpjpe_at_horizons, pose_errors_mm)
from kinpred.evaluation.plausibility import PlausibilityAccumulator
from kinpred.evaluation.probabilistic import PROBABILISTIC_METRICS, ProbabilisticAccumulator
from kinpred.models.base import network_ablated
from kinpred.skeleton import AgentState

# Links whose length is traced over the window (the paper's Fig. 4: forearm and neck) where the tree has
# them; another tree's first two links to an end joint otherwise.
TRACE_LINKS: tuple[str, ...] = ("LeftForeArm-LeftHand", "Neck-Head")


class _Moments:
    """Running per-column mean and std (float64) over rows added in batches."""

    def __init__(self, columns: int):
        self.sum = torch.zeros(columns, dtype=torch.float64)
        self.squares = torch.zeros(columns, dtype=torch.float64)
        self.count = 0

    def add(self, values: torch.Tensor) -> None:
        """values: (..., columns); every leading entry is one row."""
        rows = values.detach().reshape(-1, self.sum.shape[0]).to("cpu", torch.float64)
        self.sum += rows.sum(dim=0)
        self.squares += (rows * rows).sum(dim=0)
        self.count += rows.shape[0]

    @staticmethod
    def _mean_std(total: torch.Tensor, squares: torch.Tensor, count: int) -> tuple[torch.Tensor, torch.Tensor]:
        mean = total / count
        return mean, (squares / count - mean * mean).clamp_min(0.0).sqrt()

    def columns(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(columns,) mean and std of each column."""
        return self._mean_std(self.sum, self.squares, self.count)

    def overall(self) -> tuple[float, float]:
        """Mean and std over every entry of every column."""
        mean, std = self._mean_std(self.sum.sum(), self.squares.sum(), self.count * self.sum.shape[0])
        return float(mean), float(std)


class _AgentAccumulator:
    """Sums for one agent's MPJPE per future frame, link deviations and link traces."""

    def __init__(self, future: int, window: int, num_links: int, trace_links: Sequence[int]):
        self.errors = _Moments(future)
        self.vs_observed = _Moments(num_links)
        self.vs_calibrated = _Moments(num_links)
        self.trace_links = list(trace_links)
        self.trace = _Moments(window * len(self.trace_links))

    def add(self, predicted: AgentState, truth: AgentState, observed: int, parents: Sequence[int],
            in_trace: torch.Tensor, scored: torch.Tensor) -> None:
        """predicted: the future (B, F, J, 3); truth: the whole window (B, T, J, 3); in_trace: (B,) bool;
        scored: the positions (B, T, J, 3) the MPJPE is against (the truth's, or the recorded ones)."""
        future = predicted.positions.shape[-3]
        target = scored[:, observed:observed + future].to(predicted.positions.device)
        self.errors.add(pose_errors_mm(predicted.positions, target))
        predicted_lengths = link_lengths(predicted.positions, parents)            # (B, F, L)
        last_observed = link_lengths(truth.positions[:, observed - 1], parents)  # (B, L)
        last_observed = last_observed.to(predicted_lengths.device)
        calibrated = calibrated_link_lengths(truth.offsets).to(predicted_lengths.device)
        self.vs_observed.add((predicted_lengths - last_observed[:, None]).abs() * MM_PER_M)
        self.vs_calibrated.add((predicted_lengths - calibrated[:, None]).abs() * MM_PER_M)
        if bool(in_trace.any()) and self.trace_links:
            observed_lengths = link_lengths(truth.positions[:, :observed], parents).to(predicted_lengths.device)
            window_lengths = torch.cat([observed_lengths, predicted_lengths], dim=1)  # (B, T, L)
            signed = (window_lengths - last_observed[:, None]) * MM_PER_M
            self.trace.add(signed[in_trace.to(signed.device)][..., self.trace_links])

    def summary(self, fps: float, names: Sequence[str]) -> dict:
        per_frame, _ = self.errors.columns()
        link_mean, link_std = self.vs_observed.columns()
        calibrated_mean, calibrated_std = self.vs_calibrated.columns()
        mean_abs, std = self.vs_observed.overall()
        mean_abs_calibrated, std_calibrated = self.vs_calibrated.overall()
        per_link = {name: {"mean_abs": float(link_mean[i]), "std": float(link_std[i]),
                           "mean_abs_vs_calibrated": float(calibrated_mean[i]),
                           "std_vs_calibrated": float(calibrated_std[i])} for i, name in enumerate(names)}
        trace = {}
        if self.trace.count:
            trace_mean, trace_std = (m.reshape(-1, len(self.trace_links)) for m in self.trace.columns())
            trace = {names[link]: {"mean": trace_mean[:, k].tolist(), "std": trace_std[:, k].tolist()}
                     for k, link in enumerate(self.trace_links)}
        return {
            "mpjpe": mpjpe_at_horizons(per_frame.tolist(), fps),
            "per_frame": per_frame.tolist(),
            "link_length": {"mean_abs": mean_abs, "std": std, "mean_abs_vs_calibrated": mean_abs_calibrated,
                            "std_vs_calibrated": std_calibrated},
            "per_link": per_link,
            "trace": trace,
        }


def trace_links(names: Sequence[str], parents: Sequence[int]) -> list[int]:
    """Indices (into the links' ``names``) of the links whose length is traced: TRACE_LINKS where present,
    else the first two links that end in a joint without children."""
    chosen = [names.index(link) for link in TRACE_LINKS if link in names]
    if chosen:
        return chosen
    leaves = [joint for joint in range(1, len(parents)) if joint not in parents]
    return [joint - 1 for joint in leaves[:2]]


def predict_future(run, states: Sequence[AgentState], samples: int, aggregate: str, steps: int | None,
                   delayed: bool, sampler: str | None = None) -> tuple[tuple[AgentState, ...], tuple[AgentState, ...]]:
    """One prediction per window and agent, (B, F, ...), and the N samples it came from, (B, N, F, ...),
    from whole windows (B, T, ...), one state per agent.

    aggregate "mean"/"median" combines the N samples inside the run; "best" picks, per window and agent,
    the sample closest to the ground truth (an oracle).
    """
    if aggregate != "best":
        single, drawn = run.predict_with_samples(*states, samples=samples, steps=steps, sampler=sampler,
                                                 aggregates=(aggregate, "none"), delayed=delayed)
        return single, drawn
    drawn = run.predict(*states, samples=samples, steps=steps, sampler=sampler, aggregate="none", delayed=delayed)
    observed = states[0].positions.shape[1] - drawn[0].positions.shape[2]
    best = tuple(best_of_n(s, truth.frames(slice(observed, None)).to(s.positions.device))
                 for s, truth in zip(drawn, states))
    return best, drawn


def evaluate(run, windows, samples: int = 1, aggregate: str = "mean", steps: int | None = None,
             delayed: bool = False, batch_size: int = 256, progress: bool = True, split: str | None = None,
             indices: torch.Tensor | None = None, seed: int = 0, trace_windows: int = 500,
             ablate: str | None = None, sampler: str | None = None) -> dict:
    """Metrics of ``run`` on ``windows`` (a :class:`kinpred.data.WindowSet`), as the JSON row above.

    run: a :class:`kinpred.training.Run` (``load_run`` or ``baseline_run``); samples: N predictions per
    window, combined by ``aggregate`` (mean|median: a single prediction; best: the oracle best of N);
    steps, sampler: the sampler's steps and kind (ddim | ddpm; None = the run's default); delayed: the
    partner observed longer (delayed coupling); split: the split's name, recorded in the row; indices: (M,)
    the windows to evaluate (default all); seed: fixes the sampling noise and the trace's random windows
    without touching the caller's random state; ablate "network": the learned network's contribution zeroed
    (any linear or skip path is left; a model without one predicts the held last observed pose), "partner": every
    partner a stranger (:meth:`kinpred.data.WindowSet.with_stranger_partners`), what the partner tells taken away
    at test time; a run trained with ``data.partners = "strangers"`` is evaluated with strangers as it was trained.
    The N samples also give best_of_n_mm (an oracle), apd_mm and energy_score_mm (kinpred.evaluation.probabilistic).
    """
    from kinpred.training.run import partnered_windows

    if ablate not in (None, *ABLATIONS):
        raise KinpredError(f"unknown ablation {ablate!r}; expected one of {', '.join(ABLATIONS)}")
    if aggregate not in AGGREGATES:
        raise KinpredError(f"unknown aggregate {aggregate!r}; expected one of {', '.join(AGGREGATES)}")
    if samples < 1 or batch_size < 1:
        raise KinpredError(f"samples and batch_size must be at least 1, got {samples} and {batch_size}")
    windows = partnered_windows(windows, run.config)
    if ablate == "partner":
        windows = windows.with_stranger_partners()
    indices = torch.arange(len(windows)) if indices is None else torch.as_tensor(indices, dtype=torch.long)
    if len(indices) == 0:
        raise KinpredError(f"no windows to evaluate in split {split!r}")
    protocol = windows.protocol
    parents = tuple(windows.skeleton_parents)
    agents = tuple(windows.roles)
    names = link_names(tuple(windows.joint_names), parents)
    traced = trace_links(names, parents)
    generator = torch.Generator().manual_seed(seed)
    in_trace = torch.zeros(len(indices), dtype=torch.bool)
    in_trace[torch.randperm(len(indices), generator=generator)[:trace_windows]] = True
    accumulators = [_AgentAccumulator(protocol.future, protocol.window, len(names), traced)
                    for _ in agents]
    probabilistic = [ProbabilisticAccumulator(protocol.future) for _ in agents]
    plausibility: list[PlausibilityAccumulator | None] = [None] * len(agents)
    interaction = (InteractionAccumulator(protocol.future, parents, agents, windows.joint_names)
                   if len(agents) == 2 else None)
    fit_residuals = [_Moments(protocol.future) for _ in agents]
    has_recorded = windows.recorded(indices[:1]) is not None
    with network_ablated(run.model, ablate == "network"), torch.random.fork_rng(), torch.no_grad(), \
            tqdm(total=len(indices), unit="window", desc=f"evaluate {run.name}", disable=not progress) as bar:
        torch.manual_seed(seed)
        for start in range(0, len(indices), batch_size):
            batch = indices[start:start + batch_size]
            states = windows.get(batch)
            recorded = windows.recorded(batch)
            scored = states if recorded is None else tuple(
                AgentState(positions, state.root_translation, state.local_rotations, state.offsets)
                for positions, state in zip(recorded, states))
            predicted, drawn = predict_future(run, states, samples, aggregate, steps, delayed, sampler)
            for agent, (accumulator, truth, prediction) in enumerate(zip(accumulators, states, predicted)):
                accumulator.add(prediction, truth, protocol.observed, parents,
                                in_trace[start:start + batch_size], scored[agent].positions)
                plausibility[agent] = plausibility[agent] or PlausibilityAccumulator(
                    windows.skeleton(truth.offsets[0]), protocol.fps)
                plausibility[agent].add(prediction, truth, protocol.observed)
                if recorded is not None:
                    fit_residuals[agent].add(pose_errors_mm(truth.positions[:, protocol.observed:],
                                                            recorded[agent][:, protocol.observed:]))
            for accumulator, truth, agent_samples in zip(probabilistic, scored, drawn):
                accumulator.add(agent_samples.positions, truth.positions[:, protocol.observed:])
            if interaction is not None:
                interaction.add(predicted, scored, protocol.observed)
            bar.update(len(states[0].positions))
    summaries = [accumulator.summary(protocol.fps, names) for accumulator in accumulators]
    probabilistic_summaries = [p.summary(protocol.fps) for p in probabilistic]
    by_agent = lambda key: {agent: s[key] for agent, s in zip(agents, summaries)}  # noqa: E731
    return {
        "model": run.name,
        "representation": run.representation,
        "rotations": run.rotations,
        "joint_positions": run.joint_positions,
        "split": split,
        "samples": samples,
        "aggregate": aggregate,
        "sampler": (sampler or run.default_sampler) if run.model.is_stochastic else None,
        "steps": (steps or run.default_steps) if run.model.is_stochastic else None,
        "delayed": delayed,
        "oracle": aggregate == "best",
        "windows": len(indices),
        "fps": protocol.fps,
        "ablate": ablate,
        "mpjpe_mm": by_agent("mpjpe"),
        **{name: {agent: summary[name] for agent, summary in zip(agents, probabilistic_summaries)}
           for name in PROBABILISTIC_METRICS},
        "link_length_mm": by_agent("link_length"),
        "mpjpe_per_frame_mm": by_agent("per_frame"),
        "link_length_per_link_mm": by_agent("per_link"),
        "link_length_trace_mm": {"windows": int(in_trace.sum()), "observed": protocol.observed,
                                 **by_agent("trace")},
        "plausibility": {agent: p.summary() for agent, p in zip(agents, plausibility)},
        **({} if interaction is None else interaction.summary(protocol.fps)),
        **({"fit_residual_mm": {agent: mpjpe_at_horizons(residual.columns()[0].tolist(), protocol.fps)
                                for agent, residual in zip(agents, fit_residuals)}} if has_recorded else {}),
    }
