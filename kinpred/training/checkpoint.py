"""Checkpoints written atomically, the random-number states a resumed run needs, and the run-folder lock.

A checkpoint is one ``torch.save`` dict of tensors and plain values only (so it loads with
``weights_only=True``): a crash or a kill while writing leaves the previous file untouched, because the
new one is written to a temporary file in the same folder, fsynced, moved over the old one with
``os.replace``, and the folder is fsynced so that the rename itself survives a power cut. Temporary files
a killed writer left behind are removed by :func:`remove_stale_temporaries`.

Checkpoints are loaded onto the CPU (``map_location="cpu"``): RNG states must stay CPU tensors, and
``load_state_dict`` copies weights and optimizer state onto the model's device anyway.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import os
import random
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

from kinpred import __version__
from kinpred.errors import KinpredError

CHECKPOINT_NAME = "checkpoint.pt"
# Version of the checkpoint's layout: 2 added the log rows and one RNG state per process.
CHECKPOINT_FORMAT = 2
READABLE_FORMATS = (1, 2)
# Crash-test hook: a process whose KINPRED_PAUSE_AT names a point it reaches writes that name to the file
# KINPRED_PAUSE_FILE and waits there, so that a test can SIGKILL it at exactly that point.
PAUSE_AT, PAUSE_FILE = "KINPRED_PAUSE_AT", "KINPRED_PAUSE_FILE"


def pause_point(name: str) -> None:
    """Wait forever at ``name`` if KINPRED_PAUSE_AT asks for it (crash tests); otherwise do nothing."""
    if os.environ.get(PAUSE_AT) != name:
        return
    Path(os.environ[PAUSE_FILE]).write_text(name)
    while True:
        time.sleep(60)


def save_checkpoint(path: str | Path, state: dict) -> Path:
    """Write ``state`` to ``path`` atomically (tmp file + fsync + os.replace)."""
    path = Path(path)
    handle, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as file:
            torch.save(state, file)
            file.flush()
            os.fsync(file.fileno())
        pause_point(f"checkpoint {state.get('epoch')} written")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_directory(path.parent)
    return path


def fsync_directory(folder: str | Path) -> None:
    """Flush a folder's entries (a rename into it) to disk."""
    handle = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Delete the temporary files that writers of ``path`` killed mid-write left behind; returns them.
    Call it only while holding the folder's :func:`run_folder_lock` (no live writer then)."""
    path = Path(path)
    stale = sorted(path.parent.glob(f"{path.name}.*.tmp"))
    for tmp in stale:
        tmp.unlink(missing_ok=True)
    return stale


@contextlib.contextmanager
def run_folder_lock(folder: str | Path) -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` (created if needed) while the block runs; KinpredError if another
    process holds it. An flock on the folder itself: the kernel drops it when its holder dies, even by SIGKILL,
    so a killed run never leaves it stuck, and no lock file is left behind."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    handle = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise KinpredError("another kinpred train is using this run folder; wait for it to end, or "
                               "choose another --out", path=folder) from None
        yield
    finally:
        os.close(handle)  # releases the lock


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """The dict written by :func:`save_checkpoint`; a missing or unreadable file raises KinpredError."""
    path = Path(path)
    if not path.is_file():
        raise KinpredError("no checkpoint here", path=path)
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as error:  # torch raises many types for a truncated or foreign file
        raise KinpredError(f"not a readable kinpred checkpoint ({type(error).__name__}: {error})",
                           path=path) from None


def load_run_checkpoint(path: str | Path) -> dict:
    """A run's checkpoint (written by kinpred train), on the CPU; KinpredError naming the file for a foreign
    file, or one of a kinpred version whose checkpoint format this one cannot read."""
    state = load_checkpoint(path, map_location="cpu")
    if not isinstance(state, dict) or "format" not in state or "config_toml" not in state:
        raise KinpredError("not a kinpred run checkpoint (no format or config_toml entry)", path=path)
    if state["format"] not in READABLE_FORMATS:
        written_by = state.get("kinpred_version", "another version")
        raise KinpredError(f"checkpoint format {state['format']} (written by kinpred {written_by}); this kinpred "
                           f"{__version__} reads formats {', '.join(map(str, READABLE_FORMATS))}", path=path)
    return state


def rng_states() -> dict:
    """The global torch (CPU and CUDA), numpy and python RNG states, as checkpointable values."""
    kind, keys, position, has_gauss, cached = np.random.get_state()
    version, python_state, gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)), "position": int(position),
                  "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "python": {"version": version, "state": list(python_state), "gauss": gauss},
    }


def set_rng_states(states: dict) -> None:
    """Restore what :func:`rng_states` returned."""
    torch.set_rng_state(states["torch"].cpu())
    if states["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in states["cuda"]])
    state = states["numpy"]
    np.random.set_state((state["kind"], state["keys"].numpy().astype(np.uint32), state["position"],
                         state["has_gauss"], state["cached_gaussian"]))
    state = states["python"]
    random.setstate((state["version"], tuple(state["state"]), state["gauss"]))


def seed_everything(seed: int) -> None:
    """Seed torch (all devices), numpy and python's ``random``."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def rng_state_of_rank(saved: dict | list, rank: int, world_size: int, path: str | Path) -> dict:
    """This process's RNG states from a checkpoint's ``rng`` entry: one state per rank (format 2), or one
    state for every rank (format 1). KinpredError when the number of processes changed."""
    if isinstance(saved, dict):
        return saved
    if len(saved) != world_size:
        raise KinpredError(f"this run was trained by {len(saved)} process(es); resume it with as many "
                           f"(torchrun --nproc_per_node {len(saved)}), not {world_size}", path=path)
    return saved[rank]


def restore_log(path: str | Path, rows: list[dict]) -> None:
    """Rewrite the CSV log ``path`` to exactly ``rows`` (the checkpoint's), atomically: a resumed run's log
    then has one row per checkpointed epoch, whether the kill came before or after the log was appended."""
    path = Path(path)
    handle, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    with os.fdopen(handle, "w", newline="") as file:
        if rows:
            writer = csv.DictWriter(file, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        file.flush()
        os.fsync(file.fileno())
    os.replace(tmp, path)
    fsync_directory(path.parent)


def read_log(path: str | Path, epochs: int | None = None) -> list[dict]:
    """The rows of the CSV log ``path`` up to epoch ``epochs`` (for checkpoints of format 1, which hold none),
    every row with None."""
    path = Path(path)
    if not path.is_file():
        return []
    with path.open(newline="") as file:
        return [row for row in csv.DictReader(file) if epochs is None or int(row["epoch"]) <= epochs]
