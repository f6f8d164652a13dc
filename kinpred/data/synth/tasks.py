"""The maneuver families of Table I, one function each, in a scene frame (the receiver's furniture).

Every family follows the same causal chain (see :mod:`coupling`): the caregiver reaches contact points
on the receiver (``reach``), prepares, then pulls (``drive``); the receiver follows the pull after a
reaction delay (``progress``) and its upper body follows the caregiver's visible trunk motion a reaction
lag later (:func:`receiver_response`); the caregiver's trunk keeps the contact points in reach, a tracking
lag behind, and its feet step when the receiver's body moves away, so each agent's future depends on the
other's past. The coupling scales the responses; at coupling 0 the receiver keeps its own time
(:func:`couple_signals`), its upper body answers the caregiver's motion of half a take away, and the caregiver's
trunk and steps follow its own plan (:func:`caregiver_view`).

Scene frames: y up, floor at y = 0. Chair: the receiver sits facing +Z, hips above the origin. Bed: along
X, edge at z = 0, mattress at z < 0. Floor: the receiver lies head towards -Z. :mod:`dataset` turns and
shifts each take to a random heading and placement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from kinpred.data.synth.anthropometry import Subject
from kinpred.data.synth.coupling import (contact_points, elbow_poles, facing, hands_to_nearest, heading_towards,
                                         lean_to_reach, receiver_hands, resting_hands, shoulders)
from kinpred.data.synth.poses import (J, BodyTargets, Pose, fit_pelvis_to_feet, rot_x, rot_y, solve_body,
                                      with_arms)
from kinpred.data.synth.profiles import (delayed, delayed_follow, first_order_lag, high_passed, lerp, ramp,
                                         smooth_noise, smoothstep)

CHAIR_SEAT_RANGE_M = (0.4699, 0.5461)   # Table/Sec. III of the paper
BED_HEIGHT_M = 0.4572


@dataclass(frozen=True)
class Liveliness:
    """Amplitudes of the motion around the maneuver: idle sway, head and hand movement, scaled per take."""

    spine_deg: float = 5.0
    head_deg: float = 12.0
    sway_m: float = 0.025
    free_hand_m: float = 0.10
    held_hand_m: float = 0.02
    timescale_s: float = 0.45
    maneuver: float = 1.0       # scales the receiver's forward lean and the caregiver's pull


# Caregivers move more than receivers around the maneuver (they adjust, look, shift their weight); a
# receiver's own motion is small (0.4 x the defaults), most of its upper body's motion is its response to
# the caregiver (receiver_response). The amplitudes are calibrated so Zero-Vel / Const-Vel errors land near
# the paper's (see calibration.py).
CAREGIVER = Liveliness(spine_deg=10.0, head_deg=13.0, sway_m=0.05, free_hand_m=0.2, held_hand_m=0.045)
RECEIVER = Liveliness(spine_deg=2.0, head_deg=4.8, sway_m=0.01, free_hand_m=0.04, held_hand_m=0.008)
# At coupling 1, while in contact, the share of the receiver's own trunk lean the caregiver's trunk takes on
# (pushed and pulled through its hands, see coupled_idle) and the caregiver's backward pelvis shift (m)
# while its pull leads (the cue the receiver reacts to, see caregiver_body; it grows no further above
# coupling 1: at twice the shift a hand lost the receiver's body, 30 cm away).
TRANSMITTED_LEAN = 1.0
PULL_SHIFT_M = 0.08
# The reaction lag (s) of a take: the caregiver takes on the receiver's lean and the receiver's upper body
# responds to the caregiver's trunk this much later.
REACTION_LAG_S = (0.25, 0.4)
# At coupling 1, the receiver's upper body takes on this multiple of the caregiver's visible trunk motion
# (receiver_response), smoothed by a first-order lag (s: without it the receiver's motion is too jerky for
# the Const-Vel calibration, CR above CG); the caregiver's trunk tracks the receiver's contact points this
# much later (s, caregiver_view).
RESPONSE_GAIN = 3.0
RESPONSE_SMOOTHING_S = 0.15
TRACKING_LAG_S = 0.25
# (caregiver, receiver) liveliness of a take.
Roles = tuple[Liveliness, Liveliness]


@dataclass(frozen=True)
class Timeline:
    """Event times (s) of a take: reach, contact, pull, reaction, release, end."""

    reach_start: float
    reach_duration: float
    prepare: float
    pull_duration: float
    delay: float
    follow_time_constant: float
    release: float          # np.inf: the caregiver keeps holding
    end: float
    receiver_prepare: float  # the receiver's own wait after contact, kept where it follows no pull (coupling < 1)

    @property
    def contact(self) -> float:
        return self.reach_start + self.reach_duration

    @property
    def pull_start(self) -> float:
        return self.contact + self.prepare

    @property
    def receiver_start(self) -> float:
        """When the receiver's own movement (coupling 0) starts, before its reaction delay."""
        return self.contact + self.receiver_prepare


