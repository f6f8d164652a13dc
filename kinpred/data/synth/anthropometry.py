"""Per-subject anthropometry: body height and the 21-joint rest offsets scaled from it.

Segment lengths are fractions of body height after Drillis & Contini (1966) as tabulated by Winter,
"Biomechanics and Motor Control of Human Movement" (4th ed., 2009, Fig. 4.1): e.g. thigh 0.245 H, shank
0.246 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, shoulder width 0.259 H, ankle height 0.039 H.
Each subject gets its own small deviations from these ratios (a few percent per segment, a little
left/right asymmetry), drawn once from a generator seeded by the subject's initials, so a subject has the
same offsets in every take and every pair it appears in.

Rest pose (Motive's T-pose): Y up, the subject faces +Z, its left is +X, arms horizontal along +-X.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from kinpred.skeleton.hhi import HHI_JOINT_NAMES, hhi_skeleton
from kinpred.skeleton.skeleton import Skeleton

# Participants of HHI-Assist: 169 +- 17 cm; clipped to heights a healthy adult plausibly has.
HEIGHT_MEAN_M = 1.69
HEIGHT_STD_M = 0.17
HEIGHT_RANGE_M = (1.48, 1.96)
# Height of the ball of the foot (the ToeBase joint) above the floor, as a fraction of body height.
TOE_CLEARANCE = 0.009


@dataclass(frozen=True)
class SegmentRatios:
    """Segment lengths (and joint heights) as fractions of body height H (Drillis & Contini / Winter)."""

    hip_joint_height: float = 0.530     # greater trochanter
    thigh: float = 0.245
    shank: float = 0.246
    ankle_height: float = 0.039
    foot_length: float = 0.152
    hip_joint_spacing: float = 0.104    # between hip joint centres (about half the 0.191 H hip width)
    shoulder_height: float = 0.818
    shoulder_width: float = 0.259
    chin_height: float = 0.870
    upper_arm: float = 0.186
    forearm: float = 0.146
    hand: float = 0.108
    # How Motive's trunk chain splits the hip-to-chin column (Hips, Spine, Spine1, Neck, Head).
    pelvis_above_hips: float = 0.025
    lumbar: float = 0.045
    thorax: float = 0.120
    neck_base_below_chin: float = 0.030
    clavicle_rise: float = 0.085


@dataclass(frozen=True)
class Subject:
    """One participant: initials, height (m) and its skeleton (rest offsets (21, 3) m, End Sites)."""

    initials: str
    height: float
    skeleton: Skeleton

    @property
    def offsets(self) -> np.ndarray:
        return self.skeleton.offsets

    @property
    def ankle_height(self) -> float:
        """Height (m) of the ankle joints above the floor when the foot is flat."""
        return float(-self.offsets[HHI_JOINT_NAMES.index("LeftToeBase"), 1] + TOE_CLEARANCE * self.height)

    @property
    def leg_length(self) -> float:
        """Hip joint to ankle (m), thigh plus shank (left side)."""
        return self.length("LeftLeg") + self.length("LeftFoot")

    @property
    def arm_length(self) -> float:
        """Shoulder to wrist (m), upper arm plus forearm (left side)."""
        return self.length("LeftForeArm") + self.length("LeftHand")

    @property
    def trunk_length(self) -> float:
        """Pelvis (Hips joint) to the shoulder joints' height in the rest pose (m)."""
        names = ("Spine", "Spine1", "LeftShoulder", "LeftArm")
        return float(sum(self.offsets[HHI_JOINT_NAMES.index(n), 1] for n in names))

    def standing_pelvis_height(self, knee_extension: float = 0.985) -> float:
        """Height (m) of the Hips joint standing with the legs at ``knee_extension`` of their length."""
        return float(self.ankle_height + knee_extension * self.leg_length
                     - self.offsets[HHI_JOINT_NAMES.index("LeftUpLeg"), 1])

    def length(self, joint: str) -> float:
        """Length (m) of the link from ``joint``'s parent to ``joint``."""
        return float(np.linalg.norm(self.offsets[HHI_JOINT_NAMES.index(joint)]))


def subject_rng(initials: str, seed: int) -> np.random.Generator:
    """The generator of a subject's body: the same for the same initials and seed, in any process."""
    return np.random.default_rng([seed, zlib.crc32(initials.encode("utf-8"))])


