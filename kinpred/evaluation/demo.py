"""The embedded demo (``kinpred demo``, what ``make demo`` runs): data, training, evaluation, export, report.

1. generate the demo dataset (``kinpred.data.synth``, preset "demo") into ``<out>/data``;
2. train CPU-scale IDD on positions, IDD on 6D rotations with the FK loss and siMLPe, and evaluate them
   with Zero-Vel and Const-Vel (the plan ``configs/experiments/demo.toml``);
3. draw the report's plots and a GIF of one test window;
4. export that prediction (the plan's ``animate`` entry, the 6D model: an angle model exports its
   rotations directly, no IK fit) as URDF + motion for both agents, replayed through pinocchio beside it;
5. write ``<out>/report.md`` with the measured findings.

Each stage reuses what an earlier demo left in ``<out>`` (the data, finished runs), so a second call is fast.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinpred.choices import DEFAULT_COUPLING
from kinpred.data.synth import PRESETS
from kinpred.data.synth.dataset import claim_dataset
from kinpred.errors import KinpredError
from kinpred.evaluation.experiment import ExampleWindow, load_plan, predict_example_window, run_plan, write_figures
from kinpred.evaluation.report import Finding, findings, markdown_table, write_report
from kinpred.representations import representation_label
from kinpred.skeleton import AgentState
from kinpred.training.config import range_violation

FIT_VERDICTS = {None: "– (not fitted)", True: "yes", False: "**NO**"}
DEMO_PLAN = Path(__file__).resolve().parents[2] / "configs" / "experiments" / "demo.toml"


@dataclass(frozen=True)
class DemoSettings:
    """preset: the generator preset; epochs: every learned entry's (None: the plan's budgets);
    max_train_windows, max_val_windows: override the plan's (None: the plan's or the CPU configs');
    max_eval_windows: override the plan's evaluation subset; steps: the sampler steps of every entry (None: the
    runs' own)."""

    preset: str = "demo"
    seed: int = 0
    epochs: int | None = None
    max_train_windows: int | None = None
    max_val_windows: int | None = None
    max_eval_windows: int | None = None
    steps: int | None = None
    device: str = "cpu"
    plan: Path = DEMO_PLAN


@dataclass(frozen=True)
class DemoOutcome:
    report: Path
    findings: list[Finding]
    elapsed_s: float


def _stage(number: int, text: str, progress: bool) -> None:
    if progress:
        print(f"[demo {number}/5] {text}", flush=True)


def demo_dataset(out_dir: Path, preset: str, seed: int, progress: bool) -> Path:
    """``<out>/data``: the preset generated at the default coupling unless an earlier demo left it there
    (:func:`kinpred.data.synth.dataset.claim_dataset`: data generated otherwise, and the runs in ``<out>/runs``
    without their data, are an error)."""
    return claim_dataset(out_dir / "data", preset, seed, DEFAULT_COUPLING, progress, runs=out_dir / "runs")


def _single(state: AgentState) -> AgentState:
    """(1, ...) -> (...) for every tensor of the state."""
    return state.map_tensors(lambda t: t[0])


def export_example(example: ExampleWindow, data_dir: Path, export_dir: Path) -> list:
    """Export the example window's observed and predicted frames per agent with
    :func:`kinpred.export.export_prediction` (URDF + motion CSV + BVH + JSON, validated in pinocchio), through
    :func:`kinpred.export.take.export_take_window`."""
    from kinpred.export.take import export_take_window

    protocol = example.windows.protocol
    observed = tuple(_single(state.frames(slice(0, protocol.observed))) for state in example.truth)
    predicted = tuple(_single(state) for state in example.predicted)
    return export_take_window(example.run, data_dir, example.take, observed, predicted,
                              example.start / protocol.fps, export_dir)