def sample_timeline(rng: np.random.Generator, pull_s: float, before_s: float, after_s: float,
                    coupling: float) -> Timeline:
    """Phase durations around the means ``pull_s`` (the movement), ``before_s`` (idle), ``after_s``; the
    receiver's reaction delay (0.4-1.0 s at coupling 0, 0.27-0.67 s at 1) shortens as ``coupling`` grows (a
    prompter response to the pull). The receiver's own preparation, as long as the caregiver's on average, is
    drawn from a stream of its own (``rng``'s, jumped), so that ``rng``'s draws and every take at coupling >= 1
    are as without it."""
    own_clock = np.random.Generator(rng.bit_generator.jumped())
    speed = rng.lognormal(0.0, 0.2)
    reach_start = before_s * rng.uniform(0.5, 1.5)
    reach = rng.uniform(0.9, 1.8) * speed
    prepare = rng.uniform(0.3, 1.0)
    pull = pull_s * speed * rng.uniform(0.8, 1.2)
    slowest_delay = rng.uniform(0.4, 1.0)  # at coupling 0; the take's duration does not depend on coupling
    moved_by = reach_start + reach + prepare + slowest_delay + pull
    delay = slowest_delay / (1.0 + 0.5 * coupling)
    release = moved_by + rng.uniform(0.8, 2.0) if rng.random() < 0.5 else np.inf
    return Timeline(reach_start, reach, prepare, pull, delay, rng.uniform(0.15, 0.4), release,
                    moved_by + after_s * rng.uniform(0.7, 1.3), own_clock.uniform(0.3, 1.0))


@dataclass
class Couple:
    """Time signals shared by both agents of a take, (F,) each."""

    times: np.ndarray
    reach: np.ndarray       # caregiver's hands: 0 at rest, 1 on the contact points
    drive: np.ndarray       # caregiver's pull, 0 -> 1
    progress: np.ndarray    # receiver's movement, 0 -> 1, follows the drive after the delay (below coupling 1
                            # partly its own clock)
    engage: np.ndarray      # receiver's hands: 0 at rest, 1 holding the caregiver
    contact_frame: int


def couple_signals(timeline: Timeline, fps: float, coupling: float) -> Couple:
    """The take's signals. The receiver follows the caregiver's pull at coupling >= 1 and its own clock (the same
    movement from its own start, ``timeline.receiver_start``) at 0, a blend between: at 0 the pull, which times
    the caregiver's own plan (:func:`caregiver_view`), is no common cause that the receiver's rise would reveal."""
    times = np.arange(int(round(timeline.end * fps)) + 1) / fps
    release = 1.0 - ramp(times, timeline.release, 1.0)
    reach = ramp(times, timeline.reach_start, timeline.reach_duration) * release
    drive = ramp(times, timeline.pull_start, timeline.pull_duration)
    own = ramp(times, timeline.receiver_start, timeline.pull_duration)
    followed = drive if coupling >= 1.0 else own + coupling * (drive - own)
    progress = delayed_follow(followed, fps, timeline.delay, timeline.follow_time_constant)
    engage = ramp(times, timeline.contact + 0.5 * timeline.delay, 0.8) * release
    return Couple(times, reach, drive, progress, engage, int(round(timeline.contact * fps)))


def time_of(signal: np.ndarray, times: np.ndarray, level: float) -> float:
    """First time a rising (F,) ``signal`` reaches ``level`` (the last time if it never does)."""
    index = int(np.searchsorted(signal, level))
    return float(times[min(index, len(times) - 1)])


# The reaction the caregiver plans with where it does not follow the receiver (coupling 0): the means of
# sample_timeline's delay (at coupling 0) and follow time constant.
PLANNED_DELAY_S = 0.7
PLANNED_TIME_CONSTANT_S = 0.275
# How smoothly (s) the caregiver's re-timed view of the receiver joins the actual one around the movement.
RETIME_SMOOTHING_S = 0.25
# The receiver's idle sway (s) a caregiver that does not follow it (coupling 0) smooths out of its lean target.
PLANNED_SMOOTHING_S = 0.5


def caregiver_view(couple: Couple, target: np.ndarray, fps: float, coupling: float) -> tuple[np.ndarray, np.ndarray]:
    """(F,) the receiver's progress the caregiver's steps follow and (F, 3) the point its trunk leans towards,
    from the receiver's actual ``target`` (F, 3) (the middle of the contact points).

    At coupling >= 1 the actual progress and the actual point TRACKING_LAG_S later. At 0 the caregiver's own
    plan: the progress it expects from its pull (the drive after the mean reaction delay), which tells nothing
    of this receiver's own delay, and the point at that progress without the receiver's idle sway (low-passed
    over PLANNED_SMOOTHING_S), so that its trunk and steps answer nothing the receiver does; a blend in
    between. Its hands hold the actual points.
    """
    tracked = delayed(target, fps, TRACKING_LAG_S)
    if coupling >= 1.0:
        return couple.progress, tracked
    planned = delayed_follow(couple.drive, fps, PLANNED_DELAY_S / (1.0 + 0.5 * coupling), PLANNED_TIME_CONSTANT_S)
    seen = planned + coupling * (couple.progress - planned)
    smooth = gaussian_filter1d(target, PLANNED_SMOOTHING_S * fps, axis=0, mode="nearest")
    planned_target = at_progress(smooth, couple.progress, seen, fps)
    return seen, planned_target + coupling * (tracked - planned_target)


def at_progress(signal: np.ndarray, progress: np.ndarray, wanted: np.ndarray, fps: float) -> np.ndarray:
    """(F, ...) ``signal`` (F, ...), e.g. a point on the receiver's body, seen at the receiver's progress
    ``wanted`` (F,) instead of its actual, non-decreasing ``progress`` (F,): each frame reads the frame where the
    actual progress reaches the wanted one, by linear interpolation. Outside the movement (``wanted`` at the
    progress's first or last value) a frame reads itself, the time shift joining smoothly (RETIME_SMOOTHING_S)."""
    frames = np.arange(len(progress), dtype=np.float64)
    increasing = progress + 1e-9 * frames  # np.interp needs increasing points where progress is flat
    moving = (wanted > progress[0] + 1e-6) & (wanted < progress[-1] - 1e-6)
    shift = np.where(moving, np.interp(wanted, increasing, frames) - frames, 0.0)
    shift = gaussian_filter1d(shift, RETIME_SMOOTHING_S * fps, mode="nearest")
    source = np.clip(frames + shift, 0.0, len(frames) - 1.0)
    low = np.floor(source).astype(int)
    high = np.minimum(low + 1, len(frames) - 1)
    weight = (source - low).reshape((-1,) + (1,) * (signal.ndim - 1))
    return signal[low] + weight * (signal[high] - signal[low])


