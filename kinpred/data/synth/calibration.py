"""Calibration of the synthetic data against the paper: Zero-Vel and Const-Vel MPJPE on a split.

Uses the project's own pipeline end to end (windows from :func:`kinpred.data.load_windows`, baselines
from :func:`kinpred.training.baseline_run`, metrics from :func:`kinpred.evaluation.evaluate`), so the
figures are what ``kinpred evaluate --baseline ...`` reports. The targets are Table III of the paper
(real HHI-Assist data); the synthetic data is tuned to land within ``TOLERANCE`` of them.
"""

from __future__ import annotations

from pathlib import Path

# Table III of the paper (MPJPE mm, real HHI-Assist test set) that the synthetic data is calibrated to.
PAPER_TARGETS: dict[str, dict[str, dict[str, float]]] = {
    "zero_vel": {"CG": {"85": 14.5, "1000": 123.8, "avg": 72.7}, "CR": {"85": 10.8, "1000": 95.4, "avg": 54.7}},
    "const_vel": {"CG": {"85": 5.2, "1000": 176.6, "avg": 80.6}, "CR": {"85": 5.4, "1000": 143.9, "avg": 66.0}},
}
TOLERANCE = 0.35
# The figures the calibration must hit: (baseline, agent, horizon).
CALIBRATED = (("zero_vel", "CG", "avg"), ("zero_vel", "CR", "avg"), ("const_vel", "CG", "1000"))


def baseline_mpjpe(data_dir: str | Path, split: str = "test", progress: bool = False) -> dict:
    """{"zero_vel": {"CG": {...horizons, "avg"}, "CR": {...}}, "const_vel": ...} in mm on ``split``."""
    from kinpred.data import load_windows
    from kinpred.evaluation.evaluate import evaluate
    from kinpred.training import baseline_run

    windows = load_windows(data_dir, split, progress=progress)
    return {name: evaluate(baseline_run(name, windows.protocol), windows, progress=progress)["mpjpe_mm"]
            for name in PAPER_TARGETS}


def calibration_checks(figures: dict) -> list[tuple[str, bool]]:
    """(description, passed) for each calibration condition on ``baseline_mpjpe``'s figures."""
    checks = []
    for name, agent, horizon in CALIBRATED:
        value, target = figures[name][agent][horizon], PAPER_TARGETS[name][agent][horizon]
        checks.append((f"{name} {agent} {horizon}: {value:.1f} mm vs paper {target} (+-{TOLERANCE:.0%})",
                       abs(value - target) <= TOLERANCE * target))
    for name in PAPER_TARGETS:
        cg, cr = figures[name]["CG"]["avg"], figures[name]["CR"]["avg"]
        checks.append((f"{name}: CR avg {cr:.1f} < CG avg {cg:.1f}", cr < cg))
    for agent in ("CG", "CR"):
        zero, const = figures["zero_vel"][agent], figures["const_vel"][agent]
        checks.append((f"{agent} 85 ms: const_vel {const['85']:.1f} < zero_vel {zero['85']:.1f}",
                       const["85"] < zero["85"]))
        checks.append((f"{agent} 1000 ms: const_vel {const['1000']:.1f} > zero_vel {zero['1000']:.1f}",
                       const["1000"] > zero["1000"]))
    return checks


# Observed frames (counted back from the last observed one) a linear probe sees of each agent.
PROBE_FRAMES = (1, 3, 5, 9)


def _probe_inputs(cg, cr, observed: int):
    """Per agent (CG, CR): (B, K) features and (B, F, J, 3) future targets, each agent in its own frame.

    Each agent is seen in its own canonical frame at the last observed frame (its heading normalized, the
    floor under its pelvis at the origin), so a pose means the same whatever the maneuver. Features:
    pelvis-relative joints and pelvis positions at PROBE_FRAMES; targets: future pelvis-relative joints.
    Returns own features, partner features (the partner's own, listed per agent), targets, last poses.
    """
    import torch

    from kinpred.representations.frame import canonical_transform

    frames = [observed - k for k in PROBE_FRAMES]

    def features(positions):
        seen = positions[:, frames]
        return torch.cat([(seen - seen[..., :1, :]).flatten(1), seen[..., 0, :].flatten(1)], dim=1)

    own, partner, targets, last = [], [], [], []
    for agent, other in ((cg, cr), (cr, cg)):
        mine = canonical_transform(agent, observed - 1).apply(agent).positions
        theirs = canonical_transform(other, observed - 1).apply(other).positions
        own.append(features(mine))
        partner.append(features(theirs))
        targets.append(mine[:, observed:])
        last.append(mine[:, observed - 1:observed])
    return own, partner, targets, last


def partner_information(data_dir: str | Path, train_split: str = "train", test_split: str = "test",
                        ridge: float = 1e-2, max_windows: int = 20000) -> dict:
    """How much the partner's past helps predict an agent's future, measured with a linear probe.

    Ridge regressions from the observed second (PROBE_FRAMES) to each agent's future pelvis-relative
    pose change, fitted on ``train_split`` and scored on ``test_split`` (at most ``max_windows`` each): {"CG": {"own": mm, "own+partner":
    mm}, "CR": {...}}, MPJPE averaged over the future frames (kinpred.evaluation.metrics).
    """
    import torch

    from kinpred.data import load_windows
    from kinpred.evaluation.metrics import mpjpe_per_frame, pelvis_aligned

    def arrays(split):
        windows = load_windows(data_dir, split, progress=False)
        # An evenly spaced subset keeps memory bounded on the full preset.
        chosen = torch.linspace(0, len(windows) - 1, min(len(windows), max_windows)).long()
        cg, cr = windows.get(chosen)
        return _probe_inputs(cg.to(torch.float64), cr.to(torch.float64), windows.protocol.observed)

    train, test = arrays(train_split), arrays(test_split)
    result = {}
    for agent, name in enumerate(("CG", "CR")):
        result[name] = {}
        for label, use_partner in (("own", False), ("own+partner", True)):
            def design(own, partner):
                return torch.cat([own[agent], partner[agent]], dim=1) if use_partner else own[agent]
            x_train, x_test = design(*train[:2]), design(*test[:2])
            mean, std = x_train.mean(0), x_train.std(0).clamp_min(1e-6)
            x_train, x_test = (x_train - mean) / std, (x_test - mean) / std
            x_train = torch.cat([x_train, torch.ones(len(x_train), 1, dtype=x_train.dtype)], dim=1)
            x_test = torch.cat([x_test, torch.ones(len(x_test), 1, dtype=x_test.dtype)], dim=1)
            (train_y, train_last), (test_y, test_last) = (train[2][agent], train[3][agent]), (test[2][agent], test[3][agent])
            change = (pelvis_aligned(train_y) - pelvis_aligned(train_last)).flatten(1)
            gram = x_train.T @ x_train
            weights = torch.linalg.solve(gram + ridge * len(x_train) * torch.eye(len(gram), dtype=gram.dtype),
                                         x_train.T @ change)
            predicted = pelvis_aligned(test_last) + (x_test @ weights).reshape(test_y.shape)
            result[name][label] = float(mpjpe_per_frame(predicted, test_y).mean())
    return result
