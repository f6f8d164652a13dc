"""The interaction experiment: one plan run on synthetic datasets generated at several couplings.

A plan (:mod:`kinpred.evaluation.experiment`) with a ``[sweep]`` table::

    [sweep]
    preset = "demo"              # kinpred synth preset generated at each coupling
    couplings = [0.0, 1.0, 2.0]  # kinpred synth --coupling values
    data_seed = 0                # the generator's seed

For each coupling C the dataset is generated into ``<out>/data/c<C>`` (reused when its settings match),
the plan's entries are trained and evaluated into ``<out>/c<C>/results.json``, and the generator's linear
probe (:mod:`kinpred.data.synth.probe`) measures how much the partner's past tells. Every entry with a
``compare`` gives a ratio per agent and compared entry, entry / compared entry, of average MPJPE (IDD / TCD:
what predicting both people together gains; delayed IDD / IDD: what seeing the partner longer gains).
``report.md`` puts the ratios beside the probe gains in a table and a plot against C, one panel per pair of
compared models (:func:`ratio_panels`).
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from kinpred.errors import KinpredError
from kinpred.evaluation.experiment import Plan, run_plan
from kinpred.evaluation.plots import row_roles
from kinpred.evaluation.report import DataSource, markdown_table
from kinpred.evaluation.seeds import mean_and_spread, mpjpe_ratios

SWEEP_TYPES = {"preset": str, "couplings": list, "data_seed": int}
SWEEP_NAME = "sweep.json"


def checked_sweep(table: dict, path: Path) -> dict:
    """The ``[sweep]`` table with its defaults, or KinpredError naming the bad key."""
    from kinpred.data.synth import PRESETS

    for key, value in table.items():
        if key not in SWEEP_TYPES:
            raise KinpredError(f"unknown key sweep.{key}", path=path)
        if not isinstance(value, SWEEP_TYPES[key]) or isinstance(value, bool):
            raise KinpredError(f"sweep.{key} has the wrong type: {value!r}", path=path)
    couplings = table.get("couplings", [])
    if not couplings or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and c >= 0
                                for c in couplings):
        raise KinpredError("sweep.couplings must be a non-empty list of numbers >= 0", path=path)
    if table.get("preset", "demo") not in PRESETS:
        raise KinpredError(f"sweep.preset must be one of {', '.join(PRESETS)}", path=path)
    return {"preset": table.get("preset", "demo"), "couplings": [float(c) for c in couplings],
            "data_seed": table.get("data_seed", 0)}


def ratio_name(entry: str, compared: str) -> str:
    """The name of the ratio of an entry over an entry it is compared with."""
    return f"{entry} / {compared}"


def seed_ratios(rows: Sequence[dict]) -> dict[str, dict[str, list[float]]]:
    """{"<entry> / <compared entry>": {agent: [ratio per training seed]}} of average MPJPE per agent (the rows'
    roles), for each row and each entry it is compared with (:func:`kinpred.evaluation.seeds.mpjpe_ratios`)."""
    by_name = {row["name"]: row for row in rows}
    return {ratio_name(row["name"], name): {agent: mpjpe_ratios(row, by_name[name], agent) for agent in row_roles(row)}
            for row in rows for name in row["compare"]}


def ratios(rows: Sequence[dict]) -> dict[str, dict[str, float]]:
    """:func:`seed_ratios` averaged over the training seeds (one run: its ratio)."""
    return mean_ratios(seed_ratios(rows))


def mean_ratios(by_seed: dict[str, dict[str, list[float]]]) -> dict[str, dict[str, float]]:
    """Each ratio of :func:`seed_ratios`' output averaged over its seeds."""
    return {name: {agent: statistics.fmean(values) for agent, values in by_agent.items()}
            for name, by_agent in by_seed.items()}


def ratio_panels(plan: Plan) -> list[list[str]]:
    """The plan's ratio names grouped by the two models each compares (the entries' configs or baselines), in
    plan order: one plot panel per question (IDD against TCD, delayed IDD against IDD), its lines the budgets
    and evaluations it is asked at."""
    by_name = {entry.name: entry for entry in plan.entries}
    model = lambda entry: str(entry.config) if entry.config is not None else entry.baseline  # noqa: E731
    panels: dict[tuple, list[str]] = {}
    for entry in plan.entries:
        for name in entry.compare:
            panels.setdefault((model(entry), model(by_name[name])), []).append(ratio_name(entry.name, name))
    return list(panels.values())


def run_sweep(plan: Plan, out_dir: str | Path, device: str = "auto", progress: bool = True, jobs: int = 1) -> dict:
    """Generate, train (``jobs`` at a time: :func:`kinpred.evaluation.experiment.train_ahead`), evaluate and probe at
    every coupling of ``plan.sweep``; write SWEEP_NAME and ``report.md`` under ``out_dir``; return what SWEEP_NAME
    holds: {"plan", "preset", "panels" (:func:`ratio_panels`), "points": [{coupling, ratios, probe, probe_mm}]}; with
    training seeds, ``ratios`` are the means over the seeds and each point also holds ``training_seeds`` and
    ``seed_ratios`` (:func:`seed_ratios`)."""
    from kinpred.data.synth.dataset import claim_dataset
    from kinpred.data.synth.probe import gains, partner_information

    if not plan.sweep:
        raise KinpredError("the plan has no [sweep] table", path=plan.path)
    out_dir = Path(out_dir)
    points = []
    for coupling in plan.sweep["couplings"]:
        # <out>/data/c<C> holds the data, <out>/c<C> the plan's runs on it (claimed with them)
        point_dir = out_dir / f"c{coupling:g}"
        data_dir = claim_dataset(out_dir / "data" / point_dir.name, plan.sweep["preset"], plan.sweep["data_seed"],
                                 coupling, progress, runs=point_dir / "runs")
        results = run_plan(replace(plan, sweep={}), data_dir, point_dir, device, progress, jobs)
        errors = partner_information(data_dir)
        by_seed = seed_ratios(results.rows)
        point = {"coupling": coupling, "ratios": mean_ratios(by_seed), "probe": gains(errors), "probe_mm": errors}
        if plan.training_seeds:
            point.update(training_seeds=list(plan.training_seeds), seed_ratios=by_seed)
        points.append(point)
    summary = {"plan": plan.name, "preset": plan.sweep["preset"], "panels": ratio_panels(plan), "points": points}
    (out_dir / SWEEP_NAME).write_text(json.dumps(summary, indent=1) + "\n")
    image = plot_sweep(points, summary["panels"], out_dir / "interaction_vs_coupling.png")
    (out_dir / "report.md").write_text(render_sweep(summary, image.name, plan.description))
    return summary


