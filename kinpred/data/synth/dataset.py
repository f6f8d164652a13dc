"""Presets of the synthetic dataset and writing it in the HHI-Assist layout.

Layout: ``<out>/<CG>-<CR>/<CG>(CG)_<CR>(CR)_<Token>_Take <n> [<date>]_<owner>_50.bvh``, two files per take
(the owner's initials before ``_50`` say whose motion the file holds), plus ``<out>/manifest.csv``.

Which pairs perform which maneuver (Table I has 11-13 pairs per maneuver of tasks 1-2): the validation
and test pairs perform all six, and maneuver m is performed by (pairs of Table I - 4) train pairs taken as
a cyclic block of the train list starting at 3 m. Tasks 3 and 4 have their own pair each (invented
initials). The full preset spreads a maneuver's takes unevenly, as the real set's window counts imply
(44.8k / 3.5k / 8.7k windows, about 3k per pair, 57k of the about 81k its takes' durations give): the
validation and test pairs get SPLIT_SHARES of the takes, and UNLISTED_PAIRS, recorded but in no official
split, get theirs. Every take's random draws come from a generator seeded by (seed, pair, maneuver, take number),
and every subject's body from (seed, initials), so a take is the same whichever preset contains it.
"""

from __future__ import annotations

import datetime
import json
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from kinpred.choices import DEFAULT_COUPLING, PRESETS
from kinpred.data.dataset import MANIFEST_NAME
from kinpred.data.manifest import Take, write_manifest
from kinpred.data.splits import OFFICIAL_SPLITS
from kinpred.errors import KinpredError
from kinpred.skeleton.bvh import write_bvh
from kinpred.skeleton.hhi import HHI_FPS
from kinpred.skeleton.skeleton import Motion

from kinpred.data.synth import tasks
from kinpred.data.synth.anthropometry import Subject, sample_subject
from kinpred.data.synth.noise import with_mocap_noise
from kinpred.data.synth.poses import moved

GENERALIZATION_PAIR = "LT-NS"   # task 3 (lay-to-stand), invented initials
PRETRAIN_PAIR = "VK-DW"         # task 4 (unconstrained), invented initials
# Full preset: the share of each benchmark maneuver's takes per split (train: the rest), and two invented
# pairs in no official split that perform every benchmark maneuver there.
SPLIT_SHARES = {"val": 0.043, "test": 0.108, "unlisted": 0.2}
UNLISTED_PAIRS = ("MW-TK", "HS-AL")
# Written beside manifest.csv: how the dataset was generated (generator_settings).
SETTINGS_NAME = "synth.json"
# The generator's version, raised whenever the motion that a preset, seed and coupling give changes, so that an
# experiment folder does not reuse data (and runs trained on it) from an earlier generator. 1: the files of
# before (no version recorded); 2: the receiver's own clock at coupling < 1 (2026-12-18); 3: the receiver's
# upper body responding to the caregiver's visible trunk (below coupling 1 partly to the caregiver's motion of
# half a take away), its own motion smaller (2026-12-22).
GENERATOR_VERSION = 3


def generator_settings(preset: str, seed: int, coupling: float) -> dict:
    """What SETTINGS_NAME records of a generated dataset: generator, version, preset, seed, coupling."""
    return {"generator": "kinpred synth", "version": GENERATOR_VERSION, "preset": preset, "seed": seed,
            "coupling": coupling}


@dataclass(frozen=True)
class Maneuver:
    """One row of Table I: file-name token, task, manifest maneuver name, grip style, pairs, takes."""

    token: str
    task: int
    name: str
    style: str
    pairs: int
    takes: int


MANEUVERS: tuple[Maneuver, ...] = (
    Maneuver("ChairSideAssist", 1, "side_assist", "side", 11, 173),
    Maneuver("ChairLever", 1, "lever", "lever", 11, 160),
    Maneuver("ChairHug", 1, "front_assist", "hug", 11, 167),
    Maneuver("BedFullAssist", 2, "full_assist", "full", 12, 131),
    Maneuver("BedSideAssist", 2, "side_assist", "side", 12, 129),
    Maneuver("BedHug", 2, "front_assist", "hug", 13, 129),
    Maneuver("FloorFullAssist", 3, "full_assist", "axilla", 1, 10),
    Maneuver("Unconstrained", 4, "unconstrained", "none", 1, 9),
)
MANEUVER_BY_TOKEN = {m.token: m for m in MANEUVERS}


@dataclass(frozen=True)
class TakeSpec:
    """One take to generate: pair ``CG-CR``, maneuver and take number (1-based within pair and maneuver)."""

    pair: str
    maneuver: Maneuver
    number: int


def maneuver_pairs(maneuver: Maneuver) -> tuple[str, ...]:
    """The pairs that perform ``maneuver`` (the rule in the module docstring)."""
    if maneuver.task == 3:
        return (GENERALIZATION_PAIR,)
    if maneuver.task == 4:
        return (PRETRAIN_PAIR,)
    train = OFFICIAL_SPLITS["train"]
    index = MANEUVERS.index(maneuver)
    count = maneuver.pairs - len(OFFICIAL_SPLITS["val"]) - len(OFFICIAL_SPLITS["test"])
    block = tuple(train[(3 * index + k) % len(train)] for k in range(count))
    return block + OFFICIAL_SPLITS["val"] + OFFICIAL_SPLITS["test"]


