"""How much the partner's past tells about an agent's future: a linear probe of a generated dataset.

For each agent a ridge regression predicts its future pelvis-relative pose change (the 24 future frames,
what pelvis-aligned MPJPE scores) from a few observed frames (PROBE_FRAMES before the last observed one):

- ``own``: the agent's own past, in its canonical frame at the last observed frame (heading from its
  hips, the floor point under its pelvis at the origin): its pelvis-relative joints and its pelvis path;
- ``own+partner``: plus the partner's PARTNER_JOINTS (pelvis, trunk, head, hands) in the *agent's*
  canonical frame, i.e. where the partner stands and how it moves relative to the agent, the essence of
  assistance (all 21 partner joints overfit: on the demo preset they made the test error 6-17% worse),
  times how upright the agent is at its last observed frame (:func:`uprightness`: a lying agent's trunk
  does not follow its partner, and one linear map cannot switch a response off without it);
- ``own+delayed partner``: the partner seen ``delay_frames`` (0.5 s) longer, as the paper's delayed
  coupling: the partner's features also at PARTNER_FRAMES before its last visible frame;
- ``own+partner future``: an oracle, the partner's joints also at FUTURE_FRAMES of the agent's future: the most
  a linear map of the partner's joints can tell (a ceiling for the two probes above, not a predictor).

Fitted on the train split, scored on the test split, each probe's penalties chosen on the validation split
(banded ridge: the agent's own features one ridge from RIDGES, each block of the partner's 1, 10 or 100 times it,
PARTNER_FACTORS, so features that carry nothing are damped without damping the agent's own past with them):
MPJPE (mm) averaged over the future frames and the non-pelvis joints. The gains are
relative error reductions: ``partner`` = 1 - own+partner / own, ``delayed`` = 1 - own+delayed / own+partner,
``oracle`` = 1 - own+partner future / own.
numpy only (the generator does not depend on training or evaluation).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from kinpred.skeleton.hhi import HHI_JOINT_NAMES

# Observed frames (counted back from the last observed or visible one) the probe sees of the agent and of
# its partner (the partner over the whole second, 1-23, measured worse: -2.8% at coupling 0, overfitting).
PROBE_FRAMES = (1, 3, 5, 9)
PARTNER_FRAMES = PROBE_FRAMES
# Future frames (counted from the first future one) at which the oracle probe sees the partner: every third.
FUTURE_FRAMES = tuple(range(0, 24, 3))
# Ridge strengths (times the number of training windows) the validation split chooses from.
RIDGES = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)
# Each block of the partner's features is penalized 1, 10 or 100 times the agent's own ridge (banded ridge), so features
# that carry nothing can be damped without damping the agent's past with them.
PARTNER_FACTORS = (1.0, 10.0, 100.0)
PROBES = ("own", "own+partner", "own+delayed partner", "own+partner future")
_HIPS = (HHI_JOINT_NAMES.index("LeftUpLeg"), HHI_JOINT_NAMES.index("RightUpLeg"))
_NECK = HHI_JOINT_NAMES.index("Neck")
PARTNER_JOINTS = tuple(HHI_JOINT_NAMES.index(name) for name in ("Hips", "Spine1", "Neck", "Head", "LeftHand",
                                                                 "RightHand"))


def canonical_frames(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World -> an agent's canonical frame at the given pose: rotation (B, 3, 3) about Y and origin (B, 3).

    positions: (B, J, 3) one pose per window. The heading is the horizontal direction perpendicular to the
    right-to-left hip vector (forward = lateral x up); the origin is the floor point under the pelvis.
    """
    lateral = positions[:, _HIPS[0]] - positions[:, _HIPS[1]]
    yaw = np.arctan2(-lateral[:, 2], lateral[:, 0])  # forward = lateral × e_y = (-lateral_z, 0, lateral_x)
    cos, sin = np.cos(-yaw), np.sin(-yaw)
    zero, one = np.zeros_like(yaw), np.ones_like(yaw)
    rotation = np.stack([np.stack([cos, zero, sin], -1), np.stack([zero, one, zero], -1),
                         np.stack([-sin, zero, cos], -1)], axis=-2)
    origin = positions[:, 0] * np.array([1.0, 0.0, 1.0])
    return rotation, origin