def sweep_table(points: Sequence[dict]) -> str:
    """Markdown: per coupling, each ratio (with training seeds: their mean ± standard deviation) and the probe's
    partner and delayed gains, per agent."""
    names = list(points[0]["ratios"])
    agents = _agents(points)
    header = (["coupling"] + [f"{name} {agent}" for name in names for agent in agents]
              + [f"probe {kind} gain {agent}" for kind in ("partner", "delayed") for agent in agents])
    lines = [[f"{point['coupling']:g}"] + [_ratio_cell(point, name, agent) for name in names for agent in agents]
             + [f"{point['probe'][agent][kind]:+.1%}" for kind in ("partner", "delayed") for agent in agents]
             for point in points]
    return markdown_table(header, lines)


def _ratio_cell(point: dict, name: str, agent: str) -> str:
    spread = _spread(point, name, agent)
    return f"{point['ratios'][name][agent]:.3f}" + ("" if spread is None else f" ± {spread:.3f}")


def _spread(point: dict, name: str, agent: str) -> float | None:
    """The standard deviation over the training seeds of a ratio at ``point``; None without two seeds or more."""
    return mean_and_spread(point["seed_ratios"][name][agent])[1] if "seed_ratios" in point else None


def _spreads(points: Sequence[dict], name: str, agent: str) -> list[float] | None:
    """:func:`_spread` at each point (the plot's error bars); None without seeds."""
    spreads = [_spread(point, name, agent) for point in points]
    return None if None in spreads else spreads


def _agents(points: Sequence[dict]) -> list[str]:
    """The agents of the sweep, in role order: the probe's (the generated dataset's roles)."""
    return list(points[0]["probe"])


def plot_sweep(points: Sequence[dict], panels: Sequence[Sequence[str]], path: str | Path) -> Path:
    """PNG against the coupling: one panel per group of MPJPE ratios (``panels``: ratio names, as
    :func:`ratio_panels`), a line per ratio and agent (with training seeds: their mean, bars ± their standard
    deviation), and the probe's gains per agent in the last panel."""
    from matplotlib.figure import Figure

    from kinpred.evaluation.plots import agent_color, save_figure

    couplings = [point["coupling"] for point in points]
    agents = _agents(points)
    figure = Figure(figsize=(4.4 * (len(panels) + 1), 4.4), layout="constrained")
    axes = figure.subplots(1, len(panels) + 1, squeeze=False)[0]
    for ax, names in zip(axes, panels):
        for k, name in enumerate(names):
            for n, agent in enumerate(agents):
                ax.errorbar(couplings, [p["ratios"][name][agent] for p in points], yerr=_spreads(points, name, agent),
                            marker="o", capsize=3, color=agent_color(n), linestyle=("-", "--", ":", "-.")[k % 4],
                            label=f"{name}, {agent}")
        ax.axhline(1.0, color="0.6", linewidth=0.8)
        ax.set(xlabel="coupling C", ylabel="average MPJPE ratio", title=names[0])
    for ax in axes[1:len(panels)]:
        ax.sharey(axes[0])
    probe = axes[-1]
    for kind, style in (("partner", "-"), ("delayed", "--")):
        for n, agent in enumerate(agents):
            probe.plot(couplings, [100 * p["probe"][agent][kind] for p in points], marker="o",
                       color=agent_color(n), linestyle=style, label=f"{kind} gain, {agent}")
    probe.axhline(0.0, color="0.6", linewidth=0.8)
    probe.set(xlabel="coupling C", ylabel="error reduction (%)", title="linear probe")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    figure.suptitle(f"Interaction against the generator's coupling ({DataSource().note})")
    return save_figure(figure, path)


def render_sweep(summary: dict, image: str, description: str = "") -> str:
    """The sweep's report.md."""
    return "\n\n".join(part for part in [
        f"# kinpred interaction experiment: {summary['plan']}", description,
        f"**Data.** The `{summary['preset']}` preset of `kinpred synth` generated at each coupling C "
        "(synthetic stand-in data, not HHI-Assist). Ratios: average MPJPE (pelvis-aligned, test split) of an "
        "entry over the entry it is compared with (below 1: better)" + _seeds_note(summary["points"][0])
        + ". Probe gains: the generator's linear probe (kinpred.data.synth.probe), the error reduction from "
        "adding the partner's past, and from seeing the partner 0.5 s longer.",
        sweep_table(summary["points"]), f"![interaction against coupling]({image})"] if part) + "\n"


def _seeds_note(point: dict) -> str:
    if "training_seeds" not in point:
        return ""
    return (f"; every run trained with the seeds {', '.join(str(k) for k in point['training_seeds'])}, each ratio "
            "the mean of the seeds' (each seed's run over the compared run of the same seed) ± their standard "
            "deviation")
