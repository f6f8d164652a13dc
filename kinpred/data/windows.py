"""Windows of every agent (one or two) for training and evaluation, from a dataset folder with a manifest.

Each take is read once, resampled to the protocol rate, its joint positions computed by FK, and stored
(cached on disk, kinpred.data.cache); takes of position files are fitted first (kinpred.data.keypoint_dataset)
and keep only the frames every agent has, in runs that no window crosses. A :class:`WindowSet` keeps every
take's frames concatenated along time, once, and describes windows as (take, start) pairs;
:meth:`WindowSet.get` gathers a batch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from kinpred.data.cache import TakeCache
from kinpred.data.dataset import (DESCRIPTION_NAME, HHI_ASSIST, DatasetDescription, dataset_split, load_description,
                                  read_dataset_manifest)
from kinpred.data.index import MANIFEST_NAME
from kinpred.data.keypoint_dataset import cache_parameters, fitted_skeleton, read_position_take_arrays
from kinpred.data.manifest import Take, read_manifest
from kinpred.data.protocol import Protocol
from kinpred.data.resample import resample_take
from kinpred.data.splits import split_takes
from kinpred.errors import KinpredError
from kinpred.representations.frame import RigidTransform, relative_placement
from kinpred.skeleton.bvh import read_bvh, read_bvh_header
from kinpred.skeleton.fk import ForwardKinematics
from kinpred.skeleton.hhi import is_hhi_skeleton
from kinpred.skeleton.reroot import find_pelvis, reroot_at, subtree_from, z_up_to_y_up
from kinpred.skeleton.skeleton import AgentState, Skeleton

CACHE_DIR_NAME = ".kinpred_cache"
_FIELDS = ("root_translation", "local_rotations", "positions", "offsets")


def read_agent_arrays(path: Path, take, protocol: Protocol,
                      description: DatasetDescription) -> dict[str, np.ndarray]:
    """One agent's file of a take at the protocol rate, float32 (``parents`` and ``names`` of the tree too).

    The motion is read in the description's unit, re-rooted at its pelvis, turned to Y up, resampled from
    the take's rate; root_translation (T, 3), local_rotations (T, J, 3, 3), positions (T, J, 3) by FK
    (computed in float64), offsets (J, 3); T = protocol.frames_at_fps(take.frames, take.fps).
    """
    motion = read_bvh(path, description.unit)
    if description.builtin and not is_hhi_skeleton(motion.skeleton):
        raise KinpredError("not the 21-joint HHI-Assist skeleton", path=path)
    if motion.fps != take.fps or motion.num_frames < take.frames:
        raise KinpredError(f"the file has {motion.num_frames} frames at {motion.fps:g} fps; manifest.csv "
                           f"says {take.frames} at {take.fps:g}", path=path)
    try:
        motion = reroot_at(motion, find_pelvis(motion.skeleton, description.pelvis))
    except KinpredError as error:
        raise KinpredError(error.message, path=path) from None
    if description.up == "z":
        motion = z_up_to_y_up(motion)
    rotations, translation = resample_take(motion.local_rotations[:take.frames], motion.root_translation[:take.frames],
                                           take.fps, protocol.fps)
    rotations = torch.from_numpy(np.ascontiguousarray(rotations))
    translation = torch.from_numpy(np.ascontiguousarray(translation))
    offsets = torch.from_numpy(np.asarray(motion.skeleton.offsets, dtype=np.float64))
    fk = ForwardKinematics(motion.skeleton.parents)
    values = {"root_translation": translation, "local_rotations": rotations,
              "positions": fk.positions(rotations, offsets, translation), "offsets": offsets}
    arrays = {field: values[field].numpy().astype(np.float32) for field in _FIELDS}
    arrays["parents"] = np.array(motion.skeleton.parents, dtype=np.int64)
    arrays["names"] = np.array(motion.skeleton.names)
    return arrays


def loaded_skeleton(path: Path, description: DatasetDescription, names: tuple[str, ...] | None = None) -> Skeleton:
    """The skeleton of a file's header (names, channel orders, End Sites) restricted to the joints the loader
    keeps, ``names`` (default: from the pelvis down); offsets are the header's (replace them with the
    subject's). Position files: the description's skeleton, zero offsets."""
    if description.skeleton is not None:
        return fitted_skeleton(description)
    skeleton = read_bvh_header(path, description.unit)[0]
    if names is None:
        try:
            return subtree_from(skeleton, find_pelvis(skeleton, description.pelvis))
        except KinpredError as error:
            raise KinpredError(error.message, path=path) from None
    return skeleton if skeleton.names == tuple(names) else subtree_from(skeleton, skeleton.index(names[0]))


def read_take_arrays(root: Path, take, protocol: Protocol,
                     description: DatasetDescription) -> dict[str, np.ndarray]:
    """Every agent of a take at the protocol rate: ``<role>_<field>`` for each role (lower case, e.g. cg, cr)
    and field of :func:`read_agent_arrays`, plus ``parents`` and ``names`` (one tree per dataset)."""
    arrays: dict[str, np.ndarray] = {}
    for role, name in zip(description.roles, take.files):
        agent = read_agent_arrays(root / name, take, protocol, description)
        if "parents" in arrays and (agent["parents"].tolist() != arrays["parents"].tolist()
                                    or agent["names"].tolist() != arrays["names"].tolist()):
            raise KinpredError(f"take {take.name}: the agents' skeletons differ", path=root / name)
        arrays.update({f"{role.lower()}_{field}": agent[field] for field in _FIELDS})
        arrays["parents"], arrays["names"] = agent["parents"], agent["names"]
    return arrays


def _cached_take_arrays(root: Path, take, protocol: Protocol, cache: TakeCache,
                        description: DatasetDescription) -> dict[str, np.ndarray]:
    if description.skeleton is not None:
        (files, described), read = cache_parameters(root, take, description), read_position_take_arrays
    else:
        described = {} if description.builtin else {"unit": description.unit, "up": description.up,
                                                     "pelvis": description.pelvis}
        files, read = tuple(root / name for name in take.files), read_take_arrays
    key = cache.key(files, frames=take.frames, source_fps=take.fps, fps=protocol.fps, **described)
    arrays = cache.load(key)
    if arrays is None:
        arrays = read(root, take, protocol, description)
        cache.store(key, arrays)
    return arrays


def take_length(arrays: dict[str, np.ndarray], roles: tuple[str, ...]) -> int:
    """The frames of a take's cached arrays (its first agent's positions, (F, J, 3))."""
    return len(arrays[f"{roles[0].lower()}_positions"])


def take_segments(arrays: dict[str, np.ndarray], length: int) -> list[tuple[int, int]]:
    """The [start, stop) runs of a take's frames that windows may span: a position take's kept runs, else
    all ``length`` frames."""
    if "segments" not in arrays:
        return [(0, length)]
    return [(int(start), int(stop)) for start, stop in arrays["segments"]]


def _open_cache(root: Path, cache_dir: str | Path | None) -> TakeCache:
    return TakeCache(root / CACHE_DIR_NAME if cache_dir is None else cache_dir)


def dataset_description(root: Path) -> DatasetDescription:
    """The description of the dataset at ``root``: its ``dataset.toml``, else HHI-Assist's."""
    root = Path(root)
    return load_description(root / DESCRIPTION_NAME) if (root / DESCRIPTION_NAME).is_file() else HHI_ASSIST


