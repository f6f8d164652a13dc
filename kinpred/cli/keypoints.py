"""``kinpred keypoints``: joint-position recordings (README "Bring your own keypoints").

- ``kinpred keypoints convert-segments DIR --skeleton S.toml --out DIR [--pattern P] [--quaternion A,B,C,D]``:
  one file per agent and segment (marker-system exports) -> one position CSV per agent, ``DIR/<agent>.csv``.
- ``kinpred keypoints fit FILE_OR_DIR... --skeleton S.toml --out DIR``: per position file (CSV or NPZ),
  gaps filled, the skeleton fitted; writes ``<stem>.bvh`` (``<stem>_seg<k>.bvh`` per segment when gaps split
  the take) and ``<stem>.fit.json`` (gap counts, fit residuals), and prints the residuals.
- ``kinpred keypoints inspect FILE --skeleton S.toml [--fit] [--json]`` (also ``kinpred inspect FILE
  --skeleton S.toml``): frames, joints, gaps, and the fit's residuals (always with orientations, where it is
  cheap; with ``--fit`` by IK otherwise).
The library is imported inside the commands, so building the parser imports no torch.
"""

from __future__ import annotations

import json
from pathlib import Path

from kinpred.choices import POSITION_FIT_TOLERANCE_MM
from kinpred.errors import KinpredError

POSITION_FILE_SUFFIXES = (".csv", ".npz")


def register(subparsers) -> None:
    parser = subparsers.add_parser("keypoints", help="joint-position recordings: convert, inspect, fit to a skeleton")
    commands = parser.add_subparsers(dest="keypoints_command", required=True, parser_class=type(parser))

    convert = commands.add_parser("convert-segments",
                                  help="one file per agent and segment -> one position CSV per agent")
    convert.add_argument("folder", type=Path, help="folder of the segment files")
    _add_skeleton_option(convert)
    convert.add_argument("--out", type=Path, required=True, help="output folder")
    convert.add_argument("--pattern", default="{agent}_{joint}.csv",
                         help="segment file names, with {agent} and {joint} (default {agent}_{joint}.csv)")
    convert.add_argument("--quaternion", default="qx,qy,qz,qw",
                         help="the files' columns holding the quaternion's x, y, z, w (default qx,qy,qz,qw)")
    convert.set_defaults(func=run_convert)

    fit = commands.add_parser("fit", help="fit a skeleton to position files; write BVH and a residual report")
    fit.add_argument("paths", type=Path, nargs="+", help="position files (.csv, .npz) or folders of them")
    _add_skeleton_option(fit)
    fit.add_argument("--out", type=Path, required=True, help="output folder")
    _add_fit_options(fit)
    fit.set_defaults(func=run_fit)

    inspect = commands.add_parser("inspect", help="summarize a position file: frames, joints, gaps, fit residuals")
    inspect.add_argument("path", type=Path, help="a position file (.csv or .npz)")
    inspect.add_argument("--json", action="store_true", help="print JSON instead of text")
    add_inspect_options(inspect, skeleton_required=True)
    inspect.set_defaults(func=run_inspect)


def _add_skeleton_option(parser, required: bool = True) -> None:
    parser.add_argument("--skeleton", type=Path, required=required,
                        help="TOML file with the [skeleton] table (joints, parents, pelvis, unit, up)"
                        + ("" if required else "; needed for a position file (.csv, .npz)"))


def add_inspect_options(parser, skeleton_required: bool) -> None:
    """The options of inspecting a position file (also on ``kinpred inspect``)."""
    _add_skeleton_option(parser, skeleton_required)
    parser.add_argument("--fit", action="store_true", help="position file: fit by IK when it has no orientations")
    _add_fit_options(parser)


