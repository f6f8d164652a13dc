"""The windowing protocol: resample to the protocol rate, then cut windows of observed + future frames."""

from __future__ import annotations

from dataclasses import dataclass

from kinpred.errors import KinpredError


@dataclass(frozen=True)
class Protocol:
    """How takes become windows.

    source_fps: the recordings' frame rate (HHI-Assist: 120 Hz).
    fps: the protocol rate; every ``step = source_fps / fps``-th frame is kept (must be an integer).
    observed, future: frames of a window that are observed and predicted, at ``fps``.
    stride: frames between the starts of consecutive windows, at ``fps``.
    """

    source_fps: float = 120.0
    fps: float = 24.0
    observed: int = 24
    future: int = 24
    stride: int = 3

    def __post_init__(self) -> None:
        if not (self.source_fps > 0 and self.fps > 0):
            raise KinpredError(f"protocol: frame rates must be positive, got source_fps={self.source_fps}, "
                               f"fps={self.fps}")
        ratio = self.source_fps / self.fps
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise KinpredError(f"protocol: source_fps / fps = {self.source_fps} / {self.fps} must be a whole "
                               "number (frames are dropped, not interpolated)")
        for name in ("observed", "future", "stride"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise KinpredError(f"protocol: {name} must be a positive whole number of frames, got {value!r}")

    @property
    def window(self) -> int:
        """Frames per window, observed + future."""
        return self.observed + self.future

    @property
    def step(self) -> int:
        """Source frames per protocol frame (5 for 120 -> 24 fps)."""
        return round(self.source_fps / self.fps)

    def frames_at_fps(self, source_frames: int) -> int:
        """Frames a take of ``source_frames`` keeps at the protocol rate (source frames 0, step, 2 step, ...)."""
        return (source_frames - 1) // self.step + 1 if source_frames > 0 else 0

    def window_starts(self, num_frames_at_fps: int) -> list[int]:
        """Start frames 0, stride, 2 stride, ... of every window that fits in a take of that many frames."""
        return list(range(0, num_frames_at_fps - self.window + 1, self.stride))


def official_window_count(num_frames_at_fps: int) -> int:
    """Windows per take in the official HHI-Assist code, (T // 24 - 2) * 8 + 1 (its 24 + 24 frames, stride 3).

    For comparison only: it drops the last (T mod 24) // 3 windows that :meth:`Protocol.window_starts` keeps.
    """
    return max((num_frames_at_fps // 24 - 2) * 8 + 1, 0)