def idle_amplitude(live: Liveliness) -> np.ndarray:
    """(4, 1) std (radians) of the idle sway of Spine, Spine1 (trunk) and Neck, Head (looking around)."""
    return np.deg2rad(np.array([live.spine_deg, live.spine_deg, live.head_deg, live.head_deg]))[:, None]


def idle_spine(rng: np.random.Generator, frames: int, fps: float, live: Liveliness) -> np.ndarray:
    """(F, 4, 3) ZXY angles (radians) of one agent's idle sway on its own."""
    return idle_amplitude(live) * smooth_noise(rng, frames, fps, (4, 3), live.timescale_s)


def lean_vector(angles: np.ndarray, yaw: np.ndarray, trunk: float) -> np.ndarray:
    """(F, 3) horizontal world displacement of the shoulders that spine angles (F, 4, 3) ZXY lean them by.

    Small angles: Spine + Spine1 flexion (X) moves them forward, lateral bend (Z) to the agent's right;
    yaw: (F,) the agent's heading; trunk: pelvis-to-shoulder length (m).
    """
    forward, left = facing(yaw), facing(yaw + np.pi / 2)
    flexion, bend = angles[:, :2, 1].sum(axis=1), angles[:, :2, 0].sum(axis=1)
    return trunk * (flexion[:, None] * forward - bend[:, None] * left)


def lean_angles(displacement: np.ndarray, yaw: np.ndarray, trunk: float) -> np.ndarray:
    """(F, 4, 3) spine angles that lean the shoulders by ``displacement`` (F, 3): :func:`lean_vector`'s inverse,
    shared equally by Spine and Spine1."""
    forward, left = facing(yaw), facing(yaw + np.pi / 2)
    angles = np.zeros((len(displacement), 4, 3))
    angles[:, :2, 1] = 0.5 * np.sum(displacement * forward, axis=-1, keepdims=True) / trunk
    angles[:, :2, 0] = -0.5 * np.sum(displacement * left, axis=-1, keepdims=True) / trunk
    return angles


def lean_strength(coupling: float) -> float:
    """How strongly an agent takes on its partner's motion at ``coupling``: 2C / (1 + C), so C at 0 and 1 and
    growing more slowly above (4/3 at C = 2): with C itself, at C = 2 a caregiver hand came 0.27 m from the
    receiver's body (0.21 m at C <= 1) on the tiny preset's side-assist take, with 2C / (1 + C) 0.23 m
    (generator version 2)."""
    return 2.0 * coupling / (1.0 + coupling)


