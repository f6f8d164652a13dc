"""The generator's linear probe (kinpred.data.synth.probe) against independent references.

The ridge weights against the normal equations solved by scipy; the canonical frame and the partner
features against hand-computed poses; the gains against data built so that the partner's past (or only
its next half second) determines the future exactly, or not at all, with the noise floor computed here.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from kinpred.data.synth.probe import (FUTURE_FRAMES, PARTNER_FRAMES, PARTNER_JOINTS, PROBE_FRAMES, canonical_frames,
                                      fit_probes, gains, pose_error_mm, probe_features, ridge_weights, to_frame,
                                      uprightness)
from kinpred.skeleton.hhi import HHI_JOINT_NAMES

J = {name: index for index, name in enumerate(HHI_JOINT_NAMES)}


def test_banded_ridge_weights_are_the_augmented_least_squares_solution():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 6)) * np.array([1.0, 2.0, 0.5, 3.0, 1.0, 0.1]) + 4.0
    y = x @ rng.normal(size=(6, 3)) + rng.normal(size=(200, 3))
    penalties = [np.full(6, 1e-3), np.full(6, 1.0), np.array([1e-3, 1e-3, 1e-3, 0.1, 10.0, 10.0])]
    solutions, mean, std = ridge_weights(x, y, penalties)
    np.testing.assert_allclose(mean, x.mean(0))
    np.testing.assert_allclose(std, x.std(0))
    z = (x - x.mean(0)) / x.std(0)
    for penalty, weights in zip(penalties, solutions):
        # min |z w - (y - ȳ)|² + B Σ λ_k w_k²: least squares on z stacked over sqrt(B λ) I, against zero targets.
        augmented = np.vstack([z, np.diag(np.sqrt(penalty * len(x)))])
        targets = np.vstack([y - y.mean(0), np.zeros((6, 3))])
        expected = scipy.linalg.lstsq(augmented, targets)[0]
        np.testing.assert_allclose(weights, expected, rtol=1e-8, atol=1e-10)


def standing_pose(pelvis: np.ndarray, left: np.ndarray) -> np.ndarray:
    """(21, 3) a pose whose hips lie 0.1 m either side of ``pelvis`` along ``left``, other joints above it."""
    pose = np.tile(pelvis + np.array([0.0, 0.5, 0.0]), (len(HHI_JOINT_NAMES), 1))
    pose[J["Hips"]] = pelvis
    pose[J["LeftUpLeg"]] = pelvis + 0.1 * left
    pose[J["RightUpLeg"]] = pelvis - 0.1 * left
    return pose


def test_canonical_frame_puts_the_floor_under_the_pelvis_at_the_origin_facing_plus_z():
    # An agent at (2, 0.9, -1) whose left hip points along -Z faces +X (forward = left x up).
    pose = standing_pose(np.array([2.0, 0.9, -1.0]), np.array([0.0, 0.0, -1.0]))
    rotation, origin = canonical_frames(pose[None])
    np.testing.assert_allclose(origin[0], [2.0, 0.0, -1.0])
    local = to_frame(pose[None, None], rotation, origin)[0, 0]
    np.testing.assert_allclose(local[J["Hips"]], [0.0, 0.9, 0.0], atol=1e-12)
    np.testing.assert_allclose(local[J["LeftUpLeg"]], [0.1, 0.9, 0.0], atol=1e-12)  # left -> +X
    ahead = to_frame((pose + np.array([1.0, 0.0, 0.0]))[None, None], rotation, origin)[0, 0, J["Hips"]]
    np.testing.assert_allclose(ahead, [0.0, 0.9, 1.0], atol=1e-12)  # world forward (+X) -> +Z


def test_partner_features_are_the_partners_joints_in_the_agents_frame():
    observed, delay, frames = 24, 12, 48
    agent = np.broadcast_to(standing_pose(np.array([0.0, 0.9, 0.0]), np.array([0.0, 0.0, -1.0])),
                            (1, frames, 21, 3)).copy()  # faces +X
    partner = np.broadcast_to(standing_pose(np.array([1.5, 0.95, 0.0]), np.array([0.0, 0.0, 1.0])),
                              (1, frames, 21, 3)).copy()
    partner[0, :, :, 2] -= 0.01 * np.arange(frames)[:, None]  # walks to world -Z: the agent's left (+X)
    blocks = probe_features(agent, partner, observed, delay)["CG"]
    # The partner's pelvis 1.5 m ahead of the agent (+Z), at frame f 0.01 f to the left (+X).
    pelvis = PARTNER_JOINTS.index(J["Hips"])
    seen = blocks["partner"].reshape(len(PARTNER_FRAMES), len(PARTNER_JOINTS), 3)[:, pelvis]
    expected = np.array([[0.01 * (observed - k), 0.95, 1.5] for k in PARTNER_FRAMES])
    np.testing.assert_allclose(seen, expected, atol=1e-12)
    later = blocks["delayed"].reshape(len(PARTNER_FRAMES), len(PARTNER_JOINTS), 3)[:, pelvis]
    np.testing.assert_allclose(later[:, 0], [0.01 * (observed + delay - k) for k in PARTNER_FRAMES], atol=1e-12)
    ahead = blocks["future"].reshape(len(FUTURE_FRAMES), len(PARTNER_JOINTS), 3)[:, pelvis]
    np.testing.assert_allclose(ahead[:, 0], [0.01 * (observed + k) for k in FUTURE_FRAMES], atol=1e-12)
    assert blocks["own"].shape == (1, len(PROBE_FRAMES) * 21 * 3 + len(PROBE_FRAMES) * 3)
    np.testing.assert_allclose(blocks["change"], 0.0, atol=1e-12)  # the agent stands still


def test_partner_features_scale_with_how_upright_the_agent_is():
    """The neck 0.5 m above the pelvis: upright 1; tilted 60 degrees from vertical cos 60 = 0.5; lying 0; the
    partner's features of a half-upright agent are half those of an upright one (same partner, same frame)."""
    pelvis, left = np.array([0.0, 0.9, 0.0]), np.array([0.0, 0.0, -1.0])
    upright = standing_pose(pelvis, left)
    tilted, lying = upright.copy(), upright.copy()
    tilted[J["Neck"]] = pelvis + 0.5 * np.array([np.sin(np.pi / 3), np.cos(np.pi / 3), 0.0])
    lying[J["Neck"]] = pelvis + np.array([0.5, 0.0, 0.0])
    np.testing.assert_allclose(uprightness(np.stack([upright, tilted, lying])), [1.0, 0.5, 0.0], atol=1e-12)
    partner = np.broadcast_to(standing_pose(np.array([1.5, 0.95, 0.0]), np.array([0.0, 0.0, 1.0])),
                              (1, 48, 21, 3))
    features = [probe_features(np.broadcast_to(pose, (1, 48, 21, 3)), partner, 24, 12)["CG"]["partner"]
                for pose in (upright, tilted)]
    np.testing.assert_allclose(features[1], 0.5 * features[0], atol=1e-12)