def dataset_takes(root: Path, split: str | None = None) -> tuple[DatasetDescription, list]:
    """The description of the dataset at ``root`` (``dataset.toml``, else HHI-Assist) and its takes
    (of ``split``, or all), from ``manifest.csv``."""
    if not (root / MANIFEST_NAME).is_file():
        raise KinpredError(f"no {MANIFEST_NAME}; run `kinpred index {root}` first", path=root)
    description = dataset_description(root)
    if not description.builtin:
        takes = read_dataset_manifest(root / MANIFEST_NAME, description)
        return description, takes if split is None else dataset_split(takes, split, description)
    takes = read_manifest(root / MANIFEST_NAME)
    return HHI_ASSIST, takes if split is None else split_takes(takes, split)


@dataclass(frozen=True)
class StackedFrames:
    """One agent's frames of K takes, concatenated along time (N frames in all).

    root_translation (N, 3), local_rotations (N, J, 3, 3), positions (N, J, 3), offsets (K, J, 3) one per take;
    recorded (N, J, 3): for position files, the recorded positions (``positions`` being the fitted motion's),
    else None.
    """

    root_translation: torch.Tensor
    local_rotations: torch.Tensor
    positions: torch.Tensor
    offsets: torch.Tensor
    recorded: torch.Tensor | None = None