def coupled_idle(rng: np.random.Generator, couple: Couple, fps: float, live: Roles, coupling: float,
                 lag_s: float, yaws: tuple[np.ndarray, np.ndarray],
                 trunks: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, 4, 3) idle spine angles of caregiver and receiver and the caregiver's own (F, 3) pelvis sway (world
    frame, for :func:`caregiver_body`).

    Each agent sways on its own; while in contact (``couple.reach``) the caregiver's trunk also takes on
    ``lean_strength(coupling) * TRANSMITTED_LEAN`` of the receiver's own lean ``lag_s`` later, as the same
    displacement in the world (its hands feel the receiver move). The receiver's answer to the caregiver is
    :func:`receiver_response`, to what the caregiver's body shows. yaws: each agent's (F,) heading; trunks:
    their pelvis-to-shoulder lengths (m).
    """
    frames = len(couple.times)
    cg_own, cr_own = (idle_spine(rng, frames, fps, role) for role in live)
    cg_sway = live[0].sway_m * smooth_noise(rng, frames, fps, (3,), 1.5 * live[0].timescale_s) * np.array(
        [1.0, 0.3, 1.0])
    felt = delayed(lean_vector(cr_own, yaws[1], trunks[1]), fps, lag_s)
    weight = (lean_strength(coupling) * TRANSMITTED_LEAN * couple.reach)[:, None]
    return cg_own + lean_angles(weight * felt, yaws[0], trunks[0]), cr_own, cg_sway


def receiver_response(cg_body: Pose, responsive: np.ndarray, fps: float, lag_s: float,
                      coupling: float) -> np.ndarray:
    """(F, 3) the world displacement the receiver's upper body takes on: what the caregiver's solved body shows
    of its trunk's motion (its neck over its pelvis, horizontal, minus its trailing 0.5 s mean: the motion,
    not the posture) ``lag_s`` later, RESPONSE_GAIN * max(lean_strength(coupling), 1) times, smoothed over
    RESPONSE_SMOOTHING_S; ``responsive`` (F,): 1 sitting or standing, 0 lying (a lying trunk does not follow).

    The caregiver guides (its hands on the receiver, or in sight) and the receiver follows a reaction later,
    at every frame, so that a linear map of the caregiver's visible joints can read it (a response confined to
    contact could not: one coefficient for windows with and without it). Below coupling 1 a share 1 - C of the
    motion it follows is the caregiver's of half a take away (rolled by half the frames): at coupling 0 the
    receiver moves as much as at 1, answering nobody a window shows.
    """
    trunk = cg_body.positions[:, J["Neck"]] - cg_body.positions[:, J["Hips"]]
    trunk[:, 1] = 0.0
    motion = high_passed(trunk, fps, 0.5)
    if coupling < 1.0:
        motion = coupling * motion + (1.0 - coupling) * np.roll(motion, len(motion) // 2, axis=0)
    motion = delayed(motion, fps, lag_s)
    strength = RESPONSE_GAIN * max(lean_strength(coupling), 1.0)
    return strength * responsive[:, None] * first_order_lag(motion, fps, RESPONSE_SMOOTHING_S)


def with_response(build, rng: np.random.Generator, responsive: np.ndarray, fps: float, lag_s: float,
                  coupling: float) -> tuple[Pose, Pose, np.ndarray]:
    """(receiver, caregiver) bodies without arms from ``build(response)`` (response: (F, 3) world
    displacement of the receiver's upper body), the receiver responding to the caregiver
    (:func:`receiver_response`), and that (F, 3) response.

    Built twice with the same random draws: first with no response (zeros), for the caregiver's body it answers,
    then with it. The take keeps the second caregiver, which also tracks the responding receiver (0.25 s late);
    the response answers the first, a difference left alone (three passes gave the same probe figures).
    """
    state = rng.bit_generator.state
    _, cg_body = build(np.zeros((len(responsive), 3)))
    response = receiver_response(cg_body, responsive, fps, lag_s, coupling)
    rng.bit_generator.state = state
    cr_body, cg_body = build(response)
    return cr_body, cg_body, response


# Soft limits (radians) of each Euler angle of Spine, Spine1, Neck, Head: well inside the ranges of motion.
SPINE_SOFT_LIMITS = np.deg2rad(np.array([[35.0], [35.0], [40.0], [40.0]]))


def spine_angles(flexion: np.ndarray, idle: np.ndarray, look_up: float = 0.35) -> np.ndarray:
    """(F, 4, 3) spine chain angles: ``flexion`` (F,) over Spine and Spine1, neck/head looking ``look_up`` back,
    plus ``idle`` sway, each angle passed through a smooth tanh limit (SPINE_SOFT_LIMITS)."""
    angles = idle.copy()
    angles[:, 0, 1] += 0.30 * flexion
    angles[:, 1, 1] += 0.25 * flexion
    angles[:, 2, 1] -= 0.6 * look_up * flexion
    angles[:, 3, 1] -= 0.4 * look_up * flexion
    return SPINE_SOFT_LIMITS * np.tanh(angles / SPINE_SOFT_LIMITS)


def foot_steps(times: np.ndarray, start: np.ndarray, end: np.ndarray, step_times: np.ndarray,
               duration: float, lift: float) -> np.ndarray:
    """(F, 2, 3) positions of two feet stepping from ``start`` to ``end`` (2, 3), foot k at ``step_times[k]``.

    A foot stays planted before and after its step (no sliding) and lifts ``lift`` m in between.
    """
    feet = np.empty((len(times), 2, 3))
    for foot in range(2):
        phase = np.clip((times - step_times[foot]) / duration, 0.0, 1.0)
        feet[:, foot] = lerp(start[foot], end[foot], smoothstep(phase))
        feet[:, foot, 1] += lift * np.sin(np.pi * phase)
    return feet


def stance_feet(center: np.ndarray, yaw: float, width: float, stagger: float, ankle_height: float) -> np.ndarray:
    """(2, 3) left and right ankle positions of a stance centred on ``center`` (3,) facing ``yaw``."""
    forward, left = facing(np.array([yaw]))[0], facing(np.array([yaw + np.pi / 2]))[0]
    feet = np.stack([center + left * width / 2 + forward * stagger / 2,
                     center - left * width / 2 - forward * stagger / 2])
    feet[:, 1] = ankle_height
    return feet


def standing_body(subject: Subject, feet: np.ndarray, foot_yaw: np.ndarray, yaw: np.ndarray,
                  pelvis: np.ndarray, flexion: np.ndarray, idle: np.ndarray, sway: np.ndarray) -> BodyTargets:
    """Body targets of an agent on its feet: ankles (F, 2, 3) planted or stepping, heading ``yaw`` (F,),
    pelvis (F, 3) and trunk ``flexion`` (F,) (e.g. from :func:`lean_to_reach`), idle spine (F, 4, 3) and
    pelvis ``sway`` (F, 3); the pelvis is lowered where the legs could not reach the feet."""
    pelvis_rotation = rot_y(yaw) @ rot_x(0.45 * flexion)
    knees = np.einsum("fij,sj->fsi", rot_y(yaw), np.array([[0.2, 0.0, 1.0], [-0.2, 0.0, 1.0]]))
    body = BodyTargets(pelvis + sway, pelvis_rotation, spine_angles(flexion, idle), feet,
                       rot_y(foot_yaw), knees)
    return fit_pelvis_to_feet(subject, body)


def caregiver_body(cg: Subject, couple: Couple, feet: np.ndarray, foot_yaw: np.ndarray, target: np.ndarray,
                   pull_back: float, idle: np.ndarray, sway: np.ndarray, live: Liveliness,
                   coupling: float) -> BodyTargets:
    """The caregiver's trunk and legs: upright until it reaches, then leaning to keep ``target`` (F, 3)
    (the middle of its contact points) in reach; leans back by up to ``pull_back`` (radians) and shifts its
    pelvis back while its pull leads the receiver's progress (the cue the receiver reacts to, scaled by
    ``coupling`` up to 1: none at 0); ``idle`` (F, 4, 3) spine sway, ``sway`` (F, 3) pelvis sway."""
    stance = feet.mean(axis=1)
    stance[:, 1] = 0.0
    yaw = np.unwrap(heading_towards(stance, target))
    leaning, flexion = lean_to_reach(cg, stance, target, yaw)
    upright = stance.copy()
    upright[:, 1] = cg.standing_pelvis_height()
    lead = np.clip(couple.drive - couple.progress, 0.0, 1.0) * couple.reach
    lead = lead / max(float(lead.max()), 1e-6)
    cue = min(coupling, 1.0) * lead
    pelvis = lerp(upright, leaning, couple.reach) - facing(yaw) * (PULL_SHIFT_M * cue)[:, None]
    flexion = couple.reach * flexion - live.maneuver * pull_back * cue
    return standing_body(cg, feet, foot_yaw, yaw, pelvis, flexion, idle, sway)


def finish_arms(style: str, cg_body: Pose, cr_body: Pose, cr_rest: np.ndarray, couple: Couple, near_side: str,
                rng: np.random.Generator, live: Roles, fps: float, response: np.ndarray) -> tuple[Pose, Pose]:
    """Both agents' arms: the receiver's hands hold the caregiver, the caregiver's hands the receiver; the
    receiver's hands that hold nothing move with its upper body's ``response`` (F, 3)."""
    frames = len(couple.times)
    cg_live, cr_live = live
    cr_wrists = receiver_hands(style, cr_body, cg_body, cr_rest, couple.engage, couple.contact_frame)
    held = couple.engage[:, None, None] if style not in ("full", "axilla") else 0.0
    free = cr_live.free_hand_m * (1.0 - held) + cr_live.held_hand_m * held
    cr_wrists = (cr_wrists + free * smooth_noise(rng, frames, fps, (2, 3), cr_live.timescale_s)
                 + (1.0 - held) * response[:, None])
    cr = with_arms(cr_body, above_floor(cr_wrists), elbow_poles(cr_body, outward=1.0, back=0.0))
    if style == "lever":
        points = np.stack([cr.positions[:, 8], cr.positions[:, 12]], axis=1)  # the receiver's wrists
    else:
        points = contact_points(style, cr, near_side)
    points = hands_to_nearest(points, shoulders(cg_body), couple.contact_frame)
    rest = resting_hands(cg_body, "sides")
    wobble = smooth_noise(rng, frames, fps, (2, 3), cg_live.timescale_s)
    reach = couple.reach[:, None, None]
    cg_wrists = lerp(rest, points, couple.reach) + (cg_live.free_hand_m * (1 - reach) + cg_live.held_hand_m * reach) * wobble
    outward = 0.9 if style == "hug" else 0.5
    return with_arms(cg_body, above_floor(cg_wrists), elbow_poles(cg_body, outward)), cr


def above_floor(wrists: np.ndarray, clearance: float = 0.05) -> np.ndarray:
    """(F, 2, 3) wrist targets raised to at least ``clearance`` m above the floor."""
    raised = wrists.copy()
    raised[..., 1] = np.maximum(raised[..., 1], clearance)
    return raised


def lean_target(style: str, cr_body: Pose, near_side: str) -> np.ndarray:
    """(F, 3) the point the caregiver's trunk leans towards: the middle of its future contact points."""
    if style == "lever":  # the grips lie in front of the receiver's chest (Spine1), a little lower
        return cr_body.positions[:, 2] + np.array([0.0, -0.12 * cr_body.subject.height, 0.0])
    return contact_points(style, cr_body, near_side).mean(axis=1)