def export_section(example: ExampleWindow, data_dir: Path, out_dir: Path) -> str:
    """Export the example (:func:`export_example`) into ``<out>/export``, replay each agent's motion CSV
    through pinocchio beside the prediction (a PNG each), and return the report's markdown section."""
    from kinpred.export import plot_replay, replay_motion_csv

    export_dir = out_dir / "export"
    exports = export_example(example, data_dir, export_dir)
    observed = example.windows.protocol.observed
    link = lambda path: str(Path(path).relative_to(out_dir))  # noqa: E731
    lines, pictures = [], []
    for export, predicted in zip(exports, example.predicted):
        sidecar = export.sidecar
        replayed = replay_motion_csv(export.urdf, export.motion_csv)[observed:]
        prediction = predicted.positions[0].numpy()
        gap_mm = float(np.abs(replayed - prediction).max()) * 1000.0
        picture = plot_replay(replayed, prediction, export_dir / f"replay_{sidecar['role']}.png",
                              parents=example.windows.skeleton_parents,
                              title=f"{sidecar['role'].upper()} {sidecar['subject']}: exported motion replayed in "
                                    f"pinocchio vs the prediction (synthetic data)")
        pictures.append(f"![{sidecar['role']} replay]({link(picture)})")
        files = " · ".join(f"[{kind}]({link(path)})" for kind, path in (
            ("URDF", export.urdf), ("motion CSV", export.motion_csv), ("trajectory", export.trajectory),
            ("torques", export.torques), ("BVH", export.bvh), ("JSON", export.json)) if path is not None)
        lines.append([sidecar["role"].upper(), sidecar["subject"], files, "yes" if sidecar["fitted"] else "no",
                      f"{gap_mm:.1e}", "yes" if sidecar["validation"]["replay_consistent"] else "**NO**",
                      FIT_VERDICTS[sidecar["validation"]["fit_within_tolerance"]],
                      str(len(sidecar["beyond_joint_limit"])), str(len(sidecar["velocity_warnings"]))])
    take = example.take
    header = ["agent", "subject", "files", "IK-fitted", "replay vs prediction, max (mm)", "replay consistent",
              "fit within tolerance", "DOFs outside the limits", "joints over the velocity limit"]
    at_s = (example.start + observed) / example.windows.protocol.fps
    representation = representation_label(example.run.representation, example.run.rotations,
                                          example.run.joint_positions)
    return (f"## Export: a prediction as URDF joint trajectories\n\n{example.entry.name} "
            f"({representation}) predicted the second after {at_s:.2f} s of take {take.pair} "
            f"{take.take} ({take.maneuver}); both agents were exported with `kinpred.export.export_prediction` "
            "(observed and predicted frames, column `predicted` = 1 for the latter). Each motion CSV, replayed "
            "through pinocchio on its URDF, is drawn beside the prediction (predicted frames only).\n\n"
            + markdown_table(header, lines) + "\n\n" + "\n\n".join(pictures))


def run_demo(out_dir: str | Path = "runs/demo", settings: DemoSettings = DemoSettings(),
             progress: bool = True) -> DemoOutcome:
    """Run the five stages (module docstring) into ``out_dir``; returns the report and its findings."""
    started = time.perf_counter()
    out_dir = Path(out_dir)
    if not settings.plan.is_file():
        raise KinpredError("the demo plan is missing (kinpred demo runs from a clone of the repository)",
                           path=settings.plan)
    plan = load_plan(settings.plan)
    must = None if settings.epochs is None else range_violation("train", "epochs", settings.epochs)
    if must is not None:
        raise KinpredError(f"epochs must be {must}, got {settings.epochs}")
    overrides = {key: getattr(settings, key) for key in ("max_train_windows", "max_val_windows", "max_eval_windows")
                 if getattr(settings, key) is not None}
    entries = plan.entries
    if settings.steps is not None:
        entries = tuple(dataclasses.replace(entry, steps=settings.steps) for entry in entries)
    if settings.epochs is not None:  # every learned entry, in place of the plan's budgets
        entries = tuple(entry if entry.config is None else dataclasses.replace(entry, epochs=settings.epochs)
                        for entry in entries)
    plan = dataclasses.replace(plan, seed=settings.seed, entries=entries, **overrides)
    if settings.preset not in PRESETS:
        raise KinpredError(f"unknown preset {settings.preset!r}; expected one of {', '.join(PRESETS)}")
    _stage(1, f"dataset: generating preset {settings.preset!r} into {out_dir / 'data'} (reused if present)",
           progress)
    data_dir = demo_dataset(out_dir, settings.preset, settings.seed, progress)
    generated_s = time.perf_counter() - started
    _stage(2, "training (finished runs are reused) and evaluating", progress)
    results = run_plan(plan, data_dir, out_dir, settings.device, progress)
    _stage(3, "plots", progress)
    example = predict_example_window(results, plan)
    if example is None:
        raise KinpredError("the demo plan has no learned test entry to export", path=settings.plan)
    images = write_figures(results, out_dir / "plots", example)
    _stage(4, f"exporting {example.entry.name}'s prediction of one test window as URDF + motion", progress)
    exported = export_section(example, data_dir, out_dir)
    _stage(5, "report", progress)
    elapsed = time.perf_counter() - started
    facts = [f"Data: preset `{settings.preset}` of `kinpred synth` (seed {settings.seed}) in `{data_dir}`, "
             f"generated or reused in {generated_s:.0f} s. Synthetic, not HHI-Assist.",
             "Evaluation windows: " + ", ".join(f"{split}: {len(w)}" for split, w in results.windows.items())
             + (f" (a random {plan.max_eval_windows} evaluated)" if plan.max_eval_windows else ""),
             f"The whole demo took {elapsed:.0f} s on this machine (device {settings.device})."]
    report = write_report(out_dir / "report.md", results.rows, "kinpred demo", description=plan.description,
                          facts=facts, extra_sections=[exported],
                          images={caption: str(path.relative_to(out_dir)) for caption, path in images.items()})
    return DemoOutcome(report, findings(results.rows), elapsed)
