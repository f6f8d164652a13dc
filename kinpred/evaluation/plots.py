"""Report pictures: MPJPE against horizon, link-length traces (the paper's Fig. 4), a window as a GIF.

Figures are drawn on matplotlib's Agg canvas directly (``matplotlib.figure.Figure``), so nothing here
touches pyplot's global state or the process's backend.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from kinpred.evaluation.metrics import HORIZONS_MS

_AGENT_COLORS = ("tab:blue", "tab:orange")


def agent_color(index: int) -> str:
    """The color of the ``index``-th agent (the dataset's role order) in every plot."""
    return _AGENT_COLORS[index % len(_AGENT_COLORS)]


def row_label(row: dict) -> str:
    """A row's legend label: the plan entry's name (the model's name for a bare evaluate row)."""
    return row.get("name") or row["model"]


def save_figure(figure: Figure, path: str | Path, dpi: int = 100) -> Path:
    FigureCanvasAgg(figure)
    figure.savefig(path, dpi=dpi)
    return Path(path)


def row_roles(row: dict) -> list[str]:
    """The agents of an evaluation row, in the dataset's role order (one or two, any names)."""
    return list(row["mpjpe_mm"])


def plot_mpjpe_vs_horizon(rows: Sequence[dict], path: str | Path, note: str) -> Path:
    """PNG: MPJPE (mm) per future frame for each row, one panel per agent, the paper's horizons marked (a row
    trained with several seeds: their mean, the seeds' range shaded); ``note`` says what data the figures were
    measured on."""
    agents = row_roles(rows[0])
    figure = Figure(figsize=(5.5 * len(agents), 4.2), layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, len(agents), sharey=True))
    for ax, agent in zip(axes, agents):
        for row in rows:
            per_frame = row["mpjpe_per_frame_mm"][agent]
            times = 1000.0 * np.arange(1, len(per_frame) + 1) / row["fps"]
            line, = ax.plot(times, per_frame, marker=".", label=row_label(row),
                            linestyle=":" if row.get("baseline") else "-")
            if "seeds" in row:   # trained with several seeds: the mean, and the range of the seeds shaded
                seeds = np.array([seeded["mpjpe_per_frame_mm"][agent] for seeded in row["seeds"]])
                ax.fill_between(times, seeds.min(axis=0), seeds.max(axis=0), color=line.get_color(), alpha=0.2,
                                linewidth=0)
        for ms in HORIZONS_MS:
            ax.axvline(ms, color="0.85", linewidth=0.8, zorder=0)
        ax.set_title(f"{agent}")
        ax.set_xlabel("prediction horizon (ms)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("MPJPE, pelvis-aligned (mm)")
    axes[-1].legend(fontsize=8)
    figure.suptitle(f"MPJPE against horizon ({note})")
    return save_figure(figure, path)


def plot_link_length_traces(rows: Sequence[dict], path: str | Path, note: str) -> Path:
    """PNG: link length minus its length at the last observed frame over the window, mean and ±1 std
    band over the traced windows, per traced link (rows of panels) and agent (columns); frames at or
    before 0 ms are observed (ground truth), later ones predicted."""
    agents = row_roles(rows[0]) if rows else []
    traced = [row for row in rows if agents and row["link_length_trace_mm"].get(agents[0])]
    links = list(traced[0]["link_length_trace_mm"][agents[0]]) if traced else []
    columns = max(len(agents), 1)
    figure = Figure(figsize=(5.5 * columns, 3.4 * max(len(links), 1)), layout="constrained")
    axes = np.atleast_2d(figure.subplots(max(len(links), 1), columns, sharex=True, squeeze=False))
    for i, link in enumerate(links):
        for k, agent in enumerate(agents):
            ax = axes[i, k]
            for row in traced:
                trace = row["link_length_trace_mm"]
                mean, std = np.asarray(trace[agent][link]["mean"]), np.asarray(trace[agent][link]["std"])
                times = 1000.0 * (np.arange(len(mean)) - (trace["observed"] - 1)) / row["fps"]
                line, = ax.plot(times, mean, label=row_label(row))
                ax.fill_between(times, mean - std, mean + std, color=line.get_color(), alpha=0.15)
            ax.axvline(0.0, color="0.5", linewidth=0.8)
            ax.set_title(f"{agent}: {link} link", fontsize=10)
            ax.set_ylabel("length - last observed (mm)")
            ax.grid(alpha=0.3)
        for ax in axes[i]:
            ax.set_xlabel("time from the last observed frame (ms)")
    if links:
        axes[0, -1].legend(fontsize=8)
        windows = traced[0]["link_length_trace_mm"]["windows"]
        figure.suptitle(f"Link-length variation on {windows} random windows, mean ± std ({note})")
    return save_figure(figure, path)


def _bones(parents: Sequence[int]) -> list[tuple[int, int]]:
    return [(parent, joint) for joint, parent in enumerate(parents) if parent >= 0]


def animate_window(truth: dict[str, np.ndarray], prediction: dict[str, np.ndarray], observed: int,
                   parents: Sequence[int], fps: float, path: str | Path, title: str = "",
                   size_px: int = 480) -> Path:
    """GIF of one window: every agent observed (solid), then ground truth (grey, dashed) and prediction
    (solid) over the future frames.

    truth: agent (its role) -> (T, J, 3) positions over the whole window, meters, Y up;
    prediction: agent -> (F, J, 3) predicted future, T = observed + F.
    """
    from PIL import Image

    bones = _bones(parents)
    every = np.concatenate([np.asarray(p).reshape(-1, 3) for p in (*truth.values(), *prediction.values())])
    low, high = every.min(axis=0), every.max(axis=0)
    center, half = (low + high) / 2, (high - low).max() / 2 + 0.05
    figure = Figure(figsize=(size_px / 100, size_px / 100), dpi=100)
    canvas = FigureCanvasAgg(figure)
    ax = figure.add_subplot(projection="3d")
    # World Y is up: draw (x, z, y) so that matplotlib's vertical axis is the world's Y.
    for axis, c in zip(("x", "y", "z"), center[[0, 2, 1]]):
        getattr(ax, f"set_{axis}lim")(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_zlabel("y (m)")
    ax.view_init(elev=15, azim=-60)
    lines = {(agent, kind): [ax.plot([], [], [], color=color, linestyle=style, linewidth=width)[0] for _ in bones]
             for n, agent in enumerate(truth)
             for kind, color, style, width in (("truth", "0.55", "--", 1.2),
                                               ("shown", agent_color(n), "-", 2.0))}
    for agent in truth:
        lines[(agent, "shown")][0].set_label(agent)
    ax.legend(loc="upper left", fontsize=8)
    heading = ax.set_title(" \n ")
    # Blitting: the axes are drawn once; each frame restores them and draws only the bones and the title.
    canvas.draw()
    background = canvas.copy_from_bbox(figure.bbox)
    frames = []
    total = len(next(iter(truth.values())))
    for t in range(total):
        canvas.restore_region(background)
        predicted = t >= observed
        for agent, positions in truth.items():
            shown = prediction[agent][t - observed] if predicted else positions[t]
            for kind, pose in (("truth", positions[t] if predicted else None), ("shown", shown)):
                for line, (a, b) in zip(lines[(agent, kind)], bones):
                    if pose is not None:
                        line.set_data_3d(pose[[a, b], 0], pose[[a, b], 2], pose[[a, b], 1])
                        ax.draw_artist(line)
        seconds = (t - (observed - 1)) / fps
        phase = "predicted (solid) vs ground truth (dashed)" if predicted else "observed"
        heading.set_text(f"{title}\n{phase}, t = {seconds:+.2f} s")
        ax.draw_artist(heading)
        frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3]).quantize(
            colors=64, method=Image.Quantize.FASTOCTREE))
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return Path(path)