def caregiver_steps(times: np.ndarray, progress: np.ndarray, feet0: np.ndarray, shift: np.ndarray,
                    rng: np.random.Generator, coupling: float) -> np.ndarray:
    """(F, 2, 3) caregiver feet that step by ``shift`` (3,) as the receiver's progress passes ~0.45 and ~0.65,
    each ``coupling`` times 0.15-0.35 s later (the caregiver reacting to the receiver's move)."""
    first = rng.integers(2)
    step_times = np.empty(2)
    step_times[first] = time_of(progress, times, rng.uniform(0.35, 0.5))
    step_times[1 - first] = time_of(progress, times, rng.uniform(0.6, 0.75))
    step_times += coupling * rng.uniform(0.15, 0.35, size=2)
    return foot_steps(times, feet0, feet0 + shift, step_times, rng.uniform(0.5, 0.8), rng.uniform(0.05, 0.09))


@dataclass(frozen=True)
class CaregiverStance:
    """Where and how a family's caregiver stands to assist: its feet around ``center`` (3,) ``width`` m apart,
    staggered by ``stagger`` m, stepping by ``shift`` (3,) as the receiver rises, facing ``yaw`` (None: towards
    the receiver's contact points), leaning back by up to ``pull_back`` radians while it pulls."""

    center: np.ndarray
    width: float
    stagger: float
    shift: np.ndarray
    pull_back: float
    yaw: float | None = None


def assisting_caregiver(cg: Subject, couple: Couple, cr_body: Pose, style: str, near_side: str,
                        stance: CaregiverStance, idle: np.ndarray, sway: np.ndarray, rng: np.random.Generator,
                        live: Liveliness, fps: float, coupling: float) -> Pose:
    """The caregiver's solved trunk and legs (every family's): it keeps the receiver's contact points
    (:func:`lean_target`, as :func:`caregiver_view` sees them) in reach from ``stance`` and steps as the receiver
    rises; ``idle`` (F, 4, 3) and ``sway`` (F, 3) from :func:`coupled_idle`."""
    seen, target = caregiver_view(couple, lean_target(style, cr_body, near_side), fps, coupling)
    yaw = heading_towards(stance.center[None], target[:1])[0] if stance.yaw is None else stance.yaw
    feet0 = stance_feet(stance.center, yaw, stance.width, stance.stagger, cg.ankle_height)
    feet = caregiver_steps(couple.times, seen, feet0, stance.shift, rng, coupling)
    return solve_body(cg, caregiver_body(cg, couple, feet, np.full((len(couple.times), 2), yaw), target,
                                         stance.pull_back, idle, sway, live, coupling))