def spread(takes: int, pairs: tuple[str, ...]) -> dict[str, int]:
    """``takes`` spread over ``pairs`` as evenly as possible (the first ones get one more)."""
    return {pair: takes // len(pairs) + (k < takes % len(pairs)) for k, pair in enumerate(pairs)}


def full_specs() -> list[TakeSpec]:
    """Table I's takes: tasks 3-4 on their pair; a benchmark maneuver's takes by SPLIT_SHARES over the
    validation, test and unlisted pairs, the rest over its train pairs, each group as evenly as possible."""
    specs = []
    for maneuver in MANEUVERS:
        pairs = maneuver_pairs(maneuver)
        if maneuver.task in (3, 4):
            counts = spread(maneuver.takes, pairs)
        else:
            groups = {name: OFFICIAL_SPLITS[name] for name in ("val", "test")} | {"unlisted": UNLISTED_PAIRS}
            counts = {}
            for name, group in groups.items():
                counts |= spread(round(SPLIT_SHARES[name] * maneuver.takes), group)
            train = tuple(pair for pair in pairs if pair in OFFICIAL_SPLITS["train"])
            counts |= spread(maneuver.takes - sum(counts.values()), train)
        specs += [TakeSpec(pair, maneuver, n) for pair, count in counts.items() for n in range(1, count + 1)]
    return specs


def preset_specs(preset: str) -> list[TakeSpec]:
    """The takes of ``preset``: "full" (Table I, 908 takes), "demo" (one take per pair and maneuver of
    tasks 1-2, three of task 3, two of task 4) or "tiny" (7 takes: train, val and test pairs, tasks 1-4)."""
    if preset == "full":
        return full_specs()
    if preset == "demo":
        counts = {3: 3, 4: 2}
        return [TakeSpec(pair, m, n) for m in MANEUVERS for pair in maneuver_pairs(m)
                for n in range(1, counts.get(m.task, 1) + 1)]
    if preset == "tiny":
        chosen = (("AA-RM", "ChairSideAssist"), ("RM-ED", "BedFullAssist"), ("SC-PH", "ChairHug"),
                  ("GR-JW", "ChairLever"), ("GR-JW", "BedHug"), (GENERALIZATION_PAIR, "FloorFullAssist"),
                  (PRETRAIN_PAIR, "Unconstrained"))
        return [TakeSpec(pair, MANEUVER_BY_TOKEN[token], 1) for pair, token in chosen]
    raise KinpredError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")


def take_rng(seed: int, spec: TakeSpec) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(spec.pair.encode()), MANEUVERS.index(spec.maneuver), spec.number])


def session_date(seed: int, pair: str) -> str:
    """The recording date of a pair (one session per pair), between June and December 2023."""
    days = int(np.random.default_rng([seed, zlib.crc32(pair.encode()), 99]).integers(0, 200))
    return (datetime.date(2023, 6, 1) + datetime.timedelta(days=days)).isoformat()


def take_file_names(spec: TakeSpec, date: str) -> tuple[str, str]:
    """(caregiver file, receiver file) names of a take, in the HHI-Assist pattern."""
    cg, cr = spec.pair.split("-")
    stem = f"{cg}(CG)_{cr}(CR)_{spec.maneuver.token}_Take {spec.number} [{date}]"
    return f"{stem}_{cg}_50.bvh", f"{stem}_{cr}_50.bvh"


def take_liveliness(rng: np.random.Generator, base: tasks.Liveliness) -> tasks.Liveliness:
    """Per-take variety of the movement amplitudes around ``base`` (about +-25%)."""
    scale = lambda: float(rng.lognormal(0.0, 0.25))  # noqa: E731
    return replace(base, spine_deg=base.spine_deg * scale(), head_deg=base.head_deg * scale(),
                   sway_m=base.sway_m * scale(), free_hand_m=base.free_hand_m * scale(),
                   maneuver=base.maneuver * float(rng.uniform(0.8, 1.2)))


def generate_take(spec: TakeSpec, cg: Subject, cr: Subject, seed: int = 0, fps: float = HHI_FPS,
                  coupling: float = DEFAULT_COUPLING) -> tuple[Motion, Motion]:
    """The (caregiver, receiver) motions of one take, at a random heading and place, with mocap noise.

    coupling (>= 0): how strongly and promptly each agent responds to the partner (:mod:`tasks`); the
    take's random draws do not depend on it, so takes at two couplings differ only by the responses.
    """
    rng = take_rng(seed, spec)
    live = (take_liveliness(rng, tasks.CAREGIVER), take_liveliness(rng, tasks.RECEIVER))
    family: dict[int, Callable] = {
        1: lambda: tasks.sit_to_stand(cg, cr, spec.maneuver.style, rng, fps, live, coupling),
        2: lambda: tasks.lay_to_sit(cg, cr, spec.maneuver.style, rng, fps, live, coupling),
        3: lambda: tasks.lay_to_stand(cg, cr, rng, fps, live, coupling),
        4: lambda: tasks.unconstrained(cg, cr, rng, fps, live, coupling),
    }
    cg_pose, cr_pose = family[spec.maneuver.task]()
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    shift = np.array([rng.uniform(-1.5, 1.5), 0.0, rng.uniform(-1.5, 1.5)])
    return tuple(with_mocap_noise(moved(pose.motion(fps), yaw, shift), rng) for pose in (cg_pose, cr_pose))


