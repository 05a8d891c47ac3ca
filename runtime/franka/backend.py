"""A Franka arm through pylibfranka, behind :class:`costream_runtime.backend.Backend`.

libfranka's "active control" interface is pull-style, like the executor: ``readOnce()``
blocks until the robot's next 1 kHz state and ``writeOnce(command)`` answers it. So
:meth:`FrankaBackend.read` is one ``readOnce`` and :meth:`FrankaBackend.apply` one
``writeOnce``; everything between them is the executor's tick (the compiled tick).

Two inner loops (``inner_loop``):

* ``position`` — the tick's commanded TCP pose (composer + admittance, the paper's choice)
  is streamed to libfranka's Cartesian pose interface; the robot's internal Cartesian
  impedance (``setCartesianImpedance``) tracks it. Every pose passes
  :class:`~costream_runtime.franka.limits.CartesianRateLimiter` (``franka::limitRate``),
  so no motion-generator discontinuity reflex fires.
* ``torque`` — the tick's joint torques are sent to the torque interface. The robot adds
  gravity itself: :class:`FrankaModel` gives the tick libfranka's Coriolis vector and zero
  gravity, so the same compiled code computes ``tau`` without ``g``. The torques pass the
  tick's torque safety and, once more, the robot's torque-rate limit.

libfranka errors (a reflex, ``communication_constraints_violation``, a motion-generator
violation) surface as exceptions from ``readOnce``/``writeOnce``: they are caught here and
kept in :attr:`FrankaBackend.fault`; the executor turns that into a supervisor event (the
stage's recovery or a safe stop). After a fault the motion is over on the robot's side;
:meth:`read` keeps reporting the robot's state (``read_once``) and :meth:`apply` sends
nothing, unless :meth:`clear_fault` recovers (``automaticErrorRecovery``) and restarts.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any

import numpy as np

from costream_runtime.backend import Command, RobotState
from costream_runtime.franka.limits import DELTA_T, CartesianRateLimiter, TorqueRateLimiter
from costream_runtime.franka.lowpass import DEFAULT_CUTOFF_FREQUENCY
from costream_runtime.franka.timing import LoopTimer
from costream_runtime.robot_model import RobotModel

INNER_LOOPS = ("position", "torque")
#: libfranka's accepted range for setCartesianImpedance (include/franka/robot.h)
CARTESIAN_IMPEDANCE_RANGE = ((10.0, 3000.0), (1.0, 300.0))
#: joint speed and acceleration of the move to the plan's start configuration
#: (libfranka's examples move at half the joints' speed limits, ~1.3 rad/s)
MOVE_TO_START_SPEED_RADPS = 0.6
MOVE_TO_START_ACC_RADPS2 = 1.5
#: the robot counts as at the plan's start when every joint is this close
START_TOLERANCE_RAD = 2e-3
#: the robot's record of the last command differs from ours by more than the float32
#: rounding of the wire format: a command was lost (m or rotation-matrix entries; N m)
LOST_POSE_TOLERANCE = 1e-6
LOST_TORQUE_TOLERANCE_NM = 1e-3
#: the torque loop's stop: joint damping (N m s/rad) until the joints are this slow, then
#: the torques ramp to zero within the rate limit (the robot holds the arm once it ends)
STOP_DAMPING_NMSPRAD = (20.0, 20.0, 20.0, 20.0, 5.0, 5.0, 5.0)
STOP_AT_REST_RADPS = 0.01
#: a stage's Cartesian impedance differs from the one set by more than this: switch
IMPEDANCE_SWITCH_REL = 0.01
#: errors that stand for a contact force beyond the robot's own thresholds: they go through
#: the stage's excess_force rule (its recovery, if any); every other error stops safely
FORCE_REFLEXES = frozenset({"cartesian_reflex", "joint_reflex", "force_control_safety_violation"})


def _mat_colmajor(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=float).reshape(4, 4).T


def _colmajor(T: np.ndarray) -> list[float]:
    return T.T.reshape(16).tolist()


def errors_of(errors: Any) -> list[str]:
    """The names of the flags set in a ``pylibfranka.Errors``."""
    return [
        n
        for n in dir(errors)
        if not n.startswith("_") and isinstance(getattr(type(errors), n, None), property)
        if bool(getattr(errors, n))
    ]


def tau_ext_of(st: Any) -> np.ndarray:
    """The runtime's external joint torque from a libfranka ``RobotState``: the one place
    libfranka's sign convention is mapped to the runtime's.

    libfranka (``include/franka/robot_state.h``): ``tau_ext_hat_filtered`` is "the error
    between tau_J and the expected torques given by the robot model", i.e. ``tau_J - (M ddq
    + C dq + g)``, and the wrench it maps to, ``O_F_ext_hat_K``: "Forces applied by the robot
    to the environment are positive, while forces applied by the environment on the robot
    are negative." The runtime's ``tau_ext`` (:mod:`costream_runtime.backend`) is ``J^T F``
    with ``F`` the wrench the environment applies to the robot (``M ddq + C dq + g = tau_J +
    tau_ext``): the negative of libfranka's. Unnegated, the admittance and the force loop
    would push into a contact instead of yielding to it.
    """
    return -np.asarray(st.tau_ext_hat_filtered, dtype=float)


def robot_state_of(st: Any, t_s: float, hand: Any = None) -> RobotState:
    """The executor's :class:`RobotState` from a libfranka ``RobotState`` (and the hand's
    last reported width / grasp flag / busy flag)."""
    return RobotState(
        t_s,
        np.asarray(st.q, dtype=float),
        np.asarray(st.dq, dtype=float),
        np.asarray(st.tau_J, dtype=float),
        tau_ext_of(st),
        hand.width_m if hand else 0.0,
        0.0,
        hand.is_grasped if hand else False,
        hand.busy if hand else False,
    )


class FrankaModel(RobotModel):
    """The executor's robot model on hardware: kinematics from the Pinocchio model (the
    same one as in simulation), Coriolis from libfranka's model of the connected arm, no
    gravity (the robot compensates it; its torque interface takes torques without it)."""

    def __init__(self, base: RobotModel, backend: FrankaBackend) -> None:
        super().__init__(base.model)
        self.backend = backend
        self._zeros = np.zeros(7)

    def _dynamics(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.backend.coriolis(), self._zeros


def impedance_in_ee(stiffness: Any, R_EE_F: np.ndarray) -> list[float]:
    """A stage's Cartesian stiffness (diagonal, in its composition frame F) as the six
    values ``setCartesianImpedance`` takes (the robot's EE frame), clipped into libfranka's
    range. The rotated matrix's diagonal: exact where the frames' axes agree up to order and
    sign, or where a group (translation, rotation) is the same on every axis."""
    k = np.asarray(stiffness, dtype=float)
    out = []
    for sl in (slice(0, 3), slice(3, 6)):
        K = R_EE_F @ np.diag(k[sl]) @ R_EE_F.T
        out.extend(np.diag(K).tolist())
    (t_lo, t_hi), (r_lo, r_hi) = CARTESIAN_IMPEDANCE_RANGE
    return [
        *np.clip(out[:3], t_lo, t_hi).round(2).tolist(),
        *np.clip(out[3:], r_lo, r_hi).round(2).tolist(),
    ]


class FrankaBackend:
    """One Franka arm (and its hand) on pylibfranka.

    Args:
        host: the robot's (or simulator's) address.
        inner_loop: ``"position"`` or ``"torque"``.
        settings: the envelope's ``franka:`` block (collision thresholds, impedances,
            ``cutoff_frequency_hz``).
        realtime: ``"enforce"`` (libfranka's default: needs a real-time kernel) or ``"ignore"``.
        gripper: connect the Franka Hand.
    """

    dt_s = 0.001

    def __init__(
        self,
        host: str,
        inner_loop: str,
        settings: dict[str, Any],
        realtime: str = "enforce",
        gripper: bool = True,
    ) -> None:
        import pylibfranka as plf

        if inner_loop not in INNER_LOOPS:
            raise ValueError(
                f"unknown inner loop {inner_loop!r}; valid choices: {', '.join(INNER_LOOPS)}"
            )
        self.plf = plf
        self.inner_loop = inner_loop
        self.settings = settings
        self.hand = None
        if gripper:  # before the Robot: libfranka may set this thread to SCHED_FIFO 99
            from costream_runtime.franka.gripper import FrankaHand

            self.hand = FrankaHand(host)
        rt = {"enforce": plf.RealtimeConfig.kEnforce, "ignore": plf.RealtimeConfig.kIgnore}
        try:
            self.robot = plf.Robot(host, rt[realtime])
            self.lf_model = self.robot.load_model()
        except BaseException:
            if self.hand is not None:
                self.hand.close()
            raise
        self.ctrl: Any | None = None
        self.fault: str | None = None
        self.faults: list[str] = []
        self.recoveries = 0  # automaticErrorRecovery calls
        self.stopped = False  # the motion ended (fault without recovery, or finished)
        self._lf_state: Any = self.robot.read_once()
        self._awaiting = False  # a state read in motion is not answered yet
        self._t0: float | None = None
        self._t_pose_sent = 0.0  # robot time of the state the last pose answered
        self._t = 0.0
        self._state: RobotState | None = None
        self._T_tcp_EE = np.eye(4)
        self.cutoff_frequency = float(settings.get("cutoff_frequency_hz", DEFAULT_CUTOFF_FREQUENCY))
        self._pose_limiter: CartesianRateLimiter | None = None
        self._tau_limiter = TorqueRateLimiter(
            settings.get("joint_torque_nm", [87.0] * 7), cutoff_frequency=self.cutoff_frequency
        )
        self._zero7 = np.zeros(7)
        self.timer = LoopTimer()
        self.success_rates: list[float] = []
        self._sr_every = 100
        self.commands = 0
        #: ticks that found commands lost since the previous state (and followed the robot)
        self.lost_cycles = 0
        self.cartesian_impedance: list[float] | None = None
        #: per stage start: the Cartesian impedance it ran at, and what a switch cost
        self.stage_impedance: list[dict[str, Any]] = []
        #: the last command sent (pose 4x4 or torques)
        self.last_sent: np.ndarray | None = None
        #: set to a list to record every command: (robot time of the state it answers, the
        #: robot's record of the previous command (O_T_EE_c / tau_J_d), the command sent,
        #: the motion's number)
        self.trace: list[tuple[float, np.ndarray, np.ndarray, int]] | None = None
        self.motions = 0

    # ---- set-up (before the 1 kHz loop) ---------------------------------------------------
    def configure(self, stiffness: Any) -> None:
        """Collision behaviour and impedances from the envelope; the Cartesian impedance
        (position loop) of the first stage, clipped into libfranka's range."""
        s = self.settings
        c = s["collision"]
        self.robot.set_collision_behavior(
            list(c["lower_torque_nm"]),
            list(c["upper_torque_nm"]),
            list(c["lower_force"]),
            list(c["upper_force"]),
        )
        self.robot.set_joint_impedance(list(s["joint_impedance_nmprad"]))
        K = impedance_in_ee(stiffness, np.eye(3))
        self.cartesian_impedance = K
        self.robot.set_cartesian_impedance(K)

    def set_tcp(self, T_flange_tcp: np.ndarray) -> None:
        """Where the runtime's TCP sits relative to the robot's EE frame (``F_T_EE``, as set
        in Desk): poses are streamed as ``O_T_EE = T_W_tcp · T_tcp_EE``."""
        F_T_EE = _mat_colmajor(self._lf_state.F_T_EE)
        self._T_tcp_EE = np.linalg.inv(T_flange_tcp) @ F_T_EE

    @property
    def R_W_EE(self) -> np.ndarray:
        return _mat_colmajor(self._lf_state.O_T_EE)[:3, :3]

    @property
    def R_tcp_EE(self) -> np.ndarray:
        return self._T_tcp_EE[:3, :3]

    def q_now(self) -> np.ndarray:
        return np.asarray(self.robot.read_once().q, dtype=float)

    def move_to(self, q_goal: np.ndarray, echo: Any = print) -> float:
        """Joint motion (quintic, at most ``MOVE_TO_START_SPEED_RADPS``) to ``q_goal`` with
        libfranka's joint position interface; returns its duration (0 when already there)."""
        plf = self.plf
        q0 = self.q_now()
        d = np.asarray(q_goal, dtype=float) - q0
        dmax = float(np.abs(d).max())
        if dmax < START_TOLERANCE_RAD:
            return 0.0
        # quintic: peak speed 1.875 d/T, peak acceleration 5.77 d/T^2
        T = max(
            1.875 * dmax / MOVE_TO_START_SPEED_RADPS,
            math.sqrt(5.7735 * dmax / MOVE_TO_START_ACC_RADPS2),
            0.5,
        )
        echo(f"moving to the plan's start configuration ({dmax:.3f} rad, {T:.1f} s)")
        ctrl = self.robot.start_joint_position_control(plf.ControllerMode.JointImpedance)
        t = 0.0
        pending = [False]  # a state read and not yet answered
        try:
            while True:
                _st, dur = ctrl.readOnce()
                pending[0] = True
                t += dur.to_sec()
                s = min(t / T, 1.0)
                b = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
                cmd = plf.JointPositions((q0 + b * d).tolist())
                if s >= 1.0:
                    cmd.motion_finished = True
                    ctrl.writeOnce(cmd)
                    break
                ctrl.writeOnce(cmd)
                pending[0] = False
        except BaseException:  # Ctrl-C / a signal mid-move: slow down along the quintic
            self._stop_joint_motion(ctrl, q0, d, T, t, pending[0])
            raise
        self._lf_state = self.robot.read_once()
        return T

    def _stop_joint_motion(
        self, ctrl: Any, q0: np.ndarray, d: np.ndarray, T: float, t: float, pending: bool
    ) -> None:
        """End the move to the start early: the quintic's time runs on ever slower (its
        rate falls linearly from 1 to 0 over ``t_stop``), so the joints slow down along the
        path, velocity continuous, then ``motion_finished``."""
        plf = self.plf
        t_stop = 0.5
        with contextlib.suppress(Exception):
            s = min(t / T, 1.0)
            for k in range(1, int(t_stop / DELTA_T) + 2):
                if not pending:
                    ctrl.readOnce()
                pending = False
                r = max(1.0 - k * DELTA_T / t_stop, 0.0)
                s = min(s + r * DELTA_T / T, 1.0)
                b = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
                cmd = plf.JointPositions((q0 + b * d).tolist())
                if r == 0.0 or s >= 1.0:
                    cmd.motion_finished = True
                    ctrl.writeOnce(cmd)
                    break
                ctrl.writeOnce(cmd)

    # ---- the 1 kHz loop ------------------------------------------------------------------
    def _start(self) -> None:
        plf = self.plf
        if self.inner_loop == "position":
            self.ctrl = self.robot.start_cartesian_pose_control(
                plf.ControllerMode.CartesianImpedance
            )
        else:
            self.ctrl = self.robot.start_torque_control()
        self.motions += 1
        self._pose_limiter = None
        self._tau_limiter.last = np.zeros(7)
        self._awaiting = False

    def coriolis(self) -> np.ndarray:
        if self.inner_loop != "torque":
            return self._zero7
        return np.asarray(self.lf_model.coriolis(self._lf_state), dtype=float)

    def read(self) -> RobotState:
        if self.ctrl is None and not self.stopped:
            self._start()
        in_motion = self.ctrl is not None  # (a fault in this read still ends a gap)
        if self.ctrl is not None:
            try:
                st, _ = self.ctrl.readOnce()
                self._awaiting = True
            except Exception as e:  # ControlException, NetworkException
                self._on_error(e)
                st = self._read_idle()
        else:
            st = self._read_idle()
        self._lf_state = st
        t = st.time.to_sec()
        if self._t0 is None:
            self._t0 = t
        self._t = t - self._t0
        self.timer.state_in(time.perf_counter_ns(), self._t, in_motion)
        if self.ctrl is not None and self.commands % self._sr_every == 0:
            self.success_rates.append(float(st.control_command_success_rate))
        self._state = robot_state_of(st, self._t, self.hand)
        return self._state

    def _read_idle(self) -> Any:
        """The robot's state outside a motion (after a fault): ``read_once`` at 1 kHz."""
        try:
            return self.robot.read_once()
        except Exception as e:  # the connection is gone: report the last state
            self._note_fault(f"{type(e).__name__}: {e}")
            time.sleep(self.dt_s)
            return self._lf_state

    def apply(self, cmd: Command) -> None:
        if self.ctrl is not None:
            self.timer.command_out(time.perf_counter_ns())
        if self.hand is not None:
            self.hand.post(cmd.gripper)
        if self.ctrl is None:
            return
        try:
            if self.inner_loop == "position":
                pose = getattr(cmd, "pose_cmd", None)
                if pose is None:
                    raise ValueError("the position inner loop needs the tick's commanded pose")
                p, R = pose
                T = np.eye(4)
                T[:3, :3] = np.asarray(R, dtype=float).reshape(3, 3)
                T[:3, 3] = p
                self._send_pose(T @ self._T_tcp_EE)
            else:
                self._send_torque(np.asarray(cmd.tau_Nm, dtype=float))
            self.commands += 1
        except ValueError as e:  # a non-finite command: never sent; the motion stops
            self._note_fault(f"invalid_command: {e}")
            self._finish()
        except Exception as e:
            self._on_error(e)

    def _send_pose(self, T_EE: np.ndarray, finished: bool = False) -> None:
        """``T_EE`` as ``Robot::control`` would send it: low-pass filtered and rate-limited
        (``limitRate`` with the catch-up tracker) from the last command, then sent."""
        st = self._lf_state
        lim = self._pose_limiter
        T_c = _mat_colmajor(st.O_T_EE_c)
        if lim is None:
            lim = self._pose_limiter = CartesianRateLimiter(
                T_c, self.settings.get("stream_limits"), self.cutoff_frequency
            )
        else:
            self._follow_if_lost(lim, T_c)
        self._t_pose_sent = self._t
        self._write_pose(T_c, lim(T_EE), finished)

    def _follow_if_lost(self, lim: CartesianRateLimiter, T_c: np.ndarray) -> None:
        """The robot holds another last command than ours (the robot's clock skipped a
        cycle: our answer came late and it extrapolated the last command; or its record is
        not ours): continue from its record, as libfranka's control loop always does. Not
        every tick: the record is float32 on the wire (FCI protocol 10) and its rounding
        would enter the command's third difference. The pose test alone missed a lost cycle
        of a nearly still arm (its extrapolation moved < 1 um), whose acceleration the robot
        then differenced to a jerk (franka-sim:
        cartesian_motion_generator_acceleration_discontinuity)."""
        skipped = self._t - self._t_pose_sent > 1.5 * DELTA_T
        if skipped or float(np.abs(T_c - lim.T).max()) > LOST_POSE_TOLERANCE:
            st = self._lf_state
            self.lost_cycles += 1
            lim.follow(
                T_c,
                np.asarray(st.O_dP_EE_c, dtype=float),
                np.asarray(st.O_ddP_EE_c, dtype=float),
            )

    def _write_pose(self, T_c: np.ndarray, T: np.ndarray, finished: bool = False) -> None:
        cmd = self.plf.CartesianPose(_colmajor(T))
        if finished:
            cmd.motion_finished = True
        if self.trace is not None:
            self.trace.append((self._t, T_c, T, self.motions))
        self.ctrl.writeOnce(cmd)
        self._awaiting = False
        self.last_sent = T

    def _send_torque(self, tau: np.ndarray, finished: bool = False) -> None:
        """Torques low-pass filtered and within the robot's torque-rate limit of the last
        torque it holds (``Robot::control``'s ``spinControl``)."""
        lim = self._tau_limiter
        held = np.asarray(self._lf_state.tau_J_d, dtype=float)
        last = None
        if self.commands and float(np.abs(held - lim.last).max()) > LOST_TORQUE_TOLERANCE_NM:
            self.lost_cycles += 1  # a command was lost: the robot holds an older one
            last = held
        out = lim(tau, last)
        if self.trace is not None:
            self.trace.append((self._t, held, out.copy(), self.motions))
        cmd = self.plf.Torques(out.tolist())
        if finished:
            cmd.motion_finished = True
        self.ctrl.writeOnce(cmd)
        self._awaiting = False
        self.last_sent = out

    def _read_in_motion(self) -> None:
        """The next state inside an ending motion (the previous one answered)."""
        if not self._awaiting:
            self._lf_state, _ = self.ctrl.readOnce()
            self._t = self._lf_state.time.to_sec() - (self._t0 or 0.0)
        self._awaiting = True

    # ---- per-stage impedance --------------------------------------------------------------
    def stage_started(self, name: str, stiffness: Any, R_W_F: np.ndarray | None) -> None:
        """A stage begins (called between its first state and its first command): in the
        position loop give the robot the stage's Cartesian impedance. The impedance cannot
        change while a motion runs (libfranka), so when it differs the running motion brakes
        to rest and ends, the impedance is set, and a new motion starts from the robot's
        commanded pose; the switch's cost is logged in :attr:`stage_impedance`."""
        if self.inner_loop != "position":  # the compiled tick's own impedance, the plan's
            k = [round(float(x), 2) for x in stiffness]
            self.stage_impedance.append(
                {"stage": name, "cartesian_impedance": None, "tick_stiffness": k}
            )
            return
        R_EE_F = self.R_W_EE.T @ (np.eye(3) if R_W_F is None else R_W_F)
        K = impedance_in_ee(stiffness, R_EE_F)
        entry: dict[str, Any] = {"stage": name, "cartesian_impedance": K, "switched": False}
        cur = self.cartesian_impedance
        tol = IMPEDANCE_SWITCH_REL
        if cur is not None and all(
            abs(a - b) <= tol * max(abs(b), 1e-9) for a, b in zip(K, cur, strict=True)
        ):
            self.stage_impedance.append(entry)
            return
        t0 = time.perf_counter()
        t_robot0 = self._t
        running = self.ctrl is not None
        if running:
            self._finish()
        t1 = time.perf_counter()
        try:
            self.robot.set_cartesian_impedance(K)
            self.cartesian_impedance = K
        except Exception as e:
            self._note_fault(f"set_cartesian_impedance failed: {type(e).__name__}: {e}")
            entry["cartesian_impedance"] = cur
        t2 = time.perf_counter()
        if running and self.fault is None:
            self.stopped = False
            self._start()
            try:
                self._lf_state, _ = self.ctrl.readOnce()  # answered by the stage's 1st command
                self._awaiting = True
                self._t = self._lf_state.time.to_sec() - (self._t0 or 0.0)
            except Exception as e:
                self._on_error(e)
        self.timer.pause()
        t3 = time.perf_counter()
        entry.update(
            switched=True,
            brake_ms=round((t1 - t0) * 1e3, 2),
            set_impedance_ms=round((t2 - t1) * 1e3, 2),
            restart_ms=round((t3 - t2) * 1e3, 2),
            robot_time_ms=round((self._t - t_robot0) * 1e3, 2),
        )
        self.stage_impedance.append(entry)

    # ---- faults --------------------------------------------------------------------------
    def _on_error(self, e: Exception) -> None:
        self.ctrl = None
        self.stopped = True
        self._awaiting = False
        names: list[str] = []
        try:
            st = self.robot.read_once()
            names = errors_of(st.last_motion_errors) or errors_of(st.current_errors)
        except Exception:
            pass
        self._note_fault(",".join(names) if names else f"{type(e).__name__}: {e}")

    def _note_fault(self, what: str) -> None:
        if self.fault is None:
            self.fault = what
        self.faults.append(what)

    def fault_is_force(self) -> bool:
        return bool(self.fault) and bool(set(self.fault.split(",")) & FORCE_REFLEXES)

    def clear_fault(self, recover: bool) -> None:
        """The supervisor has decided on :attr:`fault`: recover (``automaticErrorRecovery``
        and a new motion from the current state) or stay stopped."""
        self.fault = None
        if recover:
            try:
                self.robot.automatic_error_recovery()
                self.recoveries += 1
                self.stopped = False
            except Exception as e:
                self._note_fault(f"recovery failed: {type(e).__name__}: {e}")

    # ---- ending --------------------------------------------------------------------------
    def _finish(self) -> None:
        """End the running motion cleanly. Position loop: brake along the current commanded
        velocity within the stream limits (the speed falls smoothly to zero, no reversal),
        then ``motion_finished`` at rest. Torque loop: joint damping until the arm is slow,
        then the torques ramp to zero within the rate limit."""
        ctrl = self.ctrl
        if ctrl is None:
            return
        self.stopped = True
        try:
            if self.inner_loop == "position":
                self._brake_pose()
            else:
                self._brake_torque()
        except Exception as e:
            self._note_fault(f"while stopping: {type(e).__name__}: {e}")
        self.ctrl = None
        self._awaiting = False

    def _brake_pose(self) -> None:
        self._read_in_motion()
        if self._pose_limiter is None:  # no command yet in this motion: hold where it is
            self._send_pose(_mat_colmajor(self._lf_state.O_T_EE_c))
            self._read_in_motion()
        lim = self._pose_limiter
        lim.start_brake()
        for _ in range(20000):
            T_c = _mat_colmajor(self._lf_state.O_T_EE_c)
            self._follow_if_lost(lim, T_c)
            T = lim.brake_step()
            self._t_pose_sent = self._t
            self._write_pose(T_c, T, finished=lim.at_rest)
            if lim.at_rest:
                return
            self._read_in_motion()

    def _brake_torque(self) -> None:
        lim = self._tau_limiter
        D = np.asarray(STOP_DAMPING_NMSPRAD)
        self._read_in_motion()
        for _ in range(3000):
            dq = np.asarray(self._lf_state.dq, dtype=float)
            if float(np.abs(dq).max()) < STOP_AT_REST_RADPS:
                break
            self._send_torque(-D * dq)
            self._read_in_motion()
        for _ in range(3000):
            if float(np.abs(lim.last).max()) <= 1e-6:
                break
            self._send_torque(self._zero7)
            self._read_in_motion()
        self._send_torque(self._zero7, finished=True)

    def stop(self) -> None:
        """Stop the motion (end of the run, Ctrl-C): clean finish, else ``Robot::stop``."""
        self._finish()
        with contextlib.suppress(Exception):
            self.robot.stop()

    def close(self) -> None:
        self.stop()
        if self.hand is not None:
            self.hand.close()

    # ---- figures -------------------------------------------------------------------------
    def loop_stats(self) -> dict[str, Any]:
        """The measured loop period (median, p99, p99.9, max; ms), the runtime's own work per
        cycle (state in -> command out: the tick, guards, the limiter; median, p99, p99.9),
        overruns by the wall clock, and the robot's command success rate (of its
        100-command windows: mean, lowest, last)."""
        out: dict[str, Any] = {
            **self.timer.stats(),
            "commands": self.commands,
            "lost_cycle_ticks": self.lost_cycles,
        }
        if self.success_rates:
            sr = self.success_rates[1:] or self.success_rates
            out["command_success_rate_mean"] = round(float(np.mean(sr)), 4)
            out["command_success_rate_min"] = round(min(sr), 4)
            out["command_success_rate_last"] = round(sr[-1], 4)
        return out