# ----------------------------------------------------------------------------------------------- families

def sit_to_stand(cg: Subject, cr: Subject, style: str, rng: np.random.Generator, fps: float,
                 live: Roles, coupling: float) -> tuple[Pose, Pose]:
    """Task 1: the receiver rises from a chair (seat 46.99-54.61 cm); side assist, lever or front (hug)."""
    tl = sample_timeline(rng, pull_s=2.6, before_s=1.2, after_s=3.1, coupling=coupling)
    couple = couple_signals(tl, fps, coupling)
    lag = rng.uniform(*REACTION_LAG_S)
    times, p = couple.times, couple.progress
    h = cr.height
    seat = rng.uniform(*CHAIR_SEAT_RANGE_M)
    feet_z = cr.length("LeftLeg") - rng.uniform(0.03, 0.12)
    toe_out = np.deg2rad(rng.uniform(4.0, 15.0))
    cr_feet = np.array([[s * (0.052 * h + rng.uniform(0.01, 0.06)), cr.ankle_height, feet_z] for s in (1, -1)])
    seated = np.array([0.0, seat + 0.075 * h, 0.0])
    standing = np.array([0.0, cr.standing_pelvis_height(), feet_z - rng.uniform(0.0, 0.05)])
    lean = np.deg2rad(rng.uniform(30.0, 50.0)) * live[1].maneuver
    flexion = (lean * smoothstep(p / 0.35) * (1.0 - smoothstep((p - 0.45) / 0.5))
               + np.deg2rad(rng.uniform(0.0, 10.0)) * (1.0 - p))
    pelvis = np.empty((len(times), 3))
    pelvis[:, 0] = 0.0
    pelvis[:, 1] = lerp(seated[1], standing[1], smoothstep((p - 0.33) / 0.62))
    pelvis[:, 2] = lerp(seated[2], standing[2], smoothstep((p - 0.2) / 0.75))
    near_side = "Right"
    if style == "side":
        center = np.array([-rng.uniform(0.45, 0.65), 0.0, rng.uniform(0.0, 0.3)])
        shift = np.array([0.0, 0.0, standing[2] * rng.uniform(0.6, 1.0)])
    else:
        gap = rng.uniform(0.35, 0.5) if style == "hug" else rng.uniform(0.45, 0.65)
        center = np.array([rng.uniform(-0.1, 0.1), 0.0, feet_z + gap])
        shift = np.array([rng.uniform(-0.05, 0.05), 0.0, rng.uniform(0.15, 0.3)])
    yaws = (np.full(len(times), heading_towards(center[None], seated[None])[0]), np.zeros(len(times)))
    cg_idle, cr_idle, cg_sway = coupled_idle(rng, couple, fps, live, coupling, lag, yaws,
                                             (cg.trunk_length, cr.trunk_length))

    def build(response):
        idle = cr_idle + lean_angles(response, yaws[1], cr.trunk_length)
        cr_body = seated_receiver(cr, times, pelvis, flexion, cr_feet, np.array([toe_out, -toe_out]), idle,
                                  rng, live[1], fps)
        stance = CaregiverStance(center, width=rng.uniform(0.22, 0.38), stagger=rng.uniform(-0.15, 0.15), shift=shift,
                                 pull_back=np.deg2rad(15.0 if style == "lever" else 6.0))
        return cr_body, assisting_caregiver(cg, couple, cr_body, style, near_side, stance, cg_idle, cg_sway, rng,
                                            live[0], fps, coupling)

    cr_body, cg_body, response = with_response(build, rng, np.ones(len(times)), fps, lag, coupling)
    return finish_arms(style, cg_body, cr_body, resting_hands(cr_body, "thighs"), couple, near_side, rng, live, fps,
                       response)


def seated_receiver(cr: Subject, times: np.ndarray, pelvis: np.ndarray, flexion: np.ndarray, feet: np.ndarray,
                    foot_yaw: np.ndarray, idle: np.ndarray, rng: np.random.Generator, live: Liveliness,
                    fps: float) -> Pose:
    """The receiver's trunk and legs from a pelvis path (F, 3), trunk flexion (F,) and idle spine sway
    (F, 4, 3), feet planted (2, 3)."""
    frames = len(times)
    sway = 0.3 * live.sway_m * smooth_noise(rng, frames, fps, (3,), 1.5 * live.timescale_s) * np.array([1.0, 0.2, 1.0])
    body = BodyTargets(pelvis + sway, rot_x(0.45 * flexion), spine_angles(flexion, idle),
                       np.broadcast_to(feet, (frames, 2, 3)).copy(), rot_y(np.broadcast_to(foot_yaw, (frames, 2))),
                       np.broadcast_to(np.array([[0.2, 0.0, 1.0], [-0.2, 0.0, 1.0]]), (frames, 2, 3)).copy())
    return solve_body(cr, fit_pelvis_to_feet(cr, body))