@contextmanager
def single_torch_thread() -> Iterator[None]:
    """Run torch single-threaded inside the block, restoring the caller's setting after.

    The generator's FK and rotation conversions are many small tensor operations; intra-op threads only
    add overhead there (measured 10x slower FK with 2 threads on a loaded 2-core machine).
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def generate_dataset(out_dir: str | Path, preset: str, seed: int = 0, progress: bool = True,
                     coupling: float = DEFAULT_COUPLING) -> list[Take]:
    """Write the ``preset`` dataset under ``out_dir`` (BVH files, manifest.csv and SETTINGS_NAME with the
    preset, seed and ``coupling``); return its takes."""
    if not coupling >= 0.0:
        raise KinpredError(f"coupling must be >= 0, got {coupling}")
    specs = preset_specs(preset)
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise KinpredError(f"cannot create the output folder: {error.strerror}", path=out_dir) from None
    subjects: dict[str, Subject] = {}
    with single_torch_thread():
        takes = [write_take(out_dir, spec, subjects, seed, coupling)
                 for spec in tqdm(specs, desc=f"synth {preset}", unit="take", disable=not progress)]
    write_manifest(out_dir / MANIFEST_NAME, takes)
    settings = generator_settings(preset, seed, coupling)
    (out_dir / SETTINGS_NAME).write_text(json.dumps(settings, indent=1) + "\n")
    return takes


def read_settings(data_dir: str | Path) -> dict | None:
    """The generator's settings of a synthetic dataset (SETTINGS_NAME), None for other data."""
    path = Path(data_dir) / SETTINGS_NAME
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise KinpredError(f"not valid JSON: {error}", path=path) from None


def claim_dataset(data_dir: str | Path, preset: str, seed: int, coupling: float = DEFAULT_COUPLING,
                  progress: bool = True, runs: Path | None = None) -> Path:
    """The ``preset`` dataset at ``data_dir``, generated now unless it is already there. A folder generated with
    other settings or by another generator version, or holding a dataset kinpred synth did not write, is an
    error naming what differs: runs beside it were trained on it (the demo, the interaction experiment). With
    ``runs`` (the folder of runs trained on this data), runs whose data are missing are an error too: they would
    be reused on data they were not trained on."""
    data_dir = Path(data_dir)
    wanted, found = generator_settings(preset, seed, coupling), read_settings(data_dir)
    if found is None and runs is not None and runs.is_dir():
        raise KinpredError(f"holds runs but not their data ({data_dir / SETTINGS_NAME} is missing); choose "
                           "another --out or remove the folder", path=runs.parent)
    if found is None and (data_dir / MANIFEST_NAME).is_file():
        raise KinpredError(f"holds a dataset without {SETTINGS_NAME} (not generated by this kinpred synth); "
                           "choose another --out or remove the folder", path=data_dir)
    if found is None:
        generate_dataset(data_dir, preset, seed=seed, progress=progress, coupling=coupling)
    elif found != wanted:
        differ = ", ".join(f"{key} {found.get(key)!r} (wanted {value!r})" for key, value in wanted.items()
                           if found.get(key) != value)
        raise KinpredError(f"holds data generated otherwise: {differ}; the runs beside it were trained on it, so "
                           "choose another --out or remove the folder", path=data_dir / SETTINGS_NAME)
    return data_dir


def write_take(out_dir: Path, spec: TakeSpec, subjects: dict[str, Subject], seed: int,
               coupling: float = DEFAULT_COUPLING) -> Take:
    """Generate one take and write its two BVH files; ``subjects`` caches bodies by initials."""
    initials = spec.pair.split("-")
    for person in initials:
        if person not in subjects:
            subjects[person] = sample_subject(person, seed)
    motions = generate_take(spec, subjects[initials[0]], subjects[initials[1]], seed, coupling=coupling)
    date = session_date(seed, spec.pair)
    names = take_file_names(spec, date)
    (out_dir / spec.pair).mkdir(exist_ok=True)
    for motion, name in zip(motions, names):
        write_bvh(out_dir / spec.pair / name, motion)
    return Take(spec.maneuver.task, spec.maneuver.name, spec.pair, f"{spec.maneuver.token}_Take {spec.number} [{date}]",
                f"{spec.pair}/{names[0]}", f"{spec.pair}/{names[1]}", motions[0].num_frames, HHI_FPS)