def blocks_from(rng, n: int, partner_drives: bool, delayed_drives: bool, noise: float,
                future_drives: bool = False) -> tuple[dict, np.ndarray]:
    """Probe blocks of ``n`` windows whose future change is a fixed linear map of the partner's (or the
    delayed partner's, or its future's) features plus noise; returns them and the noise alone (the best any
    probe can do)."""
    joints, future = 21, 2
    own, partner, later, ahead = (rng.normal(size=(n, k)) for k in (5, 4, 4, 4))
    maps = np.random.default_rng(99).normal(size=(3, 4, future * joints * 3)) * 0.05
    floor = noise * rng.normal(size=(n, future * joints * 3))
    change = (floor + partner_drives * partner @ maps[0] + delayed_drives * later @ maps[1]
              + future_drives * ahead @ maps[2])
    return {"own": own, "partner": partner, "delayed": later, "future": ahead, "change": change}, floor


@pytest.mark.parametrize("partner_drives, delayed_drives, future_drives",
                         [(True, False, False), (False, True, False), (False, False, False), (False, False, True)])
def test_gains_find_what_drives_the_future_and_nothing_else(partner_drives, delayed_drives, future_drives):
    rng = np.random.default_rng(1)
    splits = [blocks_from(rng, n, partner_drives, delayed_drives, 0.01, future_drives) for n in (3000, 1000, 3000)]
    errors = fit_probes(*({"CG": b, "CR": b} for b, _ in splits), joints=21)
    floor = pose_error_mm(np.zeros_like(splits[2][1]), splits[2][1], 21)
    result = gains(errors)["CG"]
    if partner_drives:
        assert errors["CG"]["own+partner"] == pytest.approx(floor, rel=0.02)
        assert result["partner"] > 0.5 and abs(result["delayed"]) < 0.01
    elif delayed_drives:
        assert errors["CG"]["own+delayed partner"] == pytest.approx(floor, rel=0.02)
        assert abs(result["partner"]) < 0.01 and result["delayed"] > 0.5
    elif future_drives:  # only the oracle, which sees the partner's future, finds it
        assert errors["CG"]["own+partner future"] == pytest.approx(floor, rel=0.02)
        assert abs(result["partner"]) < 0.01 and abs(result["delayed"]) < 0.01 and result["oracle"] > 0.5
    else:  # nothing to find: every probe at the noise floor, no gain beyond +-1%
        assert errors["CG"]["own"] == pytest.approx(floor, rel=0.02)
        assert abs(result["partner"]) < 0.01 and abs(result["delayed"]) < 0.01 and abs(result["oracle"]) < 0.01


def test_partner_features_that_carry_nothing_cost_the_probe_almost_nothing():
    """40 noise features beside an agent's own 20 informative ones, 1,000 training windows: with one ridge for all
    features (partner_factors (1,), the probe before its partner blocks had their own) the partner probe errs 1.8%
    more than the own one; each partner block penalized apart, validation damps the noise (-0.1%)."""
    rng = np.random.default_rng(3)
    maps = np.random.default_rng(7).normal(size=(20, 2 * 21 * 3)) * 0.05

    def blocks(n):
        own = rng.normal(size=(n, 20))
        return {"own": own, "partner": rng.normal(size=(n, 40)), "delayed": rng.normal(size=(n, 4)),
                "future": rng.normal(size=(n, 4)), "change": own @ maps + 0.3 * rng.normal(size=(n, 2 * 21 * 3))}

    splits = [{"CG": blocks(n), "CR": blocks(n)} for n in (1000, 1000, 3000)]
    one_ridge, banded = (gains(fit_probes(*splits, joints=21, **options))
                         for options in ({"partner_factors": (1.0,)}, {}))
    for agent in ("CG", "CR"):
        assert one_ridge[agent]["partner"] < -0.01
        assert abs(banded[agent]["partner"]) < 0.005