def lay_to_sit(cg: Subject, cr: Subject, style: str, rng: np.random.Generator, fps: float,
               live: Roles, coupling: float) -> tuple[Pose, Pose]:
    """Task 2: the receiver sits up from lying on a bed (45.72 cm) to sitting on its edge; full assist,
    side assist or front (hug)."""
    tl = sample_timeline(rng, pull_s=6.5, before_s=2.0, after_s=7.2, coupling=coupling)
    couple = couple_signals(tl, fps, coupling)
    lag = rng.uniform(*REACTION_LAG_S)
    times, p = couple.times, couple.progress
    frames, h = len(times), cr.height
    lying = np.array([rng.uniform(-0.1, 0.1), BED_HEIGHT_M + 0.055 * h, -rng.uniform(0.3, 0.4)])
    sitting = np.array([lying[0] + rng.uniform(0.0, 0.15), BED_HEIGHT_M + 0.075 * h, -rng.uniform(0.1, 0.16)])
    sit_up = smoothstep(p / 0.75)
    pitch = np.deg2rad(-90.0) * (1.0 - sit_up) + np.deg2rad(rng.uniform(0.0, 10.0)) * sit_up
    yaw = np.deg2rad(90.0) * (1.0 - smoothstep((p - 0.15) / 0.8))
    curl = np.deg2rad(rng.uniform(10.0, 25.0)) * live[1].maneuver * np.sin(np.pi * np.clip(p / 0.8, 0.0, 1.0))
    pelvis = lerp(lying, sitting, smoothstep((p - 0.1) / 0.85))
    rotation = rot_y(yaw) @ rot_x(pitch)
    leg = 0.025 * h + 0.96 * cr.leg_length
    spread = 0.06 * h
    feet_lying = np.array([[lying[0] + leg, BED_HEIGHT_M + 0.05, lying[2] - s * spread] for s in (1, -1)])
    feet_z = rng.uniform(0.18, 0.28)
    feet_sitting = np.array([[sitting[0] + s * spread, cr.ankle_height, feet_z] for s in (1, -1)])
    # The feet first slide off the mattress at its height, then go down to the floor.
    swing = smoothstep((p - 0.15) / 0.75)
    feet = lerp(feet_lying, feet_sitting, smoothstep(swing / 0.7))
    feet[..., 1] = lerp(feet_lying[:, 1], feet_sitting[:, 1], smoothstep((swing - 0.5) / 0.5))
    toe_out = np.deg2rad(rng.uniform(4.0, 15.0))
    foot_yaw = np.deg2rad(90.0) * (1.0 - swing)[:, None] + np.array([toe_out, -toe_out]) * swing[:, None]
    foot_rotation = rot_y(foot_yaw) @ rot_x(np.deg2rad(-80.0) * (1.0 - swing))[:, None]
    # Knees up while lying, forward and up once sitting.
    knees = np.einsum("fij,sj->fsi", rotation, np.array([[0.2, 0.3, 1.0], [-0.2, 0.3, 1.0]])) + np.array([0, 0.8, 0])
    near_side = "Right"
    center = np.array([lying[0] - rng.uniform(0.0, 0.25), 0.0, rng.uniform(0.32, 0.45)])
    yaws = (np.full(frames, heading_towards(center[None], lying[None])[0]), yaw)
    cg_idle, cr_idle, cg_sway = coupled_idle(rng, couple, fps, live, coupling, lag, yaws,
                                             (cg.trunk_length, cr.trunk_length))

    def build(response):
        idle = cr_idle * (0.2 + 0.8 * sit_up)[:, None, None] + lean_angles(response, yaw, cr.trunk_length)
        cr_body = solve_body(cr, BodyTargets(pelvis, rotation, spine_angles(curl, idle), feet, foot_rotation, knees))
        stance = CaregiverStance(center, width=rng.uniform(0.25, 0.4), stagger=rng.uniform(-0.15, 0.15),
                                 shift=np.array([rng.uniform(-0.05, 0.1), 0.0, rng.uniform(0.1, 0.25)]),
                                 pull_back=np.deg2rad(10.0 if style == "hug" else 5.0))
        return cr_body, assisting_caregiver(cg, couple, cr_body, style, near_side, stance, cg_idle, cg_sway, rng,
                                            live[0], fps, coupling)

    cr_body, cg_body, response = with_response(build, rng, sit_up, fps, lag, coupling)
    rest = resting_hands(cr_body, "chest" if style == "full" else "sides")
    return finish_arms(style, cg_body, cr_body, rest, couple, near_side, rng, live, fps, response)


