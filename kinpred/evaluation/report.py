"""The experiment report: ``report.md`` with the paper's tables, this run's figures beside them, and plots.

Every figure of this run is labeled as measured on synthetic data, every figure of the paper as the
paper's on the real HHI-Assist data: the two are not comparable in absolute terms.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from kinpred.evaluation import paper
from kinpred.evaluation.metrics import HORIZONS_MS
from kinpred.evaluation.plausibility import CONTACT_HEIGHT_M
from kinpred.evaluation.plots import row_label

ANGLE_REPRESENTATIONS = ("rotmat", "rot6d", "quat")
# Link lengths at or below this are "kept" (float32 FK of a ~2 m pose rounds at about 1e-4 mm).
KEPT_LINK_MM = 0.01
_HORIZON_KEYS = tuple(f"{ms:g}" for ms in HORIZONS_MS) + ("avg",)
_SHORT_KEYS = ("1000", "avg")


@dataclass(frozen=True)
class Finding:
    """A measured statement of the report and whether it holds."""

    statement: str
    holds: bool


def _number(value, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _link(value) -> str:
    """Link-length figures in mm: small values in scientific notation so that 'kept' is visible."""
    if value is None:
        return "–"
    return f"{value:.1e}" if value < KEPT_LINK_MM * 10 else f"{value:.2f}"


def markdown_table(header: Sequence[str], lines: Sequence[Sequence[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(line) + " |" for line in lines]
    return "\n".join(out)


def is_main_row(row: dict) -> bool:
    """A plain test-split single-prediction row (Table III material)."""
    return row["split"] == "test" and not row.get("delayed") and not row.get("oracle")


def is_angle_row(row: dict) -> bool:
    return not row.get("baseline") and row["representation"] in ANGLE_REPRESENTATIONS


def findings(rows: Sequence[dict]) -> list[Finding]:
    """The report's measured claims: angle models keep link lengths (mean |Δ| < 0.01 mm) where position
    models do not, and each learned model beats Zero-Vel and Const-Vel on average MPJPE (per agent)."""
    main = [row for row in rows if is_main_row(row)]
    out = []
    for row in main:
        if row.get("baseline"):
            continue
        worst = max(row["link_length_mm"][agent]["mean_abs"] for agent in ("CG", "CR"))
        figures = ", ".join(f"{agent} {_link(row['link_length_mm'][agent]['mean_abs'])} mm" for agent in ("CG", "CR"))
        if is_angle_row(row):
            out.append(Finding(f"{row['name']} ({row['representation']}) keeps link lengths: mean |Δ| {figures} "
                               f"(< {KEPT_LINK_MM} mm)", worst < KEPT_LINK_MM))
        else:
            out.append(Finding(f"{row['name']} ({row['representation']}) does not keep link lengths: mean |Δ| "
                               f"{figures} (≥ {KEPT_LINK_MM} mm)", worst >= KEPT_LINK_MM))
    baselines = [row for row in main if row.get("baseline")]
    for row in main:
        if row.get("baseline") or not baselines:
            continue
        for agent in ("CG", "CR"):
            best = min(baselines, key=lambda b: b["mpjpe_mm"][agent]["avg"])
            ours, theirs = row["mpjpe_mm"][agent]["avg"], best["mpjpe_mm"][agent]["avg"]
            out.append(Finding(f"{row['name']} beats every baseline on {agent} average MPJPE: {ours:.1f} mm vs "
                               f"{theirs:.1f} mm ({best['name']}, the better baseline)", ours < theirs))
    return out


def _run_cells(row: dict, keys: Sequence[str]) -> list[str]:
    return [_number(row["mpjpe_mm"][agent].get(key)) for agent in ("CG", "CR") for key in keys]


def _paper_cells(figures: dict | None, keys: Sequence[str]) -> list[str] | None:
    if figures is None:
        return None
    return [_number(figures[agent].get(key)) for agent in ("CG", "CR") for key in keys]


def _mpjpe_table(pairs: Sequence[tuple[dict, dict | None]], keys: Sequence[str]) -> str:
    """Rows of this run, each followed by the paper's figures for it where the paper has them."""
    header = ["model", "source"] + [f"CG {k}" for k in keys] + [f"CR {k}" for k in keys]
    lines = []
    for row, figures in pairs:
        lines.append([row_label(row), paper.RUN_LABEL] + _run_cells(row, keys))
        cells = _paper_cells(figures, keys)
        if cells is not None:
            lines.append([row.get("paper") or row_label(row), paper.PAPER_LABEL] + cells)
    return markdown_table(header, lines)


