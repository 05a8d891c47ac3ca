"""libfranka's motion-generator rate limits, applied to every streamed Cartesian pose.

The robot aborts a Cartesian pose motion (``cartesian_motion_generator_*_discontinuity``,
``..._velocity_limits_violation``) when the commanded pose's velocity, acceleration or jerk,
differentiated at 1 kHz, exceeds its limits. libfranka ships ``franka::limitRate``
(``src/rate_limiting.cpp``) for exactly this, but pylibfranka's ``ActiveControl.writeOnce``
does not apply it (``src/active_motion_generator.cpp`` writes the command as given), so
:class:`CartesianRateLimiter` is a line-by-line port of the pose overload of
``limitRate``: the twist implied by the new pose is jerk-limited, then acceleration-limited
with the braking distance to the velocity limit, then integrated from the last command.

Constants: ``include/franka/rate_limiting.h`` (libfranka 0.21), FR3 figures with
``kLimitEps`` subtracted (the limiter aims one epsilon inside the robot's thresholds) and
the pose interface's rotational factor 0.99.
"""

from __future__ import annotations

import math

import numpy as np

from costream_runtime.franka.lowpass import MAX_CUTOFF_FREQUENCY, gain, lowpass_filter

DELTA_T = 1e-3
LIMIT_EPS = 1e-3
NORM_EPS = float(np.finfo(float).eps)
FACTOR_CARTESIAN_ROTATION_POSE_INTERFACE = 0.99
MAX_TRANSLATIONAL_VELOCITY = 3.0 - LIMIT_EPS
MAX_TRANSLATIONAL_ACCELERATION = 9.0 - LIMIT_EPS
MAX_TRANSLATIONAL_JERK = 4500.0 - LIMIT_EPS
MAX_ROTATIONAL_VELOCITY = 2.5 - LIMIT_EPS
MAX_ROTATIONAL_ACCELERATION = 17.0 - LIMIT_EPS
MAX_ROTATIONAL_JERK = 8500.0 - LIMIT_EPS
MAX_TORQUE_RATE = 1000.0 - LIMIT_EPS
#: time constant of the stream's catch-up toward the requested pose once it lags (the
#: requested pose's own velocity passes unchanged): near the target a linear approach
#: (dead-beat at the jerk limit chatters about it: measured 0.2 mm), far from it the
#: braking-distance bound
CATCH_UP_TIME_S = 0.05


def _limit3(
    v_max: float, a_max: float, j_max: float, v: np.ndarray, v_last: np.ndarray, a_last: np.ndarray
) -> np.ndarray:
    """``limitRate`` of one 3-vector (anonymous helper in ``src/rate_limiting.cpp``)."""
    jerk = ((v - v_last) / DELTA_T - a_last) / DELTA_T
    acc = a_last.copy()
    jn = math.sqrt(float(jerk @ jerk))
    if jn > NORM_EPS:
        acc += (jerk / jn) * max(min(jn, j_max), -j_max) * DELTA_T
    an = math.sqrt(float(acc @ acc))
    out = v_last.copy()
    if an > NORM_EPS:
        u = acc / an
        dot = float(u @ v_last)
        dist = -dot + math.sqrt(max(dot * dot - float(v_last @ v_last) + v_max * v_max, 0.0))
        safe_a = min((j_max / a_max) * dist, a_max)
        out += u * min(an, safe_a) * DELTA_T
    return out


def _rotation_log(R: np.ndarray) -> np.ndarray:
    """Axis times angle of a rotation matrix (Eigen::AngleAxisd, angle in [0, pi])."""
    c = max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0)))
    th = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-9:
        return 0.5 * w
    if math.pi - th < 1e-6:  # near pi: the axis from the symmetric part
        A = 0.5 * (R + np.eye(3))
        axis = np.sqrt(np.clip(np.diag(A), 0.0, None))
        k = int(np.argmax(axis))
        axis = A[:, k] / max(math.sqrt(A[k, k]), 1e-12)
        return th * axis / np.linalg.norm(axis)
    return th / (2.0 * math.sin(th)) * w


