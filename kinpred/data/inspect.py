"""What a dataset folder holds: takes, pairs, tasks and maneuvers (HHI-Assist) or the description's agents,
unit and skeleton (a dataset.toml), durations, windows per split; for position files also each take's fit
residuals, gaps and whether it is above the tolerance."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict
from pathlib import Path

from kinpred.data.dataset import DATASET_SPLITS, DESCRIPTION_NAME, dataset_split, load_description
from kinpred.data.index import MANIFEST_NAME, index_dataset
from kinpred.data.manifest import TASKS, Take
from kinpred.data.protocol import Protocol, official_window_count
from kinpred.data.splits import SPLIT_NAMES, split_takes, unassigned_takes
from kinpred.data.keypoint_dataset import fit_report, fitted_skeleton
from kinpred.data.windows import load_take_arrays, loaded_skeleton, take_length, take_segments
from kinpred.skeleton.skeleton import rest_size_m


def _durations(takes: list[Take]) -> dict[str, float]:
    """Mean, min and max of the takes' durations in seconds (first to last frame)."""
    seconds = [(take.frames - 1) / take.fps for take in takes]
    return {"mean": sum(seconds) / len(seconds), "min": min(seconds), "max": max(seconds)}


def _position_takes(root: Path, takes: list, protocol: Protocol, description) -> dict[str, dict]:
    """Per take of position files (fitted, or from the cache): its fit report (kinpred.data.keypoint_dataset)
    with ``runs``, its kept runs of frames at the protocol rate, and ``offsets``, the first agent's (J, 3)."""
    from tqdm.auto import tqdm

    reports = {}
    for take in tqdm(takes, desc="fitting takes", unit="take"):
        arrays = load_take_arrays(root, take, protocol)
        runs = take_segments(arrays, take_length(arrays, description.roles))
        reports[take.name] = {**fit_report(arrays), "runs": runs,
                              "offsets": arrays[f"{description.roles[0].lower()}_offsets"]}
    return reports


def _run_lengths(take, protocol: Protocol, fits: dict | None) -> list[int]:
    """The frames at the protocol rate of each run of ``take`` that windows may span."""
    if fits is None:
        return [protocol.frames_at_fps(take.frames, take.fps)]
    return [stop - start for start, stop in fits[take.name]["runs"]]


def _fit_warnings(fits: dict) -> list[str]:
    lines = []
    for name, report in fits.items():
        for role, agent in report["agents"].items():
            if agent["flagged"]:
                lines.append(f"take {name} {role}: fit residual p95 {agent['p95_mm']:.1f} mm is above the "
                             f"{report['tolerance_mm']:g} mm tolerance")
        if not report["kept_frames"]:
            lines.append(f"take {name}: no frame where every agent is valid; it adds no windows")
    return lines


def inspect_described(root: Path, protocol: Protocol = Protocol()) -> dict:
    """Summary of a dataset with a ``dataset.toml``: its description, skeleton, takes, rates and windows per
    split (train, val, test) at the protocol rate; for position files each take's fit (``fits``)."""
    description = load_description(root / DESCRIPTION_NAME)
    result = index_dataset(root)
    takes = result.takes
    fits = _position_takes(root, takes, protocol, description) if description.skeleton is not None else None
    skeleton = loaded_skeleton(root / takes[0].files[0], description) if takes else None
    if fits and takes:
        skeleton = fitted_skeleton(description, fits[takes[0].name].pop("offsets"))
    for report in (fits or {}).values():
        report.pop("offsets", None)
    splits = {}
    for split in DATASET_SPLITS:
        chosen = dataset_split(takes, split, description)
        runs = [_run_lengths(take, protocol, fits) for take in chosen]
        splits[split] = {"takes": len(chosen),
                         "windows": sum(len(protocol.window_starts(n)) for lengths in runs for n in lengths),
                         "takes_shorter_than_a_window": sum(max(lengths, default=0) < protocol.window
                                                            for lengths in runs)}
    extra = {} if fits is None else {"fit_tolerance_mm": description.fit.tolerance_mm, "fits": fits,
                                     "flagged_takes": sorted(name for name, report in fits.items()
                                                             if any(a["flagged"] for a in report["agents"].values()))}
    return {"root": str(root), "source": f"{DESCRIPTION_NAME} + {MANIFEST_NAME}", "name": description.name,
            "agents": list(description.roles), "unit": description.unit, "up": description.up,
            "joints": None if skeleton is None else skeleton.num_joints,
            "pelvis": None if skeleton is None else skeleton.names[0],
            "joint_names": None if skeleton is None else list(skeleton.names),
            "size_m": None if skeleton is None else rest_size_m(skeleton),
            "takes": len(takes), "fps": sorted({take.fps for take in takes}),
            "duration_s": _durations(takes) if takes else None, "protocol": asdict(protocol),
            "split_by": description.splits.column, "splits": splits, **extra,
            "warnings": result.warnings + ([] if fits is None else _fit_warnings(fits))}