def _table_iii(rows: Sequence[dict]) -> str:
    pairs = [(row, paper.TABLE_III.get(row.get("paper"))) for row in rows if is_main_row(row)]
    return ("## Table III: MPJPE (mm) at 85, 330, 580, 750, 1000 ms and averaged over the future\n\n"
            + _mpjpe_table(pairs, _HORIZON_KEYS))


def _table_iv(rows: Sequence[dict]) -> str:
    header = (["model", "representation", "source"] + [f"{a} {k}" for a in ("CG", "CR") for k in _SHORT_KEYS]
              + [f"{a} {k}" for a in ("CG", "CR") for k in ("mean abs Δ", "std Δ")]
              + [f"{a} vs calibrated" for a in ("CG", "CR")])
    lines = []
    for row in rows:
        if not is_main_row(row) or row.get("baseline"):
            continue
        links = row["link_length_mm"]
        lines.append([row_label(row), row["representation"], paper.RUN_LABEL] + _run_cells(row, _SHORT_KEYS)
                     + [_link(links[a][k]) for a in ("CG", "CR") for k in ("mean_abs", "std")]
                     + [f"{_link(links[a]['mean_abs_vs_calibrated'])} ± {_link(links[a]['std_vs_calibrated'])}"
                        for a in ("CG", "CR")])
        figures = paper.TABLE_IV.get(row.get("paper"))
        if figures is not None:
            link = figures["link_length"]
            lines.append([row["paper"], "", paper.PAPER_LABEL] + _paper_cells(figures, _SHORT_KEYS)
                         + [_number(link[k], 2) for _ in ("CG", "CR") for k in ("mean_abs", "std")] + ["–", "–"])
    return ("## Table IV: positions vs joint angles, with link-length consistency\n\n"
            "Link-length columns in mm: |length at a predicted frame − length at the last observed frame| "
            "(the paper's definition), mean and std over windows, future frames and links; *vs calibrated*: "
            "the same against the subject's calibrated lengths (mean ± std). The paper states one link-length "
            "figure for both agents.\n\n" + markdown_table(header, lines))


def _compared_section(title: str, intro: str, selected: Sequence[dict], rows: Sequence[dict],
                      paper_figures: dict) -> str:
    by_name = {row["name"]: row for row in rows}
    pairs = []
    for row in selected:
        reference = by_name.get(row.get("compare"))
        if reference is not None:
            pairs.append((reference, paper.TABLE_III.get(reference.get("paper"))))
        pairs.append((row, paper_figures.get(row.get("paper"))))
    return f"## {title}\n\n{intro}\n\n" + _mpjpe_table(pairs, _SHORT_KEYS)


def _plausibility_table(rows: Sequence[dict]) -> str:
    """Per main row and agent the plausibility figures (kinpred.evaluation.plausibility), the ground truth of
    the same windows first."""
    keys = (("limit_violation_share", "{:.1%}"), ("limit_max_excess_deg", "{:.0f}"), ("peak_velocity_rad_s", "{:.2f}"),
            ("peak_acceleration_rad_s2", "{:.0f}"), ("foot_skating_mm_s", "{:.0f}"), ("floor_penetration_mm", "{:.1f}"),
            ("floor_penetration_max_mm", "{:.0f}"))
    cell = lambda figures, key, form: "–" if figures.get(key) is None else form.format(figures[key])  # noqa: E731
    main = [row for row in rows if is_main_row(row) and "plausibility" in row]
    lines = []
    for agent in ("CG", "CR"):
        for row in main[:1]:
            for key, label in (("ground_truth", "ground truth"),
                               ("ground_truth_ik_windows", "ground truth, the IK's windows")):
                truth = row["plausibility"][agent].get(key)
                if truth is not None:
                    lines.append([agent, label, str(truth["angle_windows"])] + [cell(truth, k, f) for k, f in keys])
        for row in main:
            model = row["plausibility"][agent]["model"]
            label = row_label(row) + (" (IK)" if model["fitted"] else "")
            lines.append([agent, label, str(model["angle_windows"])] + [cell(model, k, f) for k, f in keys])
    header = ["agent", "motion", "windows (angles)", "DOFs outside limits", "max excess (deg)", "peak ω (rad/s)",
              "peak ω̇ (rad/s²)", "foot skating (mm/s)", "floor penetration (mm)", "max penetration (mm)"]
    return ("## Plausibility (this run, synthetic data)\n\nJoint-limit violations against the URDF's "
            f"{main[0]['plausibility']['CG']['model']['limit_kind']} limits (share of future frame-DOFs, Euler "
            "branch nearer the limits); peak joint angular velocity and acceleration per window, averaged; foot "
            f"skating: mean horizontal toe speed while within {CONTACT_HEIGHT_M * 100:g} cm of the floor; floor "
            "penetration: lowest foot "
            "joint below y = 0. Position models (IK) get their angles from the export's IK with wide limits, on "
            "the first windows only; the ground truth's angle figures cover every window (first row) and those "
            "windows (second row). See the README's "
            "*Plausibility* section.\n\n" + markdown_table(header, lines))


