"""The simulated Franka Hand: goals with libfranka semantics turned into the width servo's input.

The MJCF hand (``panda_gripper`` in ``assets/franka_panda.xml``) is a stiff position servo on
the opening width, force-limited per tick. Driving it straight to a goal width would close
the fingers at several metres per second and drive them millimetres into the part (measured
before this module existed: ~6 m/s, 2.2 mm overshoot, the drill bit kicked ~1.4 mm up in the
grasp). :class:`SimFrankaHand` instead moves the servo's reference toward the goal at the
goal's speed (at most the hand's 0.1 m/s) and never lets it lead the fingers by more than what
saturates the force limit, so that

- free motion follows the commanded speed;
- a blocked finger squeezes with exactly the force limit (``grasp``: the goal's force, at
  most 70 N continuous; ``move``: the backend's moving force) and no wound-up reference
  pushes it through the part; a release starts at once;
- the squeeze of a grasp builds up once the fingers are blocked: the force limit starts at
  the moving force and rises to the goal's force at :data:`GRASP_FORCE_RATE_N_PER_S`, as the
  hand's force controller ramps its current rather than stepping it. (Traced on the square
  peg's randomised world 0: stepped to 60 N, the peg, closed on off its faces, took the
  squeeze on one corner per pad and spun out of the grasp; built up, the pads turned it
  flat against them first, 4 contacts per pad at 15 N each.)
- ``is_grasped`` is reported as libfranka does: the last goal was a grasp, its squeeze has
  built up, and the fingers rest within its width tolerance (libfranka's ``grasp`` returns
  once the force is applied).
"""

from __future__ import annotations

from costream_runtime.gripper import (
    CONTINUOUS_FORCE_N,
    MAX_SPEED_MPS,
    MAX_WIDTH_M,
    GripperGoal,
)

#: the reference may lead the fingers by this multiple of the force-saturating error
_LEAD_FACTOR = 2.0
#: finger speed below which a grasp counts as at rest, m/s
_REST_SPEED_MPS = 0.005
#: how fast a grasp's squeeze rises once the fingers are blocked, N/s (20 -> 60 N in 0.2 s)
GRASP_FORCE_RATE_N_PER_S = 200.0
#: the fingers count as blocked once the reference leads them by this fraction of its limit
_BLOCKED_LEAD = 0.9


class SimFrankaHand:
    """Per-tick reference and force limit of the simulated hand's width servo.

    Args:
        width_m: opening at the start.
        kp_n_per_m: the servo's position gain (the MJCF actuator's ``gainprm[0]``).
        moving_force_n: force limit while moving (``move`` goals, and grasps asking 0 N).
        goal: the goal at the start (default: hold ``width_m``).
    """

    def __init__(
        self,
        width_m: float,
        kp_n_per_m: float,
        moving_force_n: float,
        goal: GripperGoal | None = None,
    ) -> None:
        self.kp = float(kp_n_per_m)
        self.moving_force_n = float(moving_force_n)
        self.goal = goal or GripperGoal("move", width_m, MAX_SPEED_MPS)
        self.ref_m = float(width_m)
        #: the force limit now, N; ``goal_force_n``: what the goal squeezes with
        self.goal_force_n = self.force_n = self._force(self.goal)
        if self.goal.action == "grasp":  # a part already held: squeezed from the start
            self.ref_m = max(0.0, width_m - _LEAD_FACTOR * self.force_n / self.kp)
        self._legacy: tuple[float, float] | None = None

    def _force(self, goal: GripperGoal) -> float:
        f = goal.force_n if goal.force_n > 0 else self.moving_force_n
        return min(f, CONTINUOUS_FORCE_N)

    def set_goal(self, goal: GripperGoal) -> None:
        """A new goal (the same goal again is a no-op: executors pass it every tick)."""
        if goal is self.goal or goal == self.goal:
            return
        self.goal = goal
        self.goal_force_n = self._force(goal)
        # a grasp closes with the moving force and squeezes up once blocked (see step)
        grasp = goal.action == "grasp"
        self.force_n = min(self.goal_force_n, self.moving_force_n) if grasp else self.goal_force_n
        self._legacy = None

    def set_servo(self, width_m: float, force_n: float) -> None:
        """The plain width/force of a :class:`Command` without a goal: a move at the hand's
        speed limit with that force limit (<= 0: the moving force)."""
        key = (width_m, force_n)
        if key != self._legacy:
            self.set_goal(GripperGoal("move", width_m, MAX_SPEED_MPS, max(force_n, 0.0)))
            self._legacy = key

    def step(self, width_m: float, dt_s: float) -> float:
        """Advance the reference one tick for fingers at ``width_m``; returns the servo input."""
        g = self.goal
        # blocked: the reference has run ahead of the fingers by what saturates the force
        # limit (closing freely it leads them by a fraction of that)
        if (
            g.action == "grasp"
            and self.force_n < self.goal_force_n
            and width_m - self.ref_m >= _BLOCKED_LEAD * _LEAD_FACTOR * self.force_n / self.kp
        ):
            self.force_n = min(self.goal_force_n, self.force_n + GRASP_FORCE_RATE_N_PER_S * dt_s)
            # and keeps it saturated at the new limit (not waiting on the goal speed)
            self.ref_m = max(0.0, width_m - _LEAD_FACTOR * self.force_n / self.kp)
        target = g.width_m if g.action == "move" else 0.0  # a grasp closes until blocked
        # reversing (e.g. a release after a squeeze) starts from where the fingers are
        ref = self.ref_m
        if (target - width_m) * (ref - width_m) < 0.0:
            ref = width_m
        step = g.speed_mps * dt_s
        ref += min(max(target - ref, -step), step)
        lead = _LEAD_FACTOR * self.force_n / self.kp
        ref = min(max(ref, width_m - lead), width_m + lead)
        self.ref_m = min(max(ref, 0.0), MAX_WIDTH_M)
        return self.ref_m

    def is_grasped(self, width_m: float, speed_mps: float) -> bool:
        """libfranka's ``is_grasped``: a grasp goal squeezing with its force, fingers at
        rest within its tolerance."""
        return (
            self.force_n >= self.goal_force_n
            and abs(speed_mps) < _REST_SPEED_MPS
            and self.goal.grasped(width_m)
        )