def format_described_report(info: dict) -> str:
    """The dict of :func:`inspect_described` as text."""
    duration = info["duration_s"]
    protocol = info["protocol"]
    lines = [f"dataset {info['name']} at {info['root']} (from {info['source']}): {_count(info['takes'], 'take')} of "
             f"{len(info['agents'])} agent(s) ({', '.join(info['agents'])}); unit {info['unit']}, {info['up']} up "
             f"(loaded Y up, meters)",
             f"skeleton: {info['joints']} joints from the pelvis {info['pelvis']}, {info['size_m']:.2f} m across at rest",
             f"recorded at {', '.join(f'{fps:g}' for fps in info['fps'])} fps; duration mean {duration['mean']:.1f} s, "
             f"min {duration['min']:.1f} s, max {duration['max']:.1f} s",
             f"windows at {protocol['fps']:g} fps, {protocol['observed']} + {protocol['future']} frames, stride "
             f"{protocol['stride']} (split by {info['split_by']}):"]
    for split, entry in info["splits"].items():
        short = entry["takes_shorter_than_a_window"]
        extra = f", {_count(short, 'take')} shorter than one window" if short else ""
        lines.append(f"  {split:<6} {entry['takes']:>5} takes {entry['windows']:>8} windows{extra}")
    if "fits" in info:
        lines += _format_fits(info)
    lines += [f"warning: {warning}" for warning in info["warnings"]]
    return "\n".join(lines)


def _format_fits(info: dict) -> list[str]:
    """One line per take and agent: the fit's residual (mm, kept frames, at the files' rate) and gaps."""
    lines = [f"fit residual per take and agent (mm over the kept frames; flagged above p95 "
             f"{info['fit_tolerance_mm']:g} mm); gaps:"]
    for name, report in info["fits"].items():
        for role, agent in report["agents"].items():
            gaps = agent["gaps"]
            residual = ("no kept frames" if agent["mean_mm"] is None else
                        f"{agent['method']} mean {agent['mean_mm']:.2f} p95 {agent['p95_mm']:.2f} "
                        f"max {agent['max_mm']:.2f}{'  FLAGGED' if agent['flagged'] else ''}")
            pooled = agent.get("skeleton_from_takes", 1)
            residual += f" (skeleton from {pooled} takes)" if pooled > 1 else ""
            lines.append(f"  {name} {role}: {residual}; {gaps['missing_samples']} missing samples, "
                         f"{gaps['filled_gaps']} gaps filled, {gaps['long_gaps']} too long, "
                         f"{agent['valid_frames']}/{report['frames']} frames valid, {report['kept_frames']} kept "
                         f"(both agents)")
    return lines