def _add_fit_options(parser) -> None:
    parser.add_argument("--fps", type=float, help="frames per second (default: the file's, else skeleton.fps)")
    parser.add_argument("--max-gap-s", type=float, default=0.25, help="longest gap filled, seconds (default 0.25)")
    parser.add_argument("--min-confidence", type=float, default=0.5,
                        help="samples with a lower <joint>_conf are missing (default 0.5)")
    parser.add_argument("--min-segment-s", type=float, default=0.0,
                        help="drop segments of valid frames shorter than this, seconds (default 0)")
    parser.add_argument("--refine", action="store_true",
                        help="with orientations: also refine the rotations by IK toward the positions")
    parser.add_argument("--positions-only", action="store_true",
                        help="ignore the files' orientations: fit by IK, as for markerless keypoints")
    parser.add_argument("--tolerance-mm", type=float, default=POSITION_FIT_TOLERANCE_MM,
                        help=f"flag a fit whose residual p95 exceeds this, mm (default {POSITION_FIT_TOLERANCE_MM:g})")


def _configs(args):
    from kinpred.data.gaps import GapConfig
    from kinpred.skeleton.fit import FitConfig

    if args.fps is not None and not args.fps > 0:
        raise KinpredError("--fps must be positive")
    if not (args.max_gap_s >= 0 and args.min_segment_s >= 0 and args.tolerance_mm > 0):
        raise KinpredError("--max-gap-s and --min-segment-s must be >= 0, --tolerance-mm > 0")
    return (GapConfig(args.max_gap_s, args.min_confidence, args.min_segment_s),
            FitConfig(refine=args.refine, tolerance_mm=args.tolerance_mm, positions_only=args.positions_only))


def run_convert(args) -> int:
    from kinpred.data.keypoints import load_skeleton, read_segment_files, write_keypoints_csv

    skeleton = load_skeleton(args.skeleton)
    quaternion = tuple(column.strip() for column in args.quaternion.split(","))
    if len(quaternion) != 4:
        raise KinpredError(f"--quaternion needs four column names (x, y, z, w), got {args.quaternion!r}")
    for agent, (positions, orientations) in read_segment_files(args.folder, skeleton, args.pattern,
                                                               quaternion).items():
        path = write_keypoints_csv(args.out / f"{agent}.csv", skeleton.names, positions, orientations)
        print(f"{agent}: {len(positions)} frames, {skeleton.num_joints} joints -> {path}")
    return 0


def _position_files(paths: list[Path]) -> list[Path]:
    files = []
    for path in paths:
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix.lower() in POSITION_FILE_SUFFIXES)
            if not found:
                raise KinpredError("no .csv or .npz position files in this folder", path)
            files += found
        elif path.exists():
            files.append(path)
        else:
            raise KinpredError("no such file or folder", path)
    return files


def _residual_text(summary: dict) -> str:
    flag = f" (above the {summary['tolerance_mm']:g} mm tolerance)" if summary["flagged"] else ""
    return (f"fit ({summary['method']}) residual mean {summary['mean_mm']:.2f} mm, p95 {summary['p95_mm']:.2f} mm, "
            f"max {summary['max_mm']:.2f} mm{flag}")


def run_fit(args) -> int:
    from kinpred.data.keypoints import fit_recording, load_skeleton, read_keypoints
    from kinpred.skeleton.bvh import write_bvh

    skeleton = load_skeleton(args.skeleton)
    gap_config, fit_config = _configs(args)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise KinpredError(f"cannot create the output folder: {error.strerror}", args.out) from None
    for path in _position_files(args.paths):
        recording = read_keypoints(path, skeleton, args.fps)
        result = fit_recording(recording, gap_config, fit_config, progress=True)
        several = len(result.segments) > 1
        segments = []
        print(f"{path}: {recording.num_frames} frames, {skeleton.num_joints} joints at {recording.fps:g} fps; "
              f"{result.gaps.describe()}")
        for number, ((start, stop), fit) in enumerate(zip(result.gaps.segments, result.segments), start=1):
            bvh = args.out / (f"{path.stem}_seg{number}.bvh" if several else f"{path.stem}.bvh")
            write_bvh(bvh, fit.motion)
            summary = fit.summary()
            segments.append({"bvh": str(bvh), "start_frame": start, "stop_frame": stop, "residual": summary})
            print(f"  frames {start}-{stop - 1}: {_residual_text(summary)} -> {bvh}")
        report = {"source": str(path), "skeleton": str(args.skeleton), "fps": recording.fps,
                  "frames": recording.num_frames, "joints": list(skeleton.names), "world": "meters, Y up",
                  "gaps": result.gaps.as_dict(), "segments": segments}
        report_path = args.out / f"{path.stem}.fit.json"
        try:
            report_path.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
        except OSError as error:
            raise KinpredError(f"cannot write: {error.strerror}", report_path) from None
        print(f"  report -> {report_path}")
    return 0


