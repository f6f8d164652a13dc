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

Fitted on the train split, the ridge of each probe chosen (from RIDGES) on the validation split, scored
on the test split: MPJPE (mm) averaged over the future frames and the non-pelvis joints. The gains are
relative error reductions: ``partner`` = 1 - own+partner / own, ``delayed`` = 1 - own+delayed / own+partner,
``oracle`` = 1 - own+partner future / own.
numpy only (the generator does not depend on training or evaluation).
"""

from __future__ import annotations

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


def design(blocks: dict, probe: str) -> np.ndarray:
    """(B, K) the feature matrix of ``probe`` (one of PROBES)."""
    parts = {"own": ("own",), "own+partner": ("own", "partner"),
             "own+delayed partner": ("own", "partner", "delayed"),
             "own+partner future": ("own", "partner", "future")}[probe]
    return np.concatenate([blocks[part] for part in parts], axis=1)


def ridge_solutions(x: np.ndarray, y: np.ndarray, ridges=RIDGES) -> tuple[list[np.ndarray], np.ndarray,
                                                                          np.ndarray]:
    """Ridge weights (K, D) for each ridge, on standardized x (B, K); returns them with x's mean and std.

    One SVD serves every ridge: W = V diag(s / (s² + λ B)) Uᵀ (y - ȳ), an intercept ȳ added separately.
    """
    mean, std = x.mean(0), np.maximum(x.std(0), 1e-6)
    z = (x - mean) / std
    u, s, vt = np.linalg.svd(z, full_matrices=False)
    projected = u.T @ (y - y.mean(0))
    solutions = [vt.T @ ((s / (s * s + ridge * len(x)))[:, None] * projected) for ridge in ridges]
    return solutions, mean, std


def pose_error_mm(change: np.ndarray, truth: np.ndarray, joints: int) -> float:
    """Mean per-joint error (mm) over the non-pelvis joints of predicted vs true changes (B, F*J*3)."""
    error = np.linalg.norm((change - truth).reshape(len(change), -1, joints, 3), axis=-1)
    return float(error[..., 1:].mean() * 1000.0)


def fit_probes(train: dict, val: dict, test: dict, joints: int) -> dict:
    """{"CG": {probe: test mm}, "CR": ...}: each probe fitted on ``train``, its ridge chosen on ``val``.

    train, val, test: :func:`probe_features` outputs.
    """
    result = {}
    for agent in ("CG", "CR"):
        result[agent] = {}
        for probe in PROBES:
            x = design(train[agent], probe)
            y = train[agent]["change"]
            solutions, mean, std = ridge_solutions(x, y)

            def predict(blocks, weights):
                return ((design(blocks, probe) - mean) / std) @ weights + y.mean(0)

            scores = [pose_error_mm(predict(val[agent], w), val[agent]["change"], joints) for w in solutions]
            best = solutions[int(np.argmin(scores))]
            result[agent][probe] = pose_error_mm(predict(test[agent], best), test[agent]["change"], joints)
    return result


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