def inspect_dataset(root: str | Path, protocol: Protocol = Protocol()) -> dict:
    """Summary of the dataset at ``root`` as a JSON-ready dict.

    It indexes ``root`` as ``kinpred index --skip-bad`` would (the manifest if present, else the file names;
    reads only BVH headers) and lists what was skipped. Windows per split follow ``protocol``, with the
    official code's count for comparison (kinpred.data.protocol.official_window_count).
    """
    if (Path(root) / DESCRIPTION_NAME).is_file():
        return inspect_described(Path(root), protocol)
    result = index_dataset(root, skip_bad=True)
    takes = result.takes
    tasks = {}
    for task, (name, maneuvers) in TASKS.items():
        of_task = [take for take in takes if take.task == task]
        if of_task:
            counts = Counter(take.maneuver for take in of_task)
            tasks[str(task)] = {"name": name, "takes": len(of_task),
                                "pairs": len({take.pair for take in of_task}),
                                "maneuvers": {m: counts[m] for m in maneuvers if counts[m]},
                                "duration_s": _durations(of_task)}
    splits = {}
    for split in SPLIT_NAMES:
        chosen = split_takes(takes, split)
        lengths = [protocol.frames_at_fps(take.frames) for take in chosen]
        splits[split] = {"takes": len(chosen), "pairs": sorted({take.pair for take in chosen}),
                         "windows": sum(len(protocol.window_starts(n)) for n in lengths),
                         "windows_official_formula": (sum(official_window_count(n) for n in lengths)
                                                      if protocol == Protocol() else None),
                         "takes_shorter_than_a_window": sum(n < protocol.window for n in lengths)}
    unassigned = unassigned_takes(takes)
    return {"root": str(root), "source": "manifest.csv" if result.from_manifest else "file names",
            "takes": len(takes), "pairs": dict(sorted(Counter(take.pair for take in takes).items())),
            "tasks": tasks, "protocol": asdict(protocol), "splits": splits,
            "unassigned": {"takes": len(unassigned), "pairs": sorted({take.pair for take in unassigned})},
            "skipped": [{"take": name, "reason": reason} for name, reason in result.skipped],
            "warnings": result.warnings}


def _count(number: int, noun: str) -> str:
    return f"{number} {noun}" + ("" if number == 1 else "s")


def format_dataset_report(info: dict) -> str:
    """The dict of :func:`inspect_dataset` as text for a terminal."""
    if "agents" in info:
        return format_described_report(info)
    lines = [f"dataset {info['root']} (from {info['source']}): {_count(info['takes'], 'take')}, "
             f"{_count(len(info['pairs']), 'pair')}"]
    lines.append("pairs: " + ", ".join(f"{pair} ({count})" for pair, count in info["pairs"].items()))
    for task, entry in info["tasks"].items():
        duration = entry["duration_s"]
        maneuvers = ", ".join(f"{m} {n}" for m, n in entry["maneuvers"].items())
        lines.append(f"task {task} {entry['name']}: {_count(entry['takes'], 'take')}, {_count(entry['pairs'], 'pair')} "
                     f"({maneuvers}); "
                     f"duration mean {duration['mean']:.1f} s, min {duration['min']:.1f} s, "
                     f"max {duration['max']:.1f} s")
    protocol = info["protocol"]
    lines.append(f"windows at {protocol['fps']:g} fps, {protocol['observed']} + {protocol['future']} frames, "
                 f"stride {protocol['stride']}:")
    for split, entry in info["splits"].items():
        official = entry["windows_official_formula"]
        extra = "" if official is None else f" (official code's formula: {official})"
        short = entry["takes_shorter_than_a_window"]
        extra += f", {_count(short, 'take')} shorter than one window" if short else ""
        lines.append(f"  {split:<20} {entry['takes']:>5} takes {len(entry['pairs']):>3} pairs "
                     f"{entry['windows']:>8} windows{extra}")
    if info["unassigned"]["takes"]:
        lines.append(f"in no split: {info['unassigned']['takes']} takes of pairs "
                     + ", ".join(info["unassigned"]["pairs"]))
    lines += [f"skipped {entry['take']}: {entry['reason']}" for entry in info["skipped"]]
    lines += [f"warning: {warning}" for warning in info["warnings"]]
    return "\n".join(lines)