def lay_to_stand(cg: Subject, cr: Subject, rng: np.random.Generator, fps: float,
                 live: Roles, coupling: float) -> tuple[Pose, Pose]:
    """Task 3: the receiver rises from lying on the floor to standing, the caregiver lifting from behind
    under the arms (full assist)."""
    tl = sample_timeline(rng, pull_s=7.0, before_s=1.5, after_s=3.0, coupling=coupling)
    couple = couple_signals(tl, fps, coupling)
    lag = rng.uniform(*REACTION_LAG_S)
    times, p = couple.times, couple.progress
    frames, h = len(times), cr.height
    floor_pelvis = 0.065 * h
    feet_z = rng.uniform(0.36, 0.44) * h / 1.69
    lean = np.deg2rad(rng.uniform(25.0, 40.0)) * live[1].maneuver
    sit_up = smoothstep(p / 0.45)
    # Both face +Z: the caregiver lifts from behind the receiver.
    cg_idle, cr_idle, cg_sway = coupled_idle(rng, couple, fps, live, coupling, lag, (np.zeros(frames),) * 2,
                                             (cg.trunk_length, cr.trunk_length))
    trunk_lean = lean * sit_up * (1.0 - smoothstep((p - 0.7) / 0.3))
    # Sitting on the floor the lean is in the spine (the pelvis stays upright); rising, the pelvis tilts too.
    pelvis_share = 0.15 + 0.3 * smoothstep((p - 0.5) / 0.2)
    pitch = np.deg2rad(-90.0) * (1.0 - sit_up) + pelvis_share * trunk_lean
    pelvis = np.empty((frames, 3))
    pelvis[:, 0] = 0.0
    rise = smoothstep((p - 0.5) / 0.5)
    pelvis[:, 2] = (feet_z - 0.03) * rise
    pelvis[:, 1] = lerp(floor_pelvis, cr.standing_pelvis_height(), rise)
    leg = 0.025 * h + 0.96 * cr.leg_length
    spread = 0.055 * h
    draw = smoothstep((p - 0.1) / 0.35)
    feet = lerp(np.array([[s * spread, 0.05, leg] for s in (1, -1)]),
                np.array([[s * (spread + 0.03), cr.ankle_height, feet_z] for s in (1, -1)]), draw)
    foot_rotation = np.broadcast_to(rot_x(np.deg2rad(-80.0) * (1.0 - draw))[:, None], (frames, 2, 3, 3))
    # Knees forward and up: up while the legs lie along +Z or are drawn in, forward once standing.
    knees = np.broadcast_to(np.array([[0.2, 0.6, 1.0], [-0.2, 0.6, 1.0]]), (frames, 2, 3))

    def build(response):
        # Lying, the head rests on the floor: little idle motion, chin slightly tucked.
        idle = (cr_idle * (0.2 + 0.8 * sit_up)[:, None, None]
                + lean_angles(response, np.zeros(frames), cr.trunk_length))
        angles = spine_angles((1.0 - pelvis_share) * trunk_lean / 0.55, idle)
        angles[:, 2, 1] += np.deg2rad(12.0) * (1.0 - sit_up)
        cr_body = solve_body(cr, BodyTargets(pelvis, rot_x(pitch), angles, feet, foot_rotation, knees))
        stance = CaregiverStance(np.array([rng.uniform(-0.1, 0.1), 0.0, -rng.uniform(0.35, 0.5)]),
                                 width=rng.uniform(0.3, 0.45), stagger=rng.uniform(-0.2, 0.2),
                                 shift=np.array([0.0, 0.0, feet_z * rng.uniform(0.7, 1.0)]), pull_back=0.0, yaw=0.0)
        return cr_body, assisting_caregiver(cg, couple, cr_body, "axilla", "Right", stance, cg_idle, cg_sway, rng,
                                            live[0], fps, coupling)

    cr_body, cg_body, response = with_response(build, rng, sit_up, fps, lag, coupling)
    return finish_arms("axilla", cg_body, cr_body, resting_hands(cr_body, "sides"), couple, "Right", rng, live,
                       fps, response)


def unconstrained(cg: Subject, cr: Subject, rng: np.random.Generator, fps: float,
                  live: Roles, coupling: float) -> tuple[Pose, Pose]:
    """Task 4: both stand facing each other and move freely (sway, look around, gesture, step); no contact,
    so ``coupling`` changes nothing."""
    duration = rng.uniform(18.0, 35.0)
    times = np.arange(int(round(duration * fps)) + 1) / fps
    frames = len(times)
    distance = rng.uniform(0.8, 1.5)
    poses = []
    for subject, center, facing_yaw, agent_live in ((cg, np.array([0.0, 0.0, 0.0]), 0.0, live[0]),
                                                    (cr, np.array([0.0, 0.0, distance]), np.pi, live[1])):
        feet0 = stance_feet(center, facing_yaw, rng.uniform(0.2, 0.35), rng.uniform(-0.1, 0.1), subject.ankle_height)
        feet = free_steps(times, feet0, rng)
        stance = feet.mean(axis=1)
        stance[:, 1] = subject.standing_pelvis_height()
        yaw = facing_yaw + np.deg2rad(20.0) * smooth_noise(rng, frames, fps, (), 3.0)
        sway = agent_live.sway_m * smooth_noise(rng, frames, fps, (3,), 1.5 * agent_live.timescale_s) * np.array(
            [1.0, 0.3, 1.0])
        flexion = np.deg2rad(8.0) * np.abs(smooth_noise(rng, frames, fps, (), 2.0))
        body = standing_body(subject, feet, np.full((frames, 2), facing_yaw), yaw, stance, flexion,
                             idle_spine(rng, frames, fps, agent_live), sway)
        pose = solve_body(subject, body)
        wrists = resting_hands(pose, "sides") + 1.5 * agent_live.free_hand_m * np.abs(
            smooth_noise(rng, frames, fps, (2, 3), 1.2)) * np.array([0.3, 1.0, 1.0])
        poses.append(with_arms(pose, wrists, elbow_poles(pose)))
    return poses[0], poses[1]


def free_steps(times: np.ndarray, feet0: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(F, 2, 3) feet that make a few random repositioning steps (one foot, then the other), 2-6 s apart."""
    feet = np.broadcast_to(feet0, (len(times), 2, 3)).copy()
    start = rng.uniform(1.0, 4.0)
    while start < times[-1] - 2.0:
        shift = np.array([rng.uniform(-0.25, 0.25), 0.0, rng.uniform(-0.25, 0.25)])
        step_times = start + np.where(np.arange(2) == rng.integers(2), 0.0, 0.6)
        later = times >= start
        feet[later] = foot_steps(times, feet[-1], feet[-1] + shift, step_times, 0.55, 0.06)[later]
        start += rng.uniform(2.0, 6.0)
    return feet
