"""``kinpred predict --run RUN (--agent FILE ... | --cg CG.bvh --cr CR.bvh) --at SECONDS [--steps K] [--samples N] --out DIR``.

Reads one BVH file per agent of the run (``--agent`` once per agent, in the run's role order; ``--cg``/``--cr``
for HHI-Assist), as the run's training data were read (unit, up axis, pelvis), resamples them to the run's
protocol rate, observes the second before ``--at`` and predicts the next one. Writes per agent
``DIR/<role>.bvh`` (the predicted frames) and ``DIR/<role>.json`` (positions, root translation and local
rotations of the predicted frames, the run's roles and how its data are read, for ``kinpred export
--prediction``); roles in lower case (HHI-Assist: cg, cr). Position models predict no
angles: their BVH comes from inverse kinematics (kinpred.export.fit_urdf_angles, warm-started from the last
observed pose), and the JSON says so, with the fit's residual.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from kinpred.cli.options import add_device_option
from kinpred.errors import KinpredError

if TYPE_CHECKING:
    import torch

def register(subparsers) -> None:
    parser = subparsers.add_parser("predict", help="predict the next second of every agent of a take")
    parser.add_argument("--run", type=Path, required=True, help="trained run folder (kinpred train --out)")
    parser.add_argument("--agent", type=Path, action="append", default=[],
                        help="one agent's BVH file; once per agent of the run, in its role order")
    parser.add_argument("--cg", type=Path, help="HHI-Assist: caregiver BVH file")
    parser.add_argument("--cr", type=Path, help="HHI-Assist: care receiver BVH file")
    parser.add_argument("--at", type=float, required=True, help="time (s) of the first predicted frame")
    parser.add_argument("--steps", type=int, help="sampler steps (default: the run's)")
    parser.add_argument("--samples", type=int, default=1, help="samples, averaged in feature space (default 1)")
    add_device_option(parser)
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.set_defaults(func=run)


def observed_window(paths: list[Path], at: float, protocol, description) -> tuple[list, list, float]:
    """(one window (1, O + F, ...) per file, their skeletons as read, the start time): the O frames at the
    protocol rate before ``at``, then the last of them held for the F future frames (never read by the
    model). The files are read as ``description`` (kinpred.data.dataset, the run's) says."""
    import torch

    from kinpred.data.dataset import DatasetTake
    from kinpred.data.windows import loaded_skeleton, read_agent_arrays
    from kinpred.skeleton.bvh import read_bvh_header
    from kinpred.skeleton.skeleton import AgentState

    headers = [read_bvh_header(path, description.unit) for path in paths]
    if len({header[2] for header in headers}) > 1:
        raise KinpredError("the files have different frame rates ("
                           + ", ".join(f"{header[2]:g}" for header in headers) + " fps)", path=paths[-1])
    source_fps = headers[0][2]
    frames = min(header[1] for header in headers)
    take = DatasetTake(paths[0].stem, tuple(str(path) for path in paths), frames, source_fps)
    available = protocol.frames_at_fps(frames, source_fps)
    end = round(at * protocol.fps)
    if end < protocol.observed or end > available:
        raise KinpredError(f"--at must be between {protocol.observed / protocol.fps:g} s (one observed second) "
                           f"and {(available) / protocol.fps:g} s (the end of the shorter file), got {at:g}")
    held = list(range(end - protocol.observed, end)) + [end - 1] * protocol.future
    windows, skeletons = [], []
    for path in paths:
        arrays = read_agent_arrays(path, take, protocol, description)
        state = [torch.from_numpy(arrays[field]) for field in ("positions", "root_translation", "local_rotations")]
        windows.append(AgentState(*(t[held][None] for t in state), torch.from_numpy(arrays["offsets"])[None]))
        skeletons.append(loaded_skeleton(path, description, tuple(arrays["names"].tolist())))
    return windows, skeletons, end / protocol.fps


def input_files(args, roles: tuple[str, ...]) -> list[Path]:
    """The BVH files of ``--agent`` (or ``--cg``/``--cr``), one per role of the run."""
    hhi = [path for path in (args.cg, args.cr) if path is not None]
    if hhi and args.agent:
        raise KinpredError("give either --agent FILE (once per agent) or --cg and --cr, not both")
    paths = args.agent or hhi
    if hhi and len(hhi) != 2:
        raise KinpredError("--cg and --cr go together")
    if len(paths) != len(roles):
        raise KinpredError(f"the run predicts {len(roles)} agent(s) ({', '.join(roles)}): give --agent FILE "
                           f"{len(roles)} time(s), got {len(paths)}")
    return paths


def predicted_rotations(future, observed, skeleton) -> tuple[torch.Tensor, dict | None]:
    """(F, J, 3, 3) local rotations of one agent's predicted frames, and the IK fit's summary (None when
    the model predicted rotations). future: (F, ...) predicted; observed: (O, ...) with rotations."""
    from kinpred.export import fit_urdf_angles
    from kinpred.skeleton.urdf import rotations_to_urdf_angles, urdf_angles_to_rotations

    if future.local_rotations is not None:
        return future.local_rotations.double(), None
    last = observed.local_rotations[-1].double()
    fit = fit_urdf_angles(future.positions, future.offsets, skeleton, last[0],
                          rotations_to_urdf_angles(last, skeleton))
    rotations = urdf_angles_to_rotations(fit.angles, fit.root_rotations, skeleton)
    return rotations, {"method": "inverse kinematics (kinpred.export.fit_urdf_angles)",
                       "residual_mm_mean": float(fit.residual_mm.mean()),
                       "residual_mm_max": float(fit.residual_mm.max())}


def agent_json(future, rotations: torch.Tensor, fit: dict | None, role: str, source: Path, run, start_s: float,
               skeleton, bvh: str) -> dict:
    """The JSON sidecar of one agent's predicted frames (F frames from ``start_s``), meters; ``roles`` (every
    agent's, in order) and ``dataset`` (kinpred.data.dataset.dataset_state; None: HHI-Assist) are the run's."""
    return {
        "role": role.upper(), "roles": list(run.roles), "dataset": run.dataset, "source": str(source),
        "run": run.name, "representation": run.representation,
        "fps": run.protocol.fps, "start_s": start_s, "frames": int(future.positions.shape[0]), "units": "m",
        "joint_names": list(skeleton.names), "bvh": bvh, "fitted": fit is not None, "ik": fit,
        "positions": future.positions.tolist(), "root_translation": future.root_translation.tolist(),
        "local_rotations": rotations.tolist(),
    }


def run(args) -> int:
    from kinpred.data.dataset import description_from_state
    from kinpred.skeleton.bvh import write_bvh
    from kinpred.skeleton.skeleton import Motion
    from kinpred.training import load_run
    from kinpred.training.run import recorded_partner_note
    from kinpred.devices import resolve_device

    for value, name in ((args.steps, "--steps"), (args.samples, "--samples")):
        if value is not None and value < 1:
            raise KinpredError(f"{name} must be at least 1, got {value}")
    predictor = load_run(args.run, resolve_device(args.device))
    note = recorded_partner_note(predictor)
    if note:
        print(f"kinpred predict: note: {note}", file=sys.stderr)
    description = description_from_state(predictor.dataset)
    if description.skeleton is not None:
        raise KinpredError("this run was trained on position files, which need their dataset's fit; predict a "
                           "take of it with `kinpred export --run RUN --data DIR --take TAKE`", path=args.run)
    paths = input_files(args, predictor.roles)
    windows, skeletons, start_s = observed_window(paths, args.at, predictor.protocol, description)
    futures = predictor.predict(*windows, samples=args.samples, steps=args.steps)
    args.out.mkdir(parents=True, exist_ok=True)
    observed = predictor.protocol.observed
    roles = [role.lower() for role in predictor.roles]
    for role, future, window, skeleton, source in zip(roles, futures, windows, skeletons, paths):
        future, window = _first(future.to("cpu")), _first(window)
        rotations, fit = predicted_rotations(future, window.frames(slice(0, observed)), skeleton)
        bvh = f"{role}.bvh"
        write_bvh(args.out / bvh, Motion(skeleton.with_offsets(future.offsets.double().numpy()),
                                         future.root_translation.double().numpy(), rotations.numpy(),
                                         predictor.protocol.fps))
        document = agent_json(future, rotations, fit, role, source, predictor, start_s, skeleton, bvh)
        (args.out / f"{role}.json").write_text(json.dumps(document), encoding="utf-8")
    written = sorted(p.name for p in args.out.iterdir() if p.stem in roles)
    print(f"predicted {predictor.protocol.future} frames from {start_s:g} s: "
          + ", ".join(str(args.out / name) for name in written))
    return 0


def _first(state):
    """The first window of a batched state: (1, T, ...) -> (T, ...)."""
    from kinpred.skeleton.skeleton import AgentState

    rotations = None if state.local_rotations is None else state.local_rotations[0]
    return AgentState(state.positions[0], state.root_translation[0], rotations, state.offsets[0])
