"""``kinpred export``: robot-ready files, from a recording or from a prediction.

- ``kinpred export FILE.bvh --out DIR [--unit U]``: ``DIR/<stem>.urdf`` and ``DIR/<stem>.motion.csv``.
- ``kinpred export --run RUN --data DIR --take TAKE [--at SECONDS] --out DIR``: predict the second after
  ``--at`` from the second before it, and write per agent ``<stem>.urdf``, ``.motion.csv`` (observed and
  predicted frames, column ``predicted``), ``.trajectory.json``, ``.bvh``, ``.json`` and, for angle models,
  ``.torques.csv``. ``--limits`` and ``--mass`` shape the URDF (as in ``kinpred urdf``). RUN is a run folder or a
  baseline name (zero_vel, const_vel); TAKE is a take name, or ``PAIR/TAKE`` where names repeat across pairs.
- ``kinpred export --prediction PRED_DIR [--observed-s S] --out DIR``: the same files per agent from the
  output of ``kinpred predict`` (its ``<role>.json`` per role of the run; HHI-Assist: cg.json / cr.json), the
  observed frames read again from the source BVH files named there, as the run's data were read (the ``S``
  seconds before the prediction, default 1).
"""

from __future__ import annotations

import sys
from pathlib import Path

from kinpred.cli.options import add_body_model_options, add_device_option, add_unit_option
from kinpred.cli.urdf import print_warnings
from kinpred.choices import VELOCITY_LIMIT_RAD_S
from kinpred.errors import KinpredError