def rest_offsets(height: float, ratios: SegmentRatios, scales: np.ndarray) -> tuple[np.ndarray, dict]:
    """Rest offsets (21, 3) and End Sites of a subject of ``height`` m.

    scales: (2, 8) per side (left, right) multipliers of the segments thigh, shank, foot, upper arm,
    forearm, hand, trunk, width (1 = the published ratio).
    """
    offsets = np.zeros((len(HHI_JOINT_NAMES), 3))
    trunk = scales[:, 6].mean()
    width = scales[:, 7].mean()
    h = height

    def put(name: str, vector) -> None:
        offsets[HHI_JOINT_NAMES.index(name)] = np.asarray(vector) * h

    neck_height = ratios.chin_height - ratios.neck_base_below_chin
    spine1_height = ratios.hip_joint_height + ratios.pelvis_above_hips + ratios.lumbar + ratios.thorax
    put("Spine", (0.0, ratios.lumbar * trunk, 0.0))
    put("Spine1", (0.0, ratios.thorax * trunk, 0.0))
    put("Neck", (0.0, (neck_height - spine1_height) * trunk, -0.01))
    put("Head", (0.0, ratios.neck_base_below_chin + 0.015, 0.01))
    clavicle = 0.02
    for side, sign, s in (("Left", 1.0, scales[0]), ("Right", -1.0, scales[1])):
        half_width = ratios.shoulder_width / 2 * width
        put(f"{side}Shoulder", (sign * clavicle, ratios.clavicle_rise * trunk, -0.005))
        shoulder_rise = ratios.shoulder_height - spine1_height - ratios.clavicle_rise
        put(f"{side}Arm", (sign * (half_width - clavicle), shoulder_rise, 0.0))
        put(f"{side}ForeArm", (sign * ratios.upper_arm * s[3], 0.0, 0.0))
        put(f"{side}Hand", (sign * ratios.forearm * s[4], 0.0, 0.0))
        put(f"{side}UpLeg", (sign * ratios.hip_joint_spacing / 2 * width, -ratios.pelvis_above_hips, 0.0))
        put(f"{side}Leg", (0.0, -ratios.thigh * s[0], 0.0))
        put(f"{side}Foot", (0.0, -ratios.shank * s[1], 0.0))
        # Ankle to the ball of the foot: about 60% of the foot's length, down to ~1.5 cm above the floor.
        put(f"{side}ToeBase", (0.0, -(ratios.ankle_height - TOE_CLEARANCE), 0.6 * ratios.foot_length * s[2]))
    end_sites = {
        HHI_JOINT_NAMES.index("Head"): np.array([0.0, (1.0 - ratios.chin_height - 0.015) * h, 0.02]),
        HHI_JOINT_NAMES.index("LeftHand"): np.array([ratios.hand * scales[0, 5] * h * 0.8, 0.0, 0.0]),
        HHI_JOINT_NAMES.index("RightHand"): np.array([-ratios.hand * scales[1, 5] * h * 0.8, 0.0, 0.0]),
        HHI_JOINT_NAMES.index("LeftToeBase"): np.array([0.0, 0.0, 0.2 * ratios.foot_length * scales[0, 2] * h]),
        HHI_JOINT_NAMES.index("RightToeBase"): np.array([0.0, 0.0, 0.2 * ratios.foot_length * scales[1, 2] * h]),
    }
    return offsets, end_sites


def sample_subject(initials: str, seed: int = 0, ratios: SegmentRatios = SegmentRatios(),
                   variation: float = 0.03, asymmetry: float = 0.005) -> Subject:
    """A subject with height ~ N(169, 17) cm (clipped) and segments varying ``variation`` (relative std)."""
    rng = subject_rng(initials, seed)
    height = float(np.clip(rng.normal(HEIGHT_MEAN_M, HEIGHT_STD_M), *HEIGHT_RANGE_M))
    common = np.clip(rng.normal(1.0, variation, size=8), 1 - 2.5 * variation, 1 + 2.5 * variation)
    sides = common[None, :] * (1.0 + rng.normal(0.0, asymmetry, size=(2, 8)))
    offsets, end_sites = rest_offsets(height, ratios, sides)
    return Subject(initials, height, hhi_skeleton(offsets, end_sites))