def _probabilistic_table(rows: Sequence[dict]) -> str:
    """Average MPJPE of the single prediction beside the N samples' energy score, APD and best of N."""
    metrics = (("mpjpe_mm", "MPJPE"), ("energy_score_mm", "ES"), ("apd_mm", "APD"),
               ("best_of_n_mm", "best of N (oracle)"))
    header = ["model", "samples", "single prediction"] + [f"{a} {label}" for _, label in metrics
                                                           for a in ("CG", "CR")]
    lines = [[row_label(row), str(row["samples"]), _single(row)]
             + [_number(row[key][a]["avg"]) for key, _ in metrics for a in ("CG", "CR")]
             for row in rows if is_main_row(row) and "energy_score_mm" in row]
    if not lines:
        return ""
    return ("## Samples: energy score, diversity, best of N (this run, synthetic data)\n\n"
            "Averages over the future, mm, pelvis-aligned. MPJPE is the single prediction's; over the N samples "
            "per window: ES, the energy score (a proper scoring rule, lower is better: mean distance of the "
            "samples to the truth minus half their mean pairwise distance), APD (average pairwise distance: "
            "diversity) and best of N (the sample closest to the truth with hindsight: an oracle). A "
            "deterministic model counts as N identical samples (ES = its error, APD = 0).\n\n"
            + markdown_table(header, lines))


def _single(row: dict) -> str:
    """How the row's single prediction was formed."""
    if row.get("oracle"):
        return "best of N (oracle)"
    steps = "" if row["steps"] is None else f", {row['steps']} sampler steps"
    return f"{row['aggregate']} of {row['samples']}{steps}" if row["samples"] > 1 else f"one sample{steps}"


def _interaction_table(rows: Sequence[dict]) -> str:
    """Global-frame interaction metrics (kinpred.evaluation.interaction) of every test row that has them."""
    shown = [row for row in rows if row["split"] == "test" and "root_mm" in row]
    if not shown:
        return ""
    lines = [[row_label(row)] + [_number(row["root_mm"][a][k]) for a in ("CG", "CR") for k in _SHORT_KEYS]
             + [_number(row["relative_pelvis_mm"][k]) for k in _SHORT_KEYS]
             + [_number(row["contact_mm"]["avg"]), str(row["contact_mm"]["windows"])]
             for row in shown]
    header = (["model"] + [f"{a} root {k}" for a in ("CG", "CR") for k in _SHORT_KEYS]
              + [f"CR−CG pelvis {k}" for k in _SHORT_KEYS] + ["contact", "windows with contact"])
    return ("## Interaction (global frame, this run, synthetic data)\n\nErrors in mm, not pelvis-aligned: "
            "*root*, each agent's pelvis position; *CR−CG pelvis*, the receiver's pelvis relative to the "
            "caregiver's; *contact*, over future frames where a caregiver hand is within "
            f"{100 * shown[0]['contact_mm']['threshold_m']:g} cm of the receiver's body in the ground truth, "
            "the error of that hand's distance to the body (definitions: kinpred.evaluation.interaction).\n\n"
            + markdown_table(header, lines))


def _training(row: dict) -> list[str]:
    """[updates, training seconds] of a learned row ("–" for baselines and unknown times)."""
    budget = row.get("training")
    if not budget:
        return ["–", "–"]
    return [str(budget["updates"]), "–" if budget["seconds"] is None else f"{budget['seconds']:.0f}"]


def _settings_table(rows: Sequence[dict]) -> str:
    header = ["row", "model (run)", "representation", "split", "windows", "samples", "aggregate", "steps",
              "delayed", "training updates", "training s"]
    lines = [[row["name"], row["model"], row["representation"], row["split"], str(row["windows"]),
              str(row["samples"]), row["aggregate"] + (" (oracle)" if row.get("oracle") else ""),
              "–" if row["steps"] is None else str(row["steps"]), "yes" if row.get("delayed") else "no"]
             + _training(row) for row in rows]
    return ("## Settings of each row\n\nTraining: the run's optimizer updates and the wall-clock seconds of its "
            "training epochs (validation and checkpoints excluded) on this machine.\n\n"
            + markdown_table(header, lines))


