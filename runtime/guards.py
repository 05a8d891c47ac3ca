"""Guards: success predicates and failure conditions, each evaluated every tick.

Each guard is one small function of the tick's :class:`Observation` and its packet
thresholds, returning ``(fired, value)`` so the event log can say what value fired it.
Guards judge the robot's *measured* state (joint torques, FK, gripper width, tactile),
as on hardware; the task's final success is judged separately in the simulated world.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Observation:
    """What the supervisor knows at one tick of a stage."""

    t_stage_s: float  # time since the stage (or its retry) started
    t_motion_s: float  # nominal-motion time (rewinds during back-off)
    motion_duration_s: float
    F_ext_F: np.ndarray  # filtered external wrench in the composition frame (6,)
    progress_m: float  # tool position along the task frame's z (measured)
    pose_error_m: float  # |p_cmd - p| (nominal command vs measured TCP)
    q: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    gripper_width_m: float
    gripper_commanded: str  # "open" | "close" | "keep"
    gripper_settled: bool
    holding: bool  # the plan says an object is held in this stage
    slip_m: float = 0.0
    slip_rad: float = 0.0
    tactile_lost: bool = False
    best_progress_m: float = -np.inf
    t_best_progress_s: float = 0.0
    #: min over joints of the distance to a limit, when the control tick computed it
    joint_margin_rad: float | None = None
    #: the held part is still between the fingers (from the gripper width: a hand that
    #: closed past the holding width has lost it); True when nothing is held
    part_in_hand: bool = True
    #: the force loop owns a translation axis of this stage (it needs time to settle)
    force_owned: bool = False


@dataclass
class GuardState:
    """Per-stage memory some guards need."""

    best_progress_m: float = -np.inf
    t_best_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


GuardFn = Callable[[Observation, Any, GuardState], tuple[bool, float]]
"""A guard: the tick's observation, its plan packet (``costream_plan.model`` guard), its memory."""


def _force(o: Observation) -> float:
    f = o.F_ext_F
    return math.sqrt(float(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]))


# ---- success predicates --------------------------------------------------------------------
def motion_done(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    # the goal must hold: the TCP tracks the nominal end within tolerance (a target out of
    # reach never gets there, and the stage runs into its timeout instead of "done"); where
    # the force loop owns an axis, it also gets settle_s past the end to settle its force
    t_end = o.motion_duration_s + (g.settle_s if o.force_owned else 0.0)
    done = o.t_motion_s >= t_end and o.pose_error_m < g.pose_error_m
    return done, o.t_motion_s


def contact_made(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    f = abs(float(o.F_ext_F[2]))
    return f >= g.force_n, f


def depth_reached(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    # a part that left the hand cannot be pushed to depth, whatever the arm's progress says
    mouth = s.extra.get("mouth_m", 0.0)
    if (
        g.touch_window_m is not None
        and "mouth_m" not in s.extra
        and abs(o.progress_m) <= g.touch_window_m
        and abs(float(o.F_ext_F[2])) >= g.touch_force_n
    ):
        # contact localisation: the first touch near the mouth plane is the face; the depth
        # counts from there (the mouth's height and the part's place along its axis in the
        # hand, both measured by the touch)
        s.extra["mouth_m"] = mouth = o.progress_m
    depth = o.progress_m - mouth
    return o.part_in_hand and depth >= g.depth_m - g.tolerance_m, depth


def object_in_gripper(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    ok = o.gripper_commanded == "close" and o.gripper_settled and o.gripper_width_m > g.min_width_m
    return ok, o.gripper_width_m


def released(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    return o.gripper_width_m >= g.min_width_m and o.gripper_settled, o.gripper_width_m


def force_reached(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    f = abs(float(o.F_ext_F[2]))
    return f >= g.fraction * g.force_n, f


# ---- failures --------------------------------------------------------------------------------
def excess_force(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    f = _force(o)
    return f > g.force_n, f


def excess_torque(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    m = float(np.linalg.norm(o.F_ext_F[3:]))
    return m > g.torque_nm, m


def no_progress(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    if g.timeout_s is None:
        return False, 0.0
    if o.progress_m > s.best_progress_m + g.min_advance_m:
        s.best_progress_m, s.t_best_s = o.progress_m, o.t_stage_s
    stalled = o.t_stage_s - s.t_best_s
    return stalled > g.timeout_s, stalled


def slip(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    fired = o.slip_m > g.translation_m or o.slip_rad > g.rotation_rad
    return fired, max(o.slip_m / g.translation_m, o.slip_rad / g.rotation_rad)


def joint_limit(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    margin = o.joint_margin_rad
    if margin is None:
        margin = float(np.minimum(o.q - o.q_min, o.q_max - o.q).min())
    return margin < g.margin_rad, margin


def timeout(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    return o.t_stage_s > g.timeout_s, o.t_stage_s


def lost_track(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    return o.tactile_lost, float(o.tactile_lost)


def grasp_lost(o: Observation, g: Any, s: GuardState) -> tuple[bool, float]:
    return o.holding and o.gripper_width_m < g.min_width_m, o.gripper_width_m


SUCCESS: dict[str, GuardFn] = {
    "motion_done": motion_done,
    "contact_made": contact_made,
    "depth_reached": depth_reached,
    "object_in_gripper": object_in_gripper,
    "released": released,
    "force_reached": force_reached,
}
FAILURE: dict[str, GuardFn] = {
    "excess_force": excess_force,
    "excess_torque": excess_torque,
    "no_progress": no_progress,
    "slip": slip,
    "joint_limit": joint_limit,
    "timeout": timeout,
    "lost_track": lost_track,
    "grasp_lost": grasp_lost,
}
