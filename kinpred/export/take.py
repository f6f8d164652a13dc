"""Predict one window of a dataset take with a run and export both agents (what ``kinpred export --run`` does)."""

from __future__ import annotations

from pathlib import Path

import torch

from kinpred.errors import KinpredError
from kinpred.export.prediction import AgentExport, AgentInfo, ExportConfig, export_prediction
from kinpred.skeleton.skeleton import AgentState


def find_take(takes: list, name: str, data_dir: str | Path):
    """The take called ``name`` (or ``PAIR/NAME``) among ``takes``; KinpredError if none or several."""
    pair, _, take_name = name.rpartition("/")
    found = [t for t in takes if t.take == take_name and (not pair or t.pair == pair)]
    if len(found) == 1:
        return found[0]
    if not found:
        close = ", ".join(sorted({f"{t.pair}/{t.take}" for t in takes if take_name.lower() in t.take.lower()})[:5])
        raise KinpredError(f"no take {name!r}" + (f" (similar: {close})" if close else ""), path=data_dir)
    raise KinpredError(f"take {name!r} is in several pairs ({', '.join(t.pair for t in found)}); "
                       "write PAIR/TAKE", path=data_dir)


def _batched(state: AgentState) -> AgentState:
    """(T, ...) -> (1, T, ...)."""
    return state.map_tensors(lambda t: t[None])


def _unbatched(state: AgentState) -> AgentState:
    """(1, F, ...) -> (F, ...)."""
    return state.map_tensors(lambda t: t[0])


def export_take_prediction(run, data_dir: str | Path, take, out_dir: str | Path, at: float | None = None,
                           config: ExportConfig = ExportConfig()) -> list[AgentExport]:
    """Predict the second after ``at`` seconds (default: mid-take) of ``take`` from the one before it with
    ``run`` (a :class:`kinpred.training.Run`) and export both agents into ``out_dir``."""
    from kinpred.data import load_take
    from kinpred.data.protocol import Protocol

    data_dir = Path(data_dir)
    p = run.protocol
    protocol = Protocol(take.fps, p.fps, p.observed, p.future, p.stride)
    cg, cr = load_take(data_dir, take, protocol)
    frames = cg.positions.shape[0]
    end = frames // 2 if at is None else round(at * protocol.fps)
    if not protocol.observed <= end <= frames:
        raise KinpredError(f"the prediction time must be between {protocol.observed / protocol.fps:g} s and "
                           f"{frames / protocol.fps:g} s for take {take.take!r}, got {end / protocol.fps:g} s")
    # The model reads only the observed frames; future frames past the take's end repeat its last one.
    window = torch.clamp(torch.arange(end - protocol.observed, end + protocol.future), max=frames - 1)
    observed = [state.frames(slice(end - protocol.observed, end)) for state in (cg, cr)]
    futures = [_unbatched(state) for state in run.predict(*(_batched(state.frames(window)) for state in (cg, cr)))]
    return export_take_window(run, data_dir, take, observed, futures, (end - protocol.observed) / protocol.fps,
                              out_dir, config)


def export_take_window(run, data_dir: str | Path, take, observed, predicted, start_s: float,
                       out_dir: str | Path, config: ExportConfig = ExportConfig()) -> list[AgentExport]:
    """Export (cg, cr) observed states (T_o, ...) and predicted states (T_f, ...) of ``take`` by ``run``.

    Each agent's skeleton is its BVH file's (names, channel orders, end sites) with the subject's offsets
    as loaded; ``start_s`` is the time of the first observed frame in the take.
    """
    from kinpred.skeleton.bvh import read_bvh_header

    data_dir = Path(data_dir)
    subjects = take.pair.split("-") if take.pair.count("-") == 1 else [take.pair + "-cg", take.pair + "-cr"]
    skeletons, infos = [], []
    for role, subject, state, file in zip(("cg", "cr"), subjects, observed, (take.cg_file, take.cr_file)):
        skeletons.append(read_bvh_header(data_dir / file)[0].with_offsets(state.offsets.double().numpy()))
        infos.append(AgentInfo(subject, role, run.name, run.representation, run.protocol.fps, start_s,
                               f"{take.pair}_{take.take}"))
    return export_prediction(observed, predicted, skeletons, infos, out_dir, config)