def _rodrigues(w: np.ndarray) -> np.ndarray:
    n = math.sqrt(float(w @ w))
    if n <= NORM_EPS:
        return np.eye(3)
    k = w / n
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(n) * K + (1.0 - math.cos(n)) * (K @ K)


class CartesianRateLimiter:
    """Rate-limits a stream of 4x4 poses the way ``franka::limitRate`` does.

    The robot also differentiates the joint motion its inverse kinematics makes of the
    streamed poses (``cartesian_motion_generator_joint_*_discontinuity``: 10 rad/s^2,
    5000 rad/s^3 per joint), which the Cartesian limits alone do not bound: near the wrist a
    few rad/s^2 of TCP rotation are more than 10 rad/s^2 of a joint. ``limits`` (the
    envelope's ``franka.stream_limits``) lowers them for that.

    Args:
        T0: the pose the motion starts from (the robot's ``O_T_EE_c`` at the start).
        limits: lower limits (keys ``velocity_mps``, ``acceleration_mps2``, ``jerk_mps3``,
            ``angular_velocity_radps``, ``angular_acceleration_radps2``,
            ``angular_jerk_radps3``); never above libfranka's.
    """

    def __init__(
        self,
        T0: np.ndarray,
        limits: dict[str, float] | None = None,
        cutoff_frequency: float = MAX_CUTOFF_FREQUENCY,
    ) -> None:
        f = FACTOR_CARTESIAN_ROTATION_POSE_INTERFACE
        robot_t = (
            MAX_TRANSLATIONAL_VELOCITY,
            MAX_TRANSLATIONAL_ACCELERATION,
            MAX_TRANSLATIONAL_JERK,
        )
        robot_r = (
            f * MAX_ROTATIONAL_VELOCITY,
            f * MAX_ROTATIONAL_ACCELERATION,
            f * MAX_ROTATIONAL_JERK,
        )
        lim = limits or {}
        keys_t = ("velocity_mps", "acceleration_mps2", "jerk_mps3")
        keys_r = ("angular_velocity_radps", "angular_acceleration_radps2", "angular_jerk_radps3")
        for k, v in lim.items():
            if k not in keys_t + keys_r or not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(
                    f"stream limit {k}={v!r}: expected a positive number for one of "
                    f"{', '.join(keys_t + keys_r)}"
                )
        # never beyond the robot's own (libfranka's) limits
        self.lim_t = tuple(
            min(float(lim.get(k, r)), r) for k, r in zip(keys_t, robot_t, strict=True)
        )
        self.lim_r = tuple(
            min(float(lim.get(k, r)), r) for k, r in zip(keys_r, robot_r, strict=True)
        )
        self.cutoff_frequency = float(cutoff_frequency)
        self.filter_gain = (
            gain(DELTA_T, self.cutoff_frequency)
            if self.cutoff_frequency < MAX_CUTOFF_FREQUENCY
            else 1.0
        )
        self.reset(T0)

    def reset(self, T0: np.ndarray) -> None:
        self.T = np.array(T0, dtype=float)
        self.v = np.zeros(6)
        self.a = np.zeros(6)
        self.target: np.ndarray | None = None  # the previous tick's requested pose
        self.limited = 0  # commands the limiter changed (counted)
        self.filtered: np.ndarray | None = None  # the last request after the low-pass filter

    def _desired_twist(self, T_cmd: np.ndarray) -> np.ndarray:
        """The twist to ask ``limitRate`` for: the requested pose's own velocity, plus a
        catch-up toward it when the stream lags it (after limiting, a jump, or a recovery)
        with a time constant of ``CATCH_UP_TIME_S``, and at no more than the speed from
        which half the acceleration limit still stops in the remaining distance.
        ``limitRate`` alone differentiates the pose it is given: a request far from the
        last command becomes a velocity demand of metres per second that it meets at full
        acceleration and then cannot brake from in time, so it overshoots and circles the
        target (measured on franka-sim: +-60 mm about a held 71 mm step)."""
        prev = T_cmd if self.target is None else self.target
        dx = np.empty(6)
        dx[:3] = (T_cmd[:3, 3] - prev[:3, 3]) / DELTA_T
        dx[3:] = _rotation_log(T_cmd[:3, :3] @ prev[:3, :3].T) / DELTA_T
        e = np.empty(6)
        e[:3] = prev[:3, 3] - self.T[:3, 3]
        e[3:] = _rotation_log(prev[:3, :3] @ self.T[:3, :3].T)
        for sl, (_, a_max, _) in ((slice(0, 3), self.lim_t), (slice(3, 6), self.lim_r)):
            en = math.sqrt(float(e[sl] @ e[sl]))
            if en > 1e-12:
                dx[sl] += e[sl] / en * min(en / CATCH_UP_TIME_S, math.sqrt(a_max * en))
        self.target = np.array(T_cmd, dtype=float)
        return dx

    def follow(self, T_last: np.ndarray, v_last: np.ndarray, a_last: np.ndarray) -> None:
        """Take the robot's own record of the last command (``O_T_EE_c``, ``O_dP_EE_c``,
        ``O_ddP_EE_c``), as libfranka's control loop does (``src/control_loop.cpp``): after a
        lost cycle the robot has extrapolated it, and limiting from our own copy would
        judge the next command against a pose the robot never held."""
        self.T[:] = T_last
        self.v[:] = v_last
        self.a[:] = a_last
        # never take over more than the stream's own limits (a record read across a gap
        # can imply more): limitRate cannot bring a velocity beyond its limit back in one
        # step, and would pass it on
        for sl, (v_max, a_max, _) in ((slice(0, 3), self.lim_t), (slice(3, 6), self.lim_r)):
            for x, lim in ((self.v, v_max), (self.a, a_max)):
                n = math.sqrt(float(x[sl] @ x[sl]))
                if n > lim:
                    x[sl] *= lim / n

    def __call__(self, T_cmd: np.ndarray) -> np.ndarray:
        """The limited pose for this tick (also kept as the next tick's last command)."""
        if not np.all(np.isfinite(T_cmd)):
            raise ValueError("commanded pose is not finite")
        if self.filter_gain < 1.0:
            T_cmd = self._lowpass(T_cmd)
        return self._integrate(self._desired_twist(T_cmd))

    def _lowpass(self, T_cmd: np.ndarray) -> np.ndarray:
        """``cartesianLowpassFilter(T_cmd, y_last)``: ``y_last`` is the previous filtered
        request (the first request passes as it is, as libfranka's first command does).
        libfranka filters against the robot's last command, which is the same pose
        whenever limitRate passed the previous one unchanged and no cycle was lost; where
        it is not, this filter stays the request's own, so that a re-based command (after
        a lost cycle) does not enter the request (against franka-sim, the two variants
        that filtered against the re-based command raised motion-generator reflexes after
        lost cycles in 2 of 14 runs of the position loop; this one in 1 of 16, and 0 of 16
        with the filter off: docs/robot.md)."""
        if self.filtered is None:
            self.filtered = np.array(T_cmd, dtype=float)
            return self.filtered
        g, y = self.filter_gain, self.filtered
        T = np.eye(4)
        T[:3, 3] = y[:3, 3] + g * (T_cmd[:3, 3] - y[:3, 3])
        T[:3, :3] = _rodrigues(g * _rotation_log(T_cmd[:3, :3] @ y[:3, :3].T)) @ y[:3, :3]
        self.filtered = T
        return T

    # ---- braking (a stop: Ctrl-C, a signal, the end of a motion) ---------------------------
    def start_brake(self, margin: float = 0.9) -> float:
        """Begin a stop along the current commanded velocity: its magnitude falls on a
        jerk-limited S-curve (jerk ramp, constant deceleration, jerk ramp) at ``margin`` of
        the acceleration and jerk limits, to zero, never reversing. The group (translation,
        rotation) that needs longest sets the time profile; both scale by it. Returns the
        stop's duration (s)."""
        self._v0 = self.v.copy()
        best = (2 * DELTA_T, 0.0, 0.0, 0.0)  # (T, t1, t2, a / V)
        for sl, (_, a_max, j_max) in ((slice(0, 3), self.lim_t), (slice(3, 6), self.lim_r)):
            V = math.sqrt(float(self._v0[sl] @ self._v0[sl]))
            if V < 1e-9:
                continue
            a, jm = margin * a_max, margin * j_max
            if a * a / jm <= V:
                t1, t2 = a / jm, V / a - a / jm
            else:
                a = math.sqrt(V * jm)
                t1, t2 = a / jm, 0.0
            if 2 * t1 + t2 > best[0]:
                best = (2 * t1 + t2, t1, t2, a / V)
        self._brake = best
        self._brake_t = 0.0
        self.target = None
        return best[0]

    def _brake_scale(self, t: float) -> float:
        """The S-curve's speed as a fraction of the starting speed at time ``t``."""
        T, t1, t2, a = self._brake  # a: the deceleration as a fraction of V per second
        if t >= T or t1 <= 0.0:
            return 0.0
        j = a / t1
        if t < t1:
            return 1.0 - 0.5 * j * t * t
        if t < t1 + t2:
            return 1.0 - 0.5 * a * t1 - a * (t - t1)
        tau = t - t1 - t2
        return max(0.5 * a * t1 - a * tau + 0.5 * j * tau * tau, 0.0)

    def brake_step(self) -> np.ndarray:
        """The next pose of the stop begun by :meth:`start_brake` (rate-limited)."""
        self._brake_t += DELTA_T
        return self._integrate(self._v0 * self._brake_scale(self._brake_t))

    @property
    def at_rest(self) -> bool:
        return float(np.abs(self.v).max()) < 1e-7 and float(np.abs(self.a).max()) < 1e-4

    def _integrate(self, dx: np.ndarray) -> np.ndarray:
        lim = np.empty(6)
        lim[:3] = _limit3(*self.lim_t, dx[:3], self.v[:3], self.a[:3])
        lim[3:] = _limit3(*self.lim_r, dx[3:], self.v[3:], self.a[3:])
        if float(np.abs(lim - dx).max()) > 1e-9:
            self.limited += 1
        T = np.eye(4)
        T[:3, 3] = self.T[:3, 3] + lim[:3] * DELTA_T
        T[:3, :3] = _rodrigues(lim[3:] * DELTA_T) @ self.T[:3, :3]
        self.a = (lim - self.v) / DELTA_T
        self.v = lim
        self.T = T
        return T