def inspect_summary(args) -> dict:
    """JSON-ready summary of the position file ``args.path`` (with ``args.skeleton`` and the fit options)."""
    import numpy as np

    from kinpred.data.gaps import fill_gaps, missing_mask
    from kinpred.data.keypoints import fit_recording, load_skeleton, read_keypoints

    if args.skeleton is None:
        raise KinpredError("a position file needs --skeleton SKELETON.toml", args.path)
    skeleton = load_skeleton(args.skeleton)
    gap_config, fit_config = _configs(args)
    recording = read_keypoints(args.path, skeleton, args.fps)
    missing = missing_mask(recording.positions, recording.orientations, recording.confidence,
                           gap_config.min_confidence)
    summary = {"file": str(args.path), "frames": recording.num_frames, "fps": recording.fps,
               "duration_s": (recording.num_frames - 1) / recording.fps, "joints": list(skeleton.names),
               "orientations": recording.orientations is not None, "confidence": recording.confidence is not None,
               "missing_per_joint": {name: int(count) for name, count in zip(skeleton.names, missing.sum(axis=0))
                                     if count}}
    if (recording.orientations is not None and not args.positions_only) or args.fit:
        result = fit_recording(recording, gap_config, fit_config, progress=True)
        summary["gaps"] = result.gaps.as_dict()
        summary["fits"] = [{"start_frame": start, "stop_frame": stop,
                            **{k: v for k, v in fit.summary().items() if k != "per_frame_mean_mm"}}
                           for (start, stop), fit in zip(result.gaps.segments, result.segments)]
    else:
        summary["gaps"] = fill_gaps(recording.positions, missing, recording.fps, gap_config,
                                    names=skeleton.names, path=args.path)[2].as_dict()
    summary["median_link_lengths_m"] = {
        name: float(np.nanmedian(np.linalg.norm(recording.positions[:, j] - recording.positions[:, p], axis=-1)))
        for j, (name, p) in enumerate(zip(skeleton.names, skeleton.parents)) if p >= 0}
    return summary


def format_inspect(summary: dict) -> str:
    from kinpred.data.gaps import GapReport

    lines = [f"{summary['file']}: {summary['frames']} frames at {summary['fps']:g} fps "
             f"({summary['duration_s']:.3f} s), "
             f"{len(summary['joints'])} joints, orientations {'yes' if summary['orientations'] else 'no'}, "
             f"confidence {'yes' if summary['confidence'] else 'no'}",
             "joints: " + ", ".join(summary["joints"]),
             "gaps: " + GapReport(**summary["gaps"]).describe()]
    if summary["missing_per_joint"]:
        lines.append("missing per joint: " + ", ".join(f"{k} {v}" for k, v in summary["missing_per_joint"].items()))
    lines.append("median link lengths (m): " + ", ".join(f"{k} {v:.4f}" for k, v in
                                                         summary["median_link_lengths_m"].items()))
    for fit in summary.get("fits", []):
        lines.append(f"frames {fit['start_frame']}-{fit['stop_frame'] - 1}: {_residual_text(fit)}")
    if "fits" not in summary:
        lines.append("fit: not run (no orientations; --fit runs the IK)")
    return "\n".join(lines)


def run_inspect(args) -> int:
    summary = inspect_summary(args)
    print(json.dumps(summary, indent=2) if args.json else format_inspect(summary))
    return 0