def render_report(rows: Sequence[dict], title: str, description: str = "", images: dict[str, str] | None = None,
                  facts: Sequence[str] = (), extra_sections: Sequence[str] = ()) -> str:
    """The report's markdown. images: caption -> path relative to the report; facts: bullet lines about
    the run (data, time taken); extra_sections: markdown appended at the end (e.g. the demo's export)."""
    parts = [f"# {title}", description,
             "**Data.** Every figure labeled *this run, synthetic data* was measured on motion generated by "
             "`kinpred synth` (a stand-in for HHI-Assist, which cannot be downloaded here). Figures labeled "
             "*paper, real HHI-Assist* are the paper's (Saadatnejad et al., RA-L 2025) on the real dataset; "
             "the two are not comparable in absolute terms. MPJPE is pelvis-aligned, averaged over the 20 "
             "non-pelvis joints, in mm."]
    if facts:
        parts.append("\n".join(f"- {fact}" for fact in facts))
    measured = findings(rows)
    if measured:
        parts.append("## Findings (measured)\n\n" + "\n".join(
            f"- {'yes' if f.holds else '**NO**'}: {f.statement}" for f in measured))
    parts.append(_table_iii(rows))
    if any(is_main_row(row) and not row.get("baseline") for row in rows):
        parts.append(_table_iv(rows))
    if any(is_main_row(row) and "plausibility" in row for row in rows):
        parts.append(_plausibility_table(rows))
    parts.append(_probabilistic_table(rows))
    parts.append(_interaction_table(rows))
    delayed = [row for row in rows if row.get("delayed")]
    if delayed:
        parts.append(_compared_section(
            "Delayed coupling", "The partner is observed 0.5 s longer than the agent whose future is "
            "predicted (the paper's delayed-coupling experiment); beside it, the entry it is compared with.",
            delayed, rows, paper.DELAYED))
    generalization = [row for row in rows if row["split"] == "generalization"]
    if generalization:
        parts.append(_compared_section(
            "Generalization: task 3 (lay-to-stand from the floor)", "Models trained on tasks 1–2, tested on "
            "task 3, which they never saw; beside it, the same model on the test split.",
            generalization, rows, paper.GENERALIZATION))
    oracle = [row for row in rows if row.get("oracle")]
    if oracle:
        parts.append("## Best of N (oracle)\n\nThe sample closest to the ground truth, chosen per window and "
                     "agent with hindsight: a figure for comparison with papers that report it, not one a robot "
                     "can reach.\n\n" + _mpjpe_table([(row, None) for row in oracle], _HORIZON_KEYS))
    if images:
        parts.append("## Plots (this run, synthetic data)\n\n" + "\n\n".join(
            f"**{caption}**\n\n![{caption}]({path})" for caption, path in images.items()))
    parts.append(_settings_table(rows))
    parts.extend(extra_sections)
    return "\n\n".join(part for part in parts if part) + "\n"


def write_report(path: str | Path, rows: Sequence[dict], title: str, **kwargs) -> Path:
    """Write :func:`render_report` to ``path``."""
    path = Path(path)
    path.write_text(render_report(rows, title, **kwargs))
    return path


def format_row(row: dict) -> str:
    """A few lines of text summarizing one evaluation row (for the terminal)."""
    lines = [f"{row_label(row)} [{row['representation']}] on {row['split']} ({row['windows']} windows, "
             f"{row['samples']} sample(s), {row['aggregate']}{' = oracle' if row.get('oracle') else ''}"
             f"{', network ablated' if row.get('ablate') else ''})"]
    lines.append("       " + " ".join(f"{k:>7}" for k in _HORIZON_KEYS) + "   link |Δ| mm (vs last obs / calibrated)")
    for agent in row["mpjpe_mm"]:  # the dataset's roles (HHI-Assist: CG, CR)
        links = row["link_length_mm"][agent]
        lines.append(f"  {agent} mm " + " ".join(f"{row['mpjpe_mm'][agent][k]:7.1f}" for k in _HORIZON_KEYS)
                     + f"   {_link(links['mean_abs'])} / {_link(links['mean_abs_vs_calibrated'])}")
        for key, label in (("energy_score_mm", "ES"), ("apd_mm", "APD"), ("best_of_n_mm", "best-of-N (oracle)"),
                           ("fit_residual_mm", "fit residual")):
            if key in row:
                lines.append(f"  {agent} {label} mm " + " ".join(f"{row[key][agent][k]:7.1f}" for k in _HORIZON_KEYS))
    if "fit_residual_mm" in row:
        lines.append("  (MPJPE against the recorded positions; the fit residual, the fitted motion's own, beside)")
    return "\n".join(lines)