class TorqueRateLimiter:
    """The torque-rate limit the robot checks (``controller_torque_discontinuity``), one
    epsilon inside it, on the torques actually sent (and non-finite torques refused)."""

    def __init__(
        self,
        tau_max: np.ndarray,
        rate_nmps: float = MAX_TORQUE_RATE,
        cutoff_frequency: float = MAX_CUTOFF_FREQUENCY,
    ) -> None:
        self.tau_max = np.asarray(tau_max, dtype=float)
        self.cutoff_frequency = float(cutoff_frequency)
        self.step = min(rate_nmps, MAX_TORQUE_RATE) * DELTA_T
        self.last = np.zeros(7)

    def __call__(self, tau: np.ndarray, last: np.ndarray | None = None) -> np.ndarray:
        """``tau`` within the rate limit of ``last`` (the robot's ``tau_J_d``: the last
        command it holds, as libfranka's control loop uses) or of our previous output."""
        if last is not None:
            self.last = last
        if not np.all(np.isfinite(tau)):
            raise ValueError("commanded torque is not finite")
        if self.cutoff_frequency < MAX_CUTOFF_FREQUENCY:  # spinControl: filter, then limit
            tau = lowpass_filter(DELTA_T, tau, self.last, self.cutoff_frequency)
        t = np.clip(tau, self.last - self.step, self.last + self.step)
        t = np.clip(t, -self.tau_max, self.tau_max)
        self.last = t
        return t