@dataclass(frozen=True)
class WindowSet:
    """Windows of a split: each is (take, start frame at the protocol rate) into the stacked frames.

    takes: the K takes; take_first_frame (K,): where each take's frames begin in the stacked frames;
    window_take (N,), window_start (N,): each window's take index and start frame; agents: each agent's
    frames, in the order of the description's roles; joint_names: the tree's joint names (pelvis first);
    channel_orders: each joint's Euler order in the files (as exported; a position dataset's: the fit's);
    description: the dataset's (roles, unit, up axis, pelvis), so that predictions read new files alike.
    """

    takes: list[Take]
    protocol: Protocol
    skeleton_parents: tuple[int, ...]
    take_first_frame: torch.Tensor
    window_take: torch.Tensor
    window_start: torch.Tensor
    agents: tuple[StackedFrames, ...]
    joint_names: tuple[str, ...]
    channel_orders: tuple[str, ...]
    description: DatasetDescription
    stranger_partners: bool = False

    @property
    def roles(self) -> tuple[str, ...]:
        return self.description.roles

    def skeleton(self, offsets: torch.Tensor) -> Skeleton:
        """The windows' skeleton with one subject's offsets (J, 3) (no End Sites: the windows keep none)."""
        return Skeleton(self.joint_names, self.skeleton_parents, offsets.detach().cpu().double().numpy(),
                        self.channel_orders)

    def __len__(self) -> int:
        return int(self.window_start.shape[0])

    def __repr__(self) -> str:
        return f"WindowSet({len(self)} windows of {len(self.takes)} takes, {self.protocol})"

    def to(self, device: torch.device) -> "WindowSet":
        """The same windows with every tensor on ``device`` (``get`` then gathers there, no host copy)."""
        move = lambda t: None if t is None else t.to(device)  # noqa: E731
        agents = tuple(StackedFrames(*(move(getattr(a, f.name)) for f in dataclasses.fields(a))) for a in self.agents)
        return dataclasses.replace(self, take_first_frame=move(self.take_first_frame),
                                   window_take=move(self.window_take), window_start=move(self.window_start),
                                   agents=agents)

    def _frames(self, indices) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int]]:
        """(take per window (B,), every frame of the windows (B * T,), (B, T)) of windows ``indices``."""
        indices = torch.as_tensor(indices, dtype=torch.long, device=self.window_start.device)
        take = self.window_take[indices]
        first = self.take_first_frame[take] + self.window_start[indices]
        frames = (first[:, None] + torch.arange(self.protocol.window, device=first.device)).reshape(-1)
        return take, frames, (len(indices), self.protocol.window)

    def with_stranger_partners(self) -> "WindowSet":
        """The same windows, but every agent after the first taken from the window half the set away
        (:meth:`stranger_windows`) and moved rigidly to stand relative to the first agent as it stood relative to
        its own at the last observed frame (:func:`kinpred.representations.frame.relative_placement`): a partner
        where partners stand whose motion tells nothing of this window's (a run's ``data.partners = "strangers"``:
        the same model with the partner's information taken away)."""
        if len(self.agents) < 2 or len(self) < 2:
            raise KinpredError(f"stranger partners need two agents and two windows; these windows have "
                               f"{len(self.agents)} agent(s) and {len(self)} window(s)")
        return dataclasses.replace(self, stranger_partners=True)

    def stranger_windows(self, indices: torch.Tensor) -> torch.Tensor:
        """(B,) the window whose partners stand in for those of each window ``indices`` (B,): the one half the set
        away, of another take wherever no take holds half the windows."""
        indices = torch.as_tensor(indices, dtype=torch.long, device=self.window_start.device)
        return (indices + len(self) // 2) % len(self)

    def get(self, indices: torch.Tensor) -> tuple[AgentState, ...]:
        """Windows ``indices`` (B,) (a LongTensor or a list) -> one state per agent (HHI-Assist: cg, cr), each
        positions (B, T, J, 3), root_translation (B, T, 3),
        local_rotations (B, T, J, 3, 3), offsets (B, J, 3); T = protocol.window, float32, world frame.
        With stranger partners (:meth:`with_stranger_partners`), the agents after the first are strangers."""
        states = self._own_states(indices)
        if not self.stranger_partners:
            return states
        strangers = self._own_states(self.stranger_windows(indices))
        placement = relative_placement(states[0], strangers[0], self.protocol.observed - 1)
        return (states[0], *(placement.apply(state) for state in strangers[1:]))

    def _own_states(self, indices: torch.Tensor, agents: int | None = None) -> tuple[AgentState, ...]:
        """:meth:`get`'s states with every agent of the window itself (only the first ``agents``, if given)."""
        take, frames, shape = self._frames(indices)

        def gather(stacked: torch.Tensor) -> torch.Tensor:  # index_select: about 2x faster than [frames]
            return stacked.index_select(0, frames).reshape(*shape, *stacked.shape[1:])

        return tuple(AgentState(gather(agent.positions), gather(agent.root_translation),
                                gather(agent.local_rotations), agent.offsets.index_select(0, take))
                     for agent in self.agents[:agents])

    def recorded(self, indices: torch.Tensor) -> tuple[torch.Tensor, ...] | None:
        """Windows ``indices`` (B,) -> each agent's recorded positions (B, T, J, 3), for datasets of position
        files (what predictions are scored against; with stranger partners, the strangers' moved as in
        :meth:`get`); None for the others (the recorded motion is ``get``'s)."""
        if any(agent.recorded is None for agent in self.agents):
            return None

        def positions(windows: torch.Tensor) -> tuple[torch.Tensor, ...]:
            _, frames, shape = self._frames(windows)
            return tuple(agent.recorded.index_select(0, frames).reshape(*shape, *agent.recorded.shape[1:])
                         for agent in self.agents)

        if not self.stranger_partners:
            return positions(indices)
        others = self.stranger_windows(indices)
        # only the first agents are gathered: the placement reads them alone
        move = relative_placement(self._own_states(indices, 1)[0], self._own_states(others, 1)[0],
                                  self.protocol.observed - 1)
        per_joint = RigidTransform(move.rotation[:, None, None], move.translation[:, None, None])
        return (positions(indices)[0], *(per_joint.apply_points(p) for p in positions(others)[1:]))


def _take_layout(root: Path, takes: list, protocol: Protocol, cache: TakeCache, description: DatasetDescription,
                 split: str, progress: bool) -> tuple[list[int], list[list[tuple[int, int]]]]:
    """Each take's frames at the protocol rate and its runs that windows may span. BVH takes: from the
    manifest; position takes: from their fitted arrays (fitted and cached here, once)."""
    if description.skeleton is None:
        lengths = [protocol.frames_at_fps(take.frames, take.fps) for take in takes]
        return lengths, [[(0, length)] for length in lengths]
    lengths, segments = [], []
    for take in tqdm(takes, desc=f"fitting {split} takes", unit="take", disable=not progress):
        arrays = _cached_take_arrays(root, take, protocol, cache, description)
        lengths.append(take_length(arrays, description.roles))
        segments.append(take_segments(arrays, lengths[-1]))
    return lengths, segments


def load_windows(root: str | Path, split: str, protocol: Protocol = Protocol(),
                 cache_dir: str | Path | None = None, progress: bool = True) -> WindowSet:
    """All windows of ``split`` of the indexed dataset at ``root`` (HHI-Assist: kinpred.data.splits; a
    described dataset: train, val or test of its ``dataset.toml``).

    Reads ``root/manifest.csv`` (run ``kinpred index`` first), then each take from the cache
    (default ``root/.kinpred_cache``) or from its files. Takes shorter than one window add no windows;
    position takes add windows only inside their kept runs of frames.
    """
    root = Path(root)
    description, takes = dataset_takes(root, split)
    if not takes:
        raise KinpredError(f"{MANIFEST_NAME} has no takes of split {split!r}", path=root)
    roles = tuple(role.lower() for role in description.roles)
    fields = _FIELDS if description.skeleton is None else (*_FIELDS, "recorded")
    stacked, tree = None, None
    cache = _open_cache(root, cache_dir)
    try:
        lengths, segments = _take_layout(root, takes, protocol, cache, description, split, progress)
        first = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        total = int(sum(lengths))
        for k, take in enumerate(tqdm(takes, desc=f"loading {split} takes", unit="take", disable=not progress)):
            arrays = _cached_take_arrays(root, take, protocol, cache, description)
            take_tree = (tuple(arrays["parents"].tolist()), tuple(arrays["names"].tolist()))
            if tree is None:
                tree, joints = take_tree, len(take_tree[0])
                # Filled in place, take by take: the full dataset is held once, never twice during concatenation.
                shapes = {"root_translation": (total, 3), "local_rotations": (total, joints, 3, 3),
                          "positions": (total, joints, 3), "offsets": (len(takes), joints, 3),
                          "recorded": (total, joints, 3)}
                stacked = {role: {field: torch.empty(shapes[field], dtype=torch.float32) for field in fields}
                           for role in roles}
            elif take_tree != tree:
                raise KinpredError(f"take {take.name} has another skeleton ({len(take_tree[0])} joints) than "
                                   f"{takes[0].name} ({len(tree[0])}); one dataset, one skeleton",
                                   path=root / take.files[0])
            frames = slice(int(first[k]), int(first[k]) + lengths[k])
            for role in roles:
                for field in fields:
                    target = stacked[role][field][k] if field == "offsets" else stacked[role][field][frames]
                    target.copy_(torch.from_numpy(arrays[f"{role}_{field}"]))
    finally:
        cache.save()
    starts = [(k, begin + start) for k, runs in enumerate(segments) for begin, stop in runs
              for start in protocol.window_starts(stop - begin)]
    window = torch.tensor(starts, dtype=torch.long).reshape(-1, 2)
    return WindowSet(takes, protocol, tree[0], torch.from_numpy(first).long(), window[:, 0].clone(),
                     window[:, 1].clone(), tuple(StackedFrames(**stacked[role]) for role in roles),
                     tree[1], channel_orders(root / takes[0].files[0], description, tree[1]), description)


def channel_orders(path: Path, description: DatasetDescription, names: tuple[str, ...]) -> tuple[str, ...]:
    """The Euler order of each of the joints ``names`` in the file at ``path`` (its header; a position
    dataset's: the fitted skeleton's)."""
    skeleton = loaded_skeleton(path, description, names)
    orders = dict(zip(skeleton.names, skeleton.channel_orders))
    return tuple(orders[name] for name in names)


def load_take_arrays(root: str | Path, take, protocol: Protocol = Protocol(),
                     cache_dir: str | Path | None = None) -> dict[str, np.ndarray]:
    """A whole take's arrays at the protocol rate (:func:`read_take_arrays`'s, or for position files
    kinpred.data.keypoint_dataset's), from the cache like :func:`load_windows`."""
    root = Path(root)
    description = dataset_description(root)
    cache = _open_cache(root, cache_dir)
    try:
        return _cached_take_arrays(root, take, protocol, cache, description)
    finally:
        cache.save()


def take_states(arrays: dict[str, np.ndarray], roles: tuple[str, ...]) -> tuple[AgentState, ...]:
    """One state per agent of a take's arrays (:func:`load_take_arrays`): positions (T, J, 3),
    root_translation (T, 3), local_rotations (T, J, 3, 3), offsets (J, 3)."""
    return tuple(AgentState(*(torch.from_numpy(arrays[f"{role.lower()}_{field}"])
                              for field in ("positions", "root_translation", "local_rotations", "offsets")))
                 for role in roles)


def load_take(root: str | Path, take, protocol: Protocol = Protocol(),
              cache_dir: str | Path | None = None) -> tuple[AgentState, ...]:
    """A whole take at the protocol rate, one state per agent (HHI-Assist: cg, cr), as :func:`take_states`,
    float32, world frame (position files: the fitted motion of the kept frames). Cached like
    :func:`load_windows`."""
    return take_states(load_take_arrays(root, take, protocol, cache_dir), dataset_description(Path(root)).roles)
