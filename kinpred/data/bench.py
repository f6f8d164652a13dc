"""``kinpred bench windows DIR``: how fast a split loads (from BVH, from the cache) and batches are gathered."""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from kinpred.data.protocol import Protocol
from kinpred.data.windows import load_windows
from kinpred.errors import KinpredError


@dataclass(frozen=True)
class WindowBenchResult:
    split: str
    takes: int
    frames: int              # at the protocol rate, both agents counted once
    windows: int
    memory_mb: float         # tensors of the WindowSet
    build_s: float           # load with an empty cache: parse BVH, resample, FK, write the cache
    cached_s: float          # load again from that cache
    batch_size: int
    get_windows_per_s: float


def bench_windows(root: str | Path, split: str = "train", protocol: Protocol = Protocol(), batch_size: int = 256,
                  batches: int = 20, progress: bool = True) -> WindowBenchResult:
    """Time :func:`load_windows` on ``root`` with a fresh temporary cache, then from it, then ``get`` batches."""
    if batch_size < 1 or batches < 1:
        raise KinpredError("batch size and batches must be positive")
    with tempfile.TemporaryDirectory(prefix="kinpred-bench-cache-") as cache_dir:
        start = time.perf_counter()
        load_windows(root, split, protocol, cache_dir=cache_dir, progress=progress)
        build_s = time.perf_counter() - start
        start = time.perf_counter()
        windows = load_windows(root, split, protocol, cache_dir=cache_dir, progress=False)
        cached_s = time.perf_counter() - start
    generator = torch.Generator().manual_seed(0)
    indices = [torch.randint(len(windows), (batch_size,), generator=generator) for _ in range(batches)]
    start = time.perf_counter()
    for batch in indices:
        windows.get(batch)
    get_s = time.perf_counter() - start
    tensors = [getattr(agent, name) for agent in windows.agents for name in agent.__dataclass_fields__]
    memory = sum(t.element_size() * t.nelement() for t in tensors if t is not None)
    return WindowBenchResult(split, len(windows.takes), int(windows.agents[0].positions.shape[0]), len(windows),
                             memory / 2**20, build_s, cached_s, batch_size, batch_size * batches / get_s)
