"""Two-way coupling between caregiver and receiver: contact points, reaching, leaning, reacting.

- The caregiver's hands reach contact points on the receiver's body (:func:`contact_points`) and hold
  them (two-bone IK in :mod:`poses`); its trunk leans and squats so that the points stay in reach
  (:func:`lean_to_reach`), so the caregiver follows the receiver's progress.
- The receiver moves only after contact plus a reaction delay, following the caregiver's pull
  (:func:`kinpred.data.synth.profiles.delayed_follow`; at coupling 0 its own clock); its hands hold the
  caregiver (:func:`receiver_hands`).
"""

from __future__ import annotations

import numpy as np

from kinpred.data.synth.anthropometry import Subject
from kinpred.data.synth.poses import Pose, body_point, normalize
from kinpred.data.synth.profiles import lerp

def heading_towards(origin: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(F,) yaw (radians about Y) that turns the +Z facing direction from ``origin`` towards ``target`` (F, 3)."""
    delta = target - origin
    return np.arctan2(delta[:, 0], delta[:, 2])


def facing(yaw: np.ndarray) -> np.ndarray:
    """(F, 3) horizontal unit vector a body with heading ``yaw`` (F,) faces."""
    return np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=-1)


def nearer_first(points: np.ndarray, reference: np.ndarray, frame: int) -> np.ndarray:
    """(F, 2, 3) ``points`` swapped so that point 0 is the one nearer ``reference`` (F, 3) at ``frame``."""
    distances = np.linalg.norm(points[frame] - reference[frame], axis=-1)
    return points if distances[0] <= distances[1] else points[:, ::-1]


def hands_to_nearest(points: np.ndarray, shoulders: np.ndarray, frame: int) -> np.ndarray:
    """(F, 2, 3) contact points ordered (left hand, right hand) by the shorter total reach at ``frame``.

    points, shoulders: (F, 2, 3); shoulders are the agent's left and right shoulder joints.
    """
    straight = np.linalg.norm(points[frame] - shoulders[frame], axis=-1).sum()
    crossed = np.linalg.norm(points[frame, ::-1] - shoulders[frame], axis=-1).sum()
    return points if straight <= crossed else points[:, ::-1]


def contact_points(style: str, receiver: Pose, near_side: str) -> np.ndarray:
    """(F, 2, 3) the two points on the receiver's body the caregiver's hands hold in ``style``.

    near_side: "Left" or "Right", the receiver's side the caregiver stands at (side assist). The
    "lever" style has no fixed body points: hands grip hands at :func:`lever_grips`.
    """
    h = receiver.subject.height
    near = 1.0 if near_side == "Left" else -1.0
    upper_back = body_point(receiver, "Spine1", (0.0, 0.05 * h, -0.085 * h))
    if style == "side":
        upper_arm = body_point(receiver, f"{near_side}Shoulder", (near * 0.09 * h, -0.07 * h, 0.0))
        return np.stack([upper_back, upper_arm], axis=1)
    if style == "hug":
        return np.stack([body_point(receiver, "Spine1", (s * 0.07 * h, 0.04 * h, -0.075 * h)) for s in (1, -1)],
                        axis=1)
    if style == "full":
        behind_knees = body_point(receiver, f"{near_side}Leg", (-near * 0.05 * h, -0.01 * h, -0.05 * h))
        return np.stack([upper_back, behind_knees], axis=1)
    if style == "axilla":
        return np.stack([body_point(receiver, "Spine1", (s * 0.105 * h, 0.035 * h, -0.02 * h)) for s in (1, -1)],
                        axis=1)
    raise ValueError(f"no body contact points for grip style {style!r}")


def shoulders(pose: Pose) -> np.ndarray:
    """(F, 2, 3) left and right shoulder joints."""
    return np.stack([body_point(pose, "LeftArm", (0, 0, 0)), body_point(pose, "RightArm", (0, 0, 0))], axis=1)


def lever_grips(receiver: Pose, caregiver: Pose) -> np.ndarray:
    """(F, 2, 3) where the hands meet in the lever grip, one per receiver hand (left, right).

    Each grip lies between a receiver shoulder and the caregiver's shoulder facing it, a little below.
    """
    cr, cg = shoulders(receiver), shoulders(caregiver)
    cg = cg[:, ::-1]  # facing each other: the receiver's left meets the caregiver's right
    grips = 0.5 * (cr + cg)
    grips[..., 1] -= 0.12 * receiver.subject.height
    return grips


def resting_hands(pose: Pose, posture: str) -> np.ndarray:
    """(F, 2, 3) wrist positions of hands at rest: "thighs" (seated), "sides" (lying, standing), "chest"."""
    h = pose.subject.height
    if posture == "thighs":
        return np.stack([body_point(pose, f"{side}UpLeg", (0.0, -0.14 * h, 0.07 * h)) for side in ("Left", "Right")],
                        axis=1)
    if posture == "sides":
        return np.stack([body_point(pose, "Hips", (s * 0.125 * h, -0.06 * h, 0.02 * h)) for s in (1, -1)], axis=1)
    if posture == "chest":
        return np.stack([body_point(pose, "Spine1", (-s * 0.05 * h, 0.05 * h, 0.085 * h)) for s in (1, -1)], axis=1)
    raise ValueError(f"unknown resting posture {posture!r}")


def receiver_hands(style: str, receiver: Pose, caregiver: Pose, rest: np.ndarray, engage: np.ndarray,
                   contact_frame: int) -> np.ndarray:
    """(F, 2, 3) the receiver's wrist targets: from ``rest`` to holding the caregiver as ``engage`` (F,) rises.

    side: the near hand on the caregiver's nearer shoulder, the other hand stays at rest (pushing);
    hug: both hands behind the caregiver's neck; lever: hands at the grips; full, axilla: at rest.
    """
    h = caregiver.subject.height
    if style in ("full", "axilla"):
        return rest
    if style == "lever":
        hold = lever_grips(receiver, caregiver)
    elif style == "hug":
        neck = np.stack([body_point(caregiver, "Neck", (s * 0.05 * h, 0.0, -0.05 * h)) for s in (1, -1)], axis=1)
        hold = hands_to_nearest(neck, shoulders(receiver), contact_frame)
    elif style == "side":
        cg_shoulders = shoulders(caregiver) + np.array([0.0, 0.04 * h, 0.0])
        cr_shoulders = shoulders(receiver)
        near_hand = int(np.argmin(np.linalg.norm(cr_shoulders[contact_frame] - caregiver.positions[contact_frame, 0],
                                                 axis=-1)))
        target = nearer_first(cg_shoulders, cr_shoulders[:, near_hand], contact_frame)[:, 0]
        hold = rest.copy()
        hold[:, near_hand] = target
    else:
        raise ValueError(f"unknown grip style {style!r}")
    return lerp(rest, hold, engage)


def elbow_poles(pose: Pose, outward: float = 0.5, back: float = 0.5) -> np.ndarray:
    """(F, 2, 3) elbow directions: down, ``back`` and ``outward`` to each side, in the upper trunk's frame.

    A lying receiver needs ``back`` = 0, or its elbows would point into the mattress.
    """
    local = np.array([[outward, -0.7, -back], [-outward, -0.7, -back]])
    return normalize(np.einsum("fij,sj->fsi", pose.global_rotations[:, 2], local))


def lean_to_reach(subject: Subject, stance: np.ndarray, target: np.ndarray, yaw: np.ndarray,
                  max_flexion: float = np.deg2rad(75.0)) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis position (F, 3) and trunk flexion (F,) radians that bring the shoulders near ``target`` (F, 3).

    The shoulders aim at a point 0.55 arm lengths back from and above the target (elbows bent). Sixty
    percent of the drop below standing shoulder height comes from flexing the trunk, the rest from
    squatting (at most 45% of the leg length); the pelvis shifts along the heading so that the flexed
    trunk ends over the target (hip strategy), within 25 cm behind / 10 cm ahead of the stance centre.
    stance: (F, 3) floor point between the feet; yaw: (F,) heading.
    """
    forward = facing(yaw)
    trunk, arm = subject.trunk_length, subject.arm_length
    shoulder_goal = target - forward * (0.42 * arm) + np.array([0.0, 0.35 * arm, 0.0])
    stand_pelvis = subject.standing_pelvis_height()
    drop = np.clip(stand_pelvis + trunk - shoulder_goal[:, 1], 0.0, None)
    flexion = np.arccos(np.clip(1.0 - 0.6 * drop / trunk, np.cos(max_flexion), 1.0))
    squat = np.clip(drop - trunk * (1.0 - np.cos(flexion)), 0.0, 0.45 * subject.leg_length)
    ahead = np.sum((shoulder_goal - stance) * forward, axis=-1) - trunk * np.sin(flexion)
    pelvis = stance + forward * np.clip(ahead, -0.25, 0.10)[:, None]
    pelvis[:, 1] = stand_pelvis - squat
    return pelvis, flexion