def to_frame(positions: np.ndarray, rotation: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(B, T, J, 3) world positions in the frame (rotation (B, 3, 3), origin (B, 3))."""
    return np.einsum("bij,btkj->btki", rotation, positions - origin[:, None, None])


def uprightness(positions: np.ndarray) -> np.ndarray:
    """(B,) how upright poses (B, J, 3) are: the cosine of the pelvis-to-neck direction's angle from vertical,
    clipped to [0, 1] (1 standing or sitting up, 0 lying)."""
    trunk = positions[:, _NECK] - positions[:, 0]
    return np.clip(trunk[:, 1] / np.maximum(np.linalg.norm(trunk, axis=-1), 1e-9), 0.0, 1.0)


def probe_features(cg: np.ndarray, cr: np.ndarray, observed: int, delay_frames: int) -> dict:
    """Features and targets per agent from whole windows cg, cr (B, T, J, 3) in the world frame.

    Returns {"CG": {"own", "partner", "delayed", "future", "change"}, "CR": ...}: (B, K) feature blocks and the
    (B, F*J*3) future pose change (pelvis-relative, from the last observed pose) the probe predicts; "future"
    (the oracle's) holds the partner at the FUTURE_FRAMES the window has.
    """
    seen = [observed - k for k in PROBE_FRAMES]
    partner_seen = [observed - k for k in PARTNER_FRAMES]
    visible = [observed + delay_frames - k for k in PARTNER_FRAMES]
    future = [observed + k for k in FUTURE_FRAMES if observed + k < cg.shape[1]]
    out = {}
    for name, agent, partner in (("CG", cg, cr), ("CR", cr, cg)):
        frame = canonical_frames(agent[:, observed - 1])
        mine, theirs = to_frame(agent, *frame), to_frame(partner[:, :, list(PARTNER_JOINTS)], *frame)
        theirs = theirs * uprightness(agent[:, observed - 1])[:, None, None, None]
        relative = mine - mine[:, :, :1]
        out[name] = {
            "own": np.concatenate([relative[:, seen].reshape(len(agent), -1),
                                   mine[:, seen, 0].reshape(len(agent), -1)], axis=1),
            "partner": theirs[:, partner_seen].reshape(len(agent), -1),
            "delayed": theirs[:, visible].reshape(len(agent), -1),
            "future": theirs[:, future].reshape(len(agent), -1),
            "change": (relative[:, observed:] - relative[:, observed - 1:observed]).reshape(len(agent), -1),
        }
    return out


PROBE_BLOCKS = {"own": ("own",), "own+partner": ("own", "partner"),
                "own+delayed partner": ("own", "partner", "delayed"),
                "own+partner future": ("own", "partner", "future")}


def design(blocks: dict, probe: str) -> np.ndarray:
    """(B, K) the feature matrix of ``probe`` (one of PROBES)."""
    return np.concatenate([blocks[part] for part in PROBE_BLOCKS[probe]], axis=1)


def ridge_weights(x: np.ndarray, y: np.ndarray,
                  penalties: list[np.ndarray]) -> tuple[Iterator[np.ndarray], np.ndarray, np.ndarray]:
    """Ridge weights (K, D) on standardized x (B, K) for each (K,) penalty vector, in order; returns an iterator over
    them (each solved when reached, so a caller keeps only the ones it needs) with x's mean and std.

    Column k's penalty λ_k (times B) may differ per column (banded ridge): (zᵀz + B diag(λ)) W = zᵀ (y - ȳ),
    z = (x - mean) / std; predictions are z @ W + ȳ. One Gram matrix serves every penalty.
    """
    mean, std = x.mean(0), np.maximum(x.std(0), 1e-6)
    z = (x - mean) / std
    gram, cross = z.T @ z, z.T @ (y - y.mean(0))
    return (np.linalg.solve(gram + np.diag(penalty * len(x)), cross) for penalty in penalties), mean, std


def band_penalties(blocks: dict, probe: str, partner_factors=PARTNER_FACTORS) -> list[np.ndarray]:
    """The (K,) penalties a probe chooses from: the agent's own block one ridge λ of RIDGES, each partner block (its
    past, its delayed or future frames) λ times one of ``partner_factors``, every combination."""
    parts = PROBE_BLOCKS[probe]
    widths = [blocks[part].shape[1] for part in parts]
    return [np.repeat(ridge * np.array((1.0, *factors)), widths) for ridge in RIDGES
            for factors in itertools.product(partner_factors, repeat=len(parts) - 1)]


def pose_error_mm(change: np.ndarray, truth: np.ndarray, joints: int) -> float:
    """Mean per-joint error (mm) over the non-pelvis joints of predicted vs true changes (B, F*J*3)."""
    error = np.linalg.norm((change - truth).reshape(len(change), -1, joints, 3), axis=-1)
    return float(error[..., 1:].mean() * 1000.0)


def fit_probes(train: dict, val: dict, test: dict, joints: int, partner_factors=PARTNER_FACTORS) -> dict:
    """{"CG": {probe: test mm}, "CR": ...}: each probe fitted on ``train``, its penalties chosen on ``val``.

    train, val, test: :func:`probe_features` outputs; partner_factors: see :func:`band_penalties` ((1.0,): one
    ridge for all features).
    """
    result = {}
    for agent in ("CG", "CR"):
        result[agent] = {}
        for probe in PROBES:
            predict = best_probe(train[agent], val[agent], probe, joints, partner_factors)
            result[agent][probe] = pose_error_mm(predict(test[agent]), test[agent]["change"], joints)
    return result


def best_probe(train: dict, val: dict, probe: str, joints: int, partner_factors=PARTNER_FACTORS):
    """``probe`` fitted on one agent's ``train`` blocks with the penalties that score best on ``val``; returns its
    prediction, a function of blocks -> (B, F*J*3)."""
    y = train["change"]
    solutions, mean, std = ridge_weights(design(train, probe), y, band_penalties(train, probe, partner_factors))
    z_val = (design(val, probe) - mean) / std
    weights = min(solutions, key=lambda w: pose_error_mm(z_val @ w + y.mean(0), val["change"], joints))
    return lambda blocks: ((design(blocks, probe) - mean) / std) @ weights + y.mean(0)


def gains(errors: dict) -> dict:
    """{"CG": {"partner", "delayed"}, ...}: relative error reductions of :func:`fit_probes`' figures."""
    return {agent: {"partner": 1.0 - e["own+partner"] / e["own"],
                    "delayed": 1.0 - e["own+delayed partner"] / e["own+partner"],
                    "oracle": 1.0 - e["own+partner future"] / e["own"]} for agent, e in errors.items()}


def partner_information(data_dir: str | Path, delay_s: float = 0.5, max_windows: int = 20000) -> dict:
    """The probe's test MPJPE (mm) per agent and probe on the indexed dataset at ``data_dir``.

    At most ``max_windows`` evenly spaced windows per split keep memory bounded on the full preset.
    """
    from kinpred.data import load_windows
    from kinpred.data.protocol import Protocol

    protocol = Protocol()
    delay_frames = int(round(delay_s * protocol.fps))

    def features(split):
        windows = load_windows(data_dir, split, protocol, progress=False)
        chosen = np.unique(np.linspace(0, len(windows) - 1, min(len(windows), max_windows)).round().astype(int))
        cg, cr = windows.get(chosen)
        return probe_features(cg.positions.double().numpy(), cr.positions.double().numpy(), protocol.observed,
                              delay_frames)

    return fit_probes(features("train"), features("val"), features("test"), len(HHI_JOINT_NAMES))
