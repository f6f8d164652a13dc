"""Predict one window of a dataset take with a run and export both agents (what ``kinpred export --run`` does)."""

from __future__ import annotations

from pathlib import Path

import torch

from kinpred.errors import KinpredError
from kinpred.export.prediction import AgentExport, AgentInfo, ExportConfig, export_prediction
from kinpred.skeleton.skeleton import AgentState


def find_take(takes: list, name: str, data_dir: str | Path):
    """The take called ``name`` among ``takes`` (HHI-Assist: also ``PAIR/NAME``); KinpredError if none or
    several."""
    exact = [t for t in takes if t.name == name]
    if len(exact) == 1:
        return exact[0]
    _, _, take_name = name.rpartition("/")
    found = [t for t in takes if t.take == take_name]
    if len(found) == 1:
        return found[0]
    if not found:
        close = ", ".join(sorted({t.name for t in takes if take_name.lower() in t.take.lower()})[:5])
        raise KinpredError(f"no take {name!r}" + (f" (similar: {close})" if close else ""), path=data_dir)
    raise KinpredError(f"take {name!r} is in several groups ({', '.join(t.name for t in found)}); "
                       "write one of those names", path=data_dir)


def _batched(state: AgentState) -> AgentState:
    """(T, ...) -> (1, T, ...)."""
    return state.map_tensors(lambda t: t[None])


def _unbatched(state: AgentState) -> AgentState:
    """(1, F, ...) -> (F, ...)."""
    return state.map_tensors(lambda t: t[0])


def export_take_prediction(run, data_dir: str | Path, take, out_dir: str | Path, at: float | None = None,
                           config: ExportConfig = ExportConfig()) -> list[AgentExport]:
    """Predict the second after ``at`` seconds (default: mid-take) of ``take`` from the one before it with
    ``run`` (a :class:`kinpred.training.Run`) and export every agent into ``out_dir``. A take of position
    files counts its kept frames only (kinpred.data.keypoint_dataset), and its default is the middle of its
    longest run of them; the observed second must lie in one run."""
    from kinpred.data.protocol import Protocol
    from kinpred.data.windows import dataset_description, load_take_arrays, take_segments, take_states

    data_dir = Path(data_dir)
    p = run.protocol
    protocol = Protocol(take.fps, p.fps, p.observed, p.future, p.stride)
    arrays = load_take_arrays(data_dir, take, protocol)
    states = take_states(arrays, dataset_description(data_dir).roles)
    frames = states[0].positions.shape[0]
    runs = take_segments(arrays, frames)
    longest = max(runs, key=lambda run_: run_[1] - run_[0]) if runs else (0, 0)
    end = (longest[0] + longest[1]) // 2 if at is None else round(at * protocol.fps)
    if not protocol.observed <= end <= frames:
        raise KinpredError(f"the prediction time must be between {protocol.observed / protocol.fps:g} s and "
                           f"{frames / protocol.fps:g} s for take {take.take!r}, got {end / protocol.fps:g} s")
    if not any(start <= end - protocol.observed and end <= stop for start, stop in runs):
        raise KinpredError(f"take {take.take!r}: the second before {end / protocol.fps:g} s spans a gap of the "
                           f"recording; its runs of kept frames: "
                           + ", ".join(f"{a / protocol.fps:g}-{b / protocol.fps:g} s" for a, b in runs))
    # The model reads only the observed frames; future frames past the take's end repeat its last one.
    window = torch.clamp(torch.arange(end - protocol.observed, end + protocol.future), max=frames - 1)
    observed = [state.frames(slice(end - protocol.observed, end)) for state in states]
    futures = [_unbatched(state) for state in run.predict(*(_batched(state.frames(window)) for state in states))]
    return export_take_window(run, data_dir, take, observed, futures, (end - protocol.observed) / protocol.fps,
                              out_dir, config)


def export_take_window(run, data_dir: str | Path, take, observed, predicted, start_s: float,
                       out_dir: str | Path, config: ExportConfig = ExportConfig()) -> list[AgentExport]:
    """Export the agents' observed states (T_o, ...) and predicted states (T_f, ...) of ``take`` by ``run``
    (HHI-Assist: cg, cr).

    Each agent's skeleton is its BVH file's (names, channel orders, end sites; the joints the loader keeps)
    with the subject's offsets as loaded; ``start_s`` is the time of the first observed frame in the take.
    """
    from kinpred.data.windows import dataset_description, loaded_skeleton

    data_dir = Path(data_dir)
    description = dataset_description(data_dir)
    roles = [role.lower() for role in description.roles]
    skeletons, infos = [], []
    for role, subject, state, file in zip(roles, take.subjects(description.roles), observed, take.files):
        skeleton = loaded_skeleton(data_dir / file, description, run.joint_names)
        skeletons.append(skeleton.with_offsets(state.offsets.double().numpy()))
        infos.append(AgentInfo(subject, role, run.name, run.representation, run.protocol.fps, start_s,
                               take.name.replace("/", "_")))
    return export_prediction(observed, predicted, skeletons, infos, out_dir, config)
