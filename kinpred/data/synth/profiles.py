"""Smooth time profiles, the building blocks of every phase of a take (vectorized over frames)."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import lfilter


def smoothstep(x: np.ndarray) -> np.ndarray:
    """Quintic 0 -> 1 step on [0, 1] with zero velocity and acceleration at both ends; clipped outside."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def ramp(times: np.ndarray, start: float, duration: float) -> np.ndarray:
    """(F,) smooth 0 -> 1 transition that begins at ``start`` seconds and lasts ``duration`` seconds."""
    return smoothstep((times - start) / max(duration, 1e-6))


def lerp(a, b, weight: np.ndarray) -> np.ndarray:
    """(F, ...) a + weight (b - a) for a per-frame ``weight`` (F,).

    a and b are either per-frame values (F, ...) or constants (...) shared by all frames.
    """
    weight = np.asarray(weight)
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    value_ndim = max(x.ndim - (x.ndim > 0 and x.shape[0] == len(weight)) for x in (a, b))
    return a + weight.reshape(weight.shape + (1,) * value_ndim) * (b - a)


def smooth_noise(rng: np.random.Generator, frames: int, fps: float, shape: tuple[int, ...],
                 timescale_s: float) -> np.ndarray:
    """(frames, *shape) stationary Gaussian process with unit std and correlation time ``timescale_s``.

    White noise low-passed by a Gaussian kernel of std ``timescale_s``; divided by the kernel's L2 norm
    so the output has unit variance whatever the timescale.
    """
    sigma = max(timescale_s * fps, 1e-3)
    pad = int(4 * sigma)
    white = rng.standard_normal((frames + 2 * pad,) + tuple(shape))
    smooth = gaussian_filter1d(white, sigma, axis=0, mode="reflect")[pad:pad + frames]
    return smooth * np.sqrt(2.0 * np.sqrt(np.pi) * sigma)


def delayed(signal: np.ndarray, fps: float, delay_s: float) -> np.ndarray:
    """(F, ...) ``signal`` (F, ...) ``delay_s`` later, its first value held until then."""
    shift = min(int(round(delay_s * fps)), len(signal))
    return np.concatenate([np.repeat(signal[:1], shift, axis=0), signal[:len(signal) - shift]])


def first_order_lag(signal: np.ndarray, fps: float, time_constant_s: float) -> np.ndarray:
    """(F, ...) ``signal`` (F, ...) through a causal first-order lag of ``time_constant_s``, starting at rest at
    its first value."""
    alpha = 1.0 - np.exp(-1.0 / max(time_constant_s * fps, 1e-6))
    follow = lfilter([alpha], [1.0, alpha - 1.0], signal - signal[:1], axis=0)
    return follow + signal[:1]


def high_passed(signal: np.ndarray, fps: float, window_s: float) -> np.ndarray:
    """(F, ...) ``signal`` (F, ...) minus its mean over the trailing ``window_s`` (fewer frames at the start):
    causal, the slow drift removed."""
    window = max(int(round(window_s * fps)), 1)
    sums = np.concatenate([np.zeros_like(signal[:1]), np.cumsum(signal, axis=0)])
    end = np.arange(1, len(signal) + 1)
    start = np.maximum(end - window, 0)
    counts = (end - start).reshape((-1,) + (1,) * (signal.ndim - 1))
    return signal - (sums[end] - sums[start]) / counts


def delayed_follow(drive: np.ndarray, fps: float, delay_s: float, time_constant_s: float) -> np.ndarray:
    """(F,) a follower's progress: ``drive`` (F,) delayed by ``delay_s`` then first-order lagged.

    Causal: the output stays at drive[0] until ``delay_s`` after the drive first changes, which is
    how the receiver reacts to the caregiver's pull.
    """
    return first_order_lag(delayed(drive, fps, delay_s), fps, time_constant_s)
