"""What any robot backend (MuJoCo simulation or Franka hardware) gives and takes each tick.

A backend runs at a fixed period ``dt_s`` (1 ms on the Franka). Each tick the runtime calls
:meth:`Backend.read` for the :class:`RobotState` at time ``t_s`` and then
:meth:`Backend.apply` with a :class:`Command`, which holds for one period and advances time
by ``dt_s``.

Torque conventions (as libfranka): ``tau_J`` is the sensed link-side joint torque; ``tau_ext``
is the estimated external generalized force acting on the arm, ``tau_ext = J^T F_ext`` with
``F_ext`` the wrench the environment applies to the robot, so the equations of motion read
``M ddq + C dq + g = tau_J + tau_ext`` (up to joint friction and noise).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from costream_runtime.gripper import GripperGoal


class RobotState(NamedTuple):
    """Robot state sensed at time ``t_s``.

    Attributes:
        t_s: time since the backend started, s.
        q: arm joint positions (7,), rad.
        dq: arm joint velocities (7,), rad/s.
        tau_J: sensed link-side joint torques (7,), Nm.
        tau_ext: estimated external joint torques (7,), Nm (sensed minus model).
        gripper_width_m: opening between the fingertip pads, m.
        gripper_force_n: estimated squeeze force of the gripper, N.
        gripper_is_grasped: libfranka's ``GripperState.is_grasped``: the last grasp goal
            stopped within its width tolerance (False after a move).
        gripper_moving: a hand goal is still executing (a hardware hand reports its width
            when a goal ends, not while it runs: the width is not settled meanwhile).
    """

    t_s: float
    q: np.ndarray
    dq: np.ndarray
    tau_J: np.ndarray
    tau_ext: np.ndarray
    gripper_width_m: float
    gripper_force_n: float
    gripper_is_grasped: bool = False
    gripper_moving: bool = False


class Command(NamedTuple):
    """One tick's command.

    Attributes:
        tau_Nm: desired arm joint torques (7,), Nm, gravity included (no internal
            compensation is added by the backend).
        gripper_width_m: desired opening width, m (0 .. 0.08).
        gripper_force_n: maximum squeeze force, N (0 .. 70); values <= 0 select the default
            moving force of the backend.
        gripper: the hand's current goal (``move`` / ``grasp``, :mod:`costream_runtime.gripper`),
            as the real hand is commanded; when given it supersedes the two fields above.
            Without it the width and force act as ``move(width, max speed)`` with that force.
        pose_cmd: the tick's commanded TCP pose ``(p_W (3,), R_W row-major (9,))`` (after
            admittance), for a backend whose inner loop tracks a pose (the Franka's
            ``position`` loop); torque backends ignore it.
    """

    tau_Nm: np.ndarray
    gripper_width_m: float
    gripper_force_n: float
    gripper: GripperGoal | None = None
    pose_cmd: tuple[np.ndarray, np.ndarray] | None = None


@runtime_checkable
class Backend(Protocol):
    """A fixed-period robot interface."""

    dt_s: float

    def read(self) -> RobotState:
        """State at the current time."""
        ...

    def apply(self, cmd: Command) -> None:
        """Apply ``cmd`` for one period and advance time by ``dt_s``."""
        ...