def register(subparsers) -> None:
    parser = subparsers.add_parser("export", help="export a BVH file or a prediction as URDF joint trajectories")
    parser.add_argument("bvh", type=Path, nargs="?", help="a .bvh file to export (or use --run)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    add_unit_option(parser)
    parser.add_argument("--run", help="a trained run folder, or zero_vel / const_vel, to export a prediction")
    parser.add_argument("--data", type=Path, help="dataset folder (with --run)")
    parser.add_argument("--take", help="take name (HHI-Assist: or PAIR/TAKE) (with --run)")
    parser.add_argument("--at", type=float, help="time (s) of the first predicted frame (default: mid-take)")
    parser.add_argument("--prediction", type=Path, help="a `kinpred predict --out` folder to export")
    parser.add_argument("--observed-s", type=float, default=1.0,
                        help="with --prediction: seconds of observed frames before the prediction (default 1)")
    parser.add_argument("--max-joint-velocity", type=float, default=VELOCITY_LIMIT_RAD_S,
                        help=f"report joints faster than this, rad/s (default {VELOCITY_LIMIT_RAD_S:g}, the URDF's "
                             "velocity limit)")
    parser.add_argument("--ik-iterations", type=int, default=50,
                        help="at most this many Levenberg-Marquardt steps of the IK for position models (default 50)")
    add_device_option(parser)
    add_body_model_options(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    prediction_args = {"--data": args.data, "--take": args.take, "--at": args.at}
    if args.prediction is not None:
        if args.bvh is not None or args.run is not None:
            raise KinpredError("--prediction goes without a BVH file and without --run")
        return _report(_export_predict_output(args), args)
    if args.run is None:
        given = [name for name, value in prediction_args.items() if value is not None]
        if given:
            raise KinpredError(f"{', '.join(given)} only go with --run")
        if args.bvh is None:
            raise KinpredError("give a BVH file to export, or --run RUN --data DIR --take TAKE")
        return _export_bvh(args)
    if args.bvh is not None:
        raise KinpredError("give either a BVH file or --run, not both")
    missing = [name for name in ("--data", "--take") if prediction_args[name] is None]
    if missing:
        raise KinpredError(f"--run needs {' and '.join(missing)}")
    return _export_prediction(args)


def _export_bvh(args) -> int:
    from kinpred.export import export_motion
    from kinpred.skeleton.bvh import read_bvh
    from kinpred.skeleton.urdf import body_model_warnings

    motion = read_bvh(args.bvh, unit=args.unit)
    urdf_path, csv_path = export_motion(motion, args.out, args.bvh.stem, args.limits, args.mass)
    print_warnings("export", body_model_warnings(motion.skeleton, args.limits))
    print(f"wrote {urdf_path} and {csv_path}")
    return 0


def _export_prediction(args) -> int:
    from kinpred.data import index_dataset
    from kinpred.devices import resolve_device
    from kinpred.export.take import export_take_prediction, find_take
    from kinpred.training import baseline_run, load_run
    from kinpred.training.run import BASELINES, recorded_partner_note

    config = _export_config(args)
    device = resolve_device(args.device)
    take = find_take(index_dataset(args.data).takes, args.take, args.data)
    if args.run in BASELINES and not Path(args.run).is_dir():
        from kinpred.data.windows import dataset_description, loaded_skeleton

        description = dataset_description(args.data)
        parents = loaded_skeleton(args.data / take.files[0], description).parents
        predictor = baseline_run(args.run, parents=parents, device=device, roles=description.roles)
    else:
        predictor = load_run(args.run, device)
        note = recorded_partner_note(predictor)
        if note:
            print(f"kinpred export: note: {note}", file=sys.stderr)
    return _report(export_take_prediction(predictor, args.data, take, args.out, args.at, config), args)


def _export_config(args):
    from kinpred.export import ExportConfig, IKConfig

    if args.ik_iterations < 1 or not args.max_joint_velocity > 0:
        raise KinpredError("--ik-iterations and --max-joint-velocity must be positive")
    return ExportConfig(args.max_joint_velocity, IKConfig(iterations=args.ik_iterations), args.limits, args.mass)


_PREDICT_KEYS = ("source", "fps", "start_s", "frames", "positions", "root_translation", "local_rotations", "fitted",
                 "run", "representation")


def _predict_document(path: Path) -> dict:
    """One ``<role>.json`` of ``kinpred predict``, or KinpredError naming the file."""
    import json

    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise KinpredError(f"cannot read a kinpred predict output: {error}", path=path) from None
    missing = [key for key in _PREDICT_KEYS if not isinstance(document, dict) or key not in document]
    if missing:
        raise KinpredError(f"not a kinpred predict output: no {', '.join(missing)}", path=path)
    return document


def _predict_documents(folder: Path) -> tuple[list[str], list[dict], object]:
    """(the roles in lower case, their ``<role>.json`` documents, the dataset description the source files are
    read with) of a ``kinpred predict`` folder. Each document names the run's roles; outputs written before
    it did are an HHI-Assist run's (cg.json, cr.json)."""
    import json

    from kinpred.data.dataset import HHI_ASSIST, description_from_state

    roles, description = HHI_ASSIST.roles, HHI_ASSIST
    for path in sorted(folder.glob("*.json")):  # <role>.json beside <role>.bvh; other files may be there
        try:
            document = json.loads(path.read_text(encoding="utf-8")) if path.with_suffix(".bvh").is_file() else None
        except (OSError, ValueError):
            continue
        if isinstance(document, dict) and "roles" in document:
            roles, description = document["roles"], description_from_state(document.get("dataset"))
            break
    roles = [role.lower() for role in roles]
    return roles, [_predict_document(folder / f"{role}.json") for role in roles], description


def _export_predict_output(args) -> list:
    """Export the ``<role>.json`` files written by ``kinpred predict``: predicted frames from the JSON,
    observed frames (and the subjects' offsets) from the source files it names."""
    import torch

    from kinpred.cli.predict import observed_window
    from kinpred.data.protocol import Protocol
    from kinpred.export import AgentInfo, export_prediction
    from kinpred.skeleton.skeleton import AgentState

    config = _export_config(args)
    if not args.prediction.is_dir():
        raise KinpredError("not a folder (a `kinpred predict --out` folder)", path=args.prediction)
    roles, documents, description = _predict_documents(args.prediction)
    fps, frames, start = documents[0]["fps"], documents[0]["frames"], documents[0]["start_s"]
    observed_frames = round(args.observed_s * fps)
    if observed_frames < 1:
        raise KinpredError(f"--observed-s must cover at least one frame at {fps:g} fps")
    protocol = Protocol(fps=fps, observed=observed_frames, future=frames)
    sources = [Path(document["source"]) for document in documents]
    windows, skeletons, _ = observed_window(sources, start, protocol, description)
    observed, predicted, infos = [], [], []
    for role, document, window, source in zip(roles, documents, windows, sources):
        offsets = window.offsets[0]
        observed.append(AgentState(*(t[0, :observed_frames] for t in (window.positions, window.root_translation,
                                                                      window.local_rotations)), offsets))
        as_tensor = lambda key: torch.tensor(document[key], dtype=torch.float32)  # noqa: E731
        # A fitted (position-model) prediction is fitted again here, so the export reports its IK residual.
        rotations = None if document["fitted"] else as_tensor("local_rotations")
        predicted.append(AgentState(as_tensor("positions"), as_tensor("root_translation"), rotations, offsets))
        subject, label = _subject_and_take(source, role, description.builtin)
        infos.append(AgentInfo(subject, role, document["run"], document["representation"], fps,
                               start - observed_frames / fps, label))
    skeletons = [skeleton.with_offsets(state.offsets.double().numpy()) for skeleton, state in zip(skeletons, observed)]
    return export_prediction(observed, predicted, skeletons, infos, args.out, config)


def _subject_and_take(source: Path, role: str, hhi_assist: bool) -> tuple[str, str]:
    """(subject initials, ``PAIR_TAKE``) from an HHI-Assist file name; (role, file stem) for other names and
    other datasets."""
    from kinpred.data.names import parse_take_filename

    try:
        parsed = parse_take_filename(source.name) if hhi_assist else None
    except KinpredError:
        parsed = None
    if parsed is None:
        return role, source.stem
    return getattr(parsed, role), f"{parsed.pair}_{parsed.take_name}"  # role: cg or cr, the name's fields


def _report(exports: list, args) -> int:
    """Print one line per exported agent and one per warning; exit code 1 if a replay was inconsistent."""
    failed = False
    for export in exports:
        sidecar = export.sidecar
        fit = sidecar["ik"]
        note = (f"IK residual mean {fit['residual_mm']['mean']:.2f} mm, max {fit['residual_mm']['max']:.2f} mm"
                if fit else f"pinocchio replay error {sidecar['validation']['max_error_m']:.1e} m")
        kinds = "urdf,motion.csv,trajectory.json,bvh,json" + ("" if fit else ",torques.csv")
        print(f"{sidecar['role'].upper()} {sidecar['subject']}: {export.urdf.parent}/{export.urdf.stem}"
              f".{{{kinds}}}; {note}; {len(sidecar['warnings'])} warnings")
        print_warnings("export", [f"{sidecar['role'].upper()}: {line}" for line in sidecar["warnings"]])
        if not sidecar["validation"]["replay_consistent"]:
            failed = True
            print(f"kinpred export: the replay is inconsistent for {export.json}: {sidecar['validation']}",
                  file=sys.stderr)
    return 1 if failed else 0
