"""Compliant controllers: torque-level Cartesian impedance and position-based admittance.

**Cartesian impedance** (per tick, world-aligned TCP twist coordinates ``[v; w]``)::

    e   = [p_cmd - p ;  log(R_cmd R^T)]           clipped to the packet's error clip
    F   = K_W e - D_W (J dq)                     K_W = Ad_R K Ad_R^T, K diagonal in frame F
    tau = J^T F + nle(q, dq) + N (k_ns (q_ns - q) - d_ns dq)
    N   = I - J^T (J J^T)^-1 J                   (nullspace posture, static projector)

**Position-based admittance** (outer loop on the packet's admittance axes, frame F)::

    M_a x'' + D_a x' + K_a x = db(F_ext,F) + F_target       |x_i| <= max_correction_i

``db`` is a deadband of the calibration's wrench-estimate uncertainty (the estimate reads
up to ~1 N and ~0.3 N m of unmodelled joint friction and model error while the arm moves
in free space): an axis complies only with what the estimate cannot have made up. It acts
on axes without a force target only; a force-regulated axis keeps its set point.

``F_ext = (J^T)^+ tau_ext`` is the wrench the environment applies to the robot, estimated
from joint torques (never read from contacts); the correction ``x`` (translation in metres,
rotation in radians, axes of F) displaces the commanded pose, which the impedance loop then
tracks. A force target along the progress axis pushes ``x`` into the surface until the
environment pushes back with that force.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from costream_plan.model import Controller, Ownership
from costream_plan.se3 import SE3, so3_exp, so3_log

_EPS6 = 1e-6 * np.eye(6)
_EYE7 = np.eye(7)


def jjt_inverse(J: np.ndarray) -> np.ndarray:
    """``(J J^T + εI)^-1`` — shared by the wrench estimate and the nullspace projector."""
    return np.linalg.inv(J @ J.T + _EPS6)


def nullspace_projector(J: np.ndarray, JJt_inv: np.ndarray | None = None) -> np.ndarray:
    """``N = I - J^T (J^T)^+`` (static projector of the posture torque)."""
    if JJt_inv is None:
        JJt_inv = jjt_inverse(J)
    return _EYE7 - J.T @ (JJt_inv @ J)


def wrench_from_tau_ext(
    J: np.ndarray, tau_ext: np.ndarray, JJt_inv: np.ndarray | None = None
) -> np.ndarray:
    """``F_ext = (J^T)^+ tau_ext = (J J^T)^-1 J tau_ext`` (6,)."""
    if JJt_inv is None:
        JJt_inv = jjt_inverse(J)
    return JJt_inv @ (J @ tau_ext)


def _block_rot(R: np.ndarray) -> np.ndarray:
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[3:, 3:] = R
    return A


class CartesianImpedance:
    """Torque-level Cartesian impedance with gains in the composition frame's axes."""

    def __init__(self, ctrl: Controller) -> None:
        self.K = np.asarray(ctrl.stiffness, dtype=float)
        self.D = np.asarray(ctrl.damping, dtype=float)
        self.clip_m = float(ctrl.error_clip.translation_m)
        self.clip_rad = float(ctrl.error_clip.rotation_rad)
        self.k_ns = float(ctrl.nullspace_stiffness)
        self.d_ns = 2.0 * math.sqrt(self.k_ns)
        self.q_ns = np.asarray(ctrl.nullspace_posture_q, dtype=float)
        self._R_gain: np.ndarray | None = None
        self._KW = np.diag(self.K)
        self._DW = np.diag(self.D)

    @property
    def gains_world(self) -> tuple[np.ndarray, np.ndarray]:
        """``(K_W, D_W)``: the 6x6 stiffness and damping in world axes (see set_gain_frame)."""
        return self._KW, self._DW

    def set_gain_frame(self, R_W_F: np.ndarray) -> None:
        """Rotate the diagonal gains into world axes (once per stage or anchor change)."""
        A = _block_rot(R_W_F)
        self._KW = A @ np.diag(self.K) @ A.T
        self._DW = A @ np.diag(self.D) @ A.T

    def pose_error(self, T_cmd: SE3, T: SE3) -> np.ndarray:
        """Clipped ``[p_cmd - p; log(R_cmd R^T)]`` (also kept as ``last_error`` for logs)."""
        e = np.empty(6)
        e[:3] = T_cmd.translation - T.translation
        e[3:] = so3_log(T_cmd.rotation @ T.rotation.T)
        n = math.sqrt(float(e[:3] @ e[:3]))
        if n > self.clip_m:
            e[:3] *= self.clip_m / n
        n = math.sqrt(float(e[3:] @ e[3:]))
        if n > self.clip_rad:
            e[3:] *= self.clip_rad / n
        self.last_error = e
        return e

    def torque(
        self,
        T_cmd: SE3,
        T: SE3,
        J: np.ndarray,
        q: np.ndarray,
        dq: np.ndarray,
        nle: np.ndarray,
        v_cmd: np.ndarray | None = None,
        JJt_inv: np.ndarray | None = None,
        N: np.ndarray | None = None,
        e: np.ndarray | None = None,
        F_add_W: np.ndarray | None = None,
    ) -> np.ndarray:
        """Total joint torque (gravity included, since ``nle`` includes it).

        ``JJt_inv`` / ``N`` may be passed in when the caller refreshes them less often
        than every tick (the executor does, every few ms); ``e`` the pose error when the
        caller has computed it (:meth:`pose_error`); ``F_add_W`` a wrench added to the
        impedance's (world axes: the tracking integral's).
        """
        e = self.pose_error(T_cmd, T) if e is None else e
        v = J @ dq
        if v_cmd is not None:
            v = v - v_cmd
        F = self._KW @ e - self._DW @ v
        if F_add_W is not None:
            F = F + F_add_W
        if N is None:
            N = nullspace_projector(J, JJt_inv)
        tau_ns = N @ (self.k_ns * (self.q_ns - q) - self.d_ns * dq)
        return J.T @ F + nle + tau_ns


class TrackingIntegral:
    """Integral action on the impedance's pose error, in the composition frame's axes.

    Joint friction and a payload the model does not know leave a Cartesian impedance short
    of its command by ``F / K`` (about 1 mm at 2000 N/m under 0.1-0.5 N m of joint friction).
    Each tick the clipped pose error ``e`` (world axes) is integrated into a wrench
    ``I_F += rate_per_s * K_F * (R_W_F^T e) dt``, clamped per axis to ``max_force_n`` /
    ``max_torque_nm``, and frozen while ``|F_rel| > freeze_force_n`` (a contact is not
    friction: no wind-up against it) -- except in a stage with a force target (a wipe, a
    press), which is in contact by design: there the motion axes keep following their path
    against the contact's friction (a wipe's eraser lagged 4-8 mm behind its lanes). On
    the axes the force loop owns (the admittance's, and a force target's) it does not
    integrate: the part's contact decides where the arm goes there, and the correction
    stays what it was. The wrench is kept in world axes
    (``I_W``) and carried across stages, so a stage change does not drop the correction
    the arm is standing on.
    """

    def __init__(self, ctrl: Controller, dt_s: float, force_axes: np.ndarray | None = None) -> None:
        ig = ctrl.integral
        K = np.asarray(ctrl.stiffness, dtype=float)
        held = np.asarray(ctrl.force_target, dtype=float) != 0.0
        if force_axes is not None:
            held = held | np.asarray(force_axes, dtype=bool)
        self.gain = np.where(held, 0.0, float(ig.rate_per_s) * K)
        self.max = np.array([ig.max_force_n] * 3 + [ig.max_torque_nm] * 3, dtype=float)
        # a stage with a force target (a wipe, a press) is in contact by design: its motion
        # axes follow their path against the contact's friction, so they never freeze
        target = np.asarray(ctrl.force_target, dtype=float) != 0.0
        self.freeze_n = math.inf if target.any() else float(ig.freeze_force_n)
        self.dt = dt_s

    def step(self, I_W: np.ndarray, e_W: np.ndarray, fmag: float, R_W_F: np.ndarray) -> None:
        """Advance ``I_W`` (6, world axes) in place by one tick of error ``e_W``."""
        if fmag > self.freeze_n:
            return
        I_F = np.concatenate([R_W_F.T @ I_W[:3], R_W_F.T @ I_W[3:]])
        e_F = np.concatenate([R_W_F.T @ e_W[:3], R_W_F.T @ e_W[3:]])
        I_F = np.clip(I_F + self.gain * e_F * self.dt, -self.max, self.max)
        I_W[:3] = R_W_F @ I_F[:3]
        I_W[3:] = R_W_F @ I_F[3:]


def admittance_axes(ctrl: Controller, ownership: Ownership) -> np.ndarray:
    """Where the admittance loop runs: the compliant axes of an admittance profile that the
    composition's ownership gives to the force loop (paper, Sec. "Controller Compiler")."""
    if ctrl.mode != "admittance":
        return np.zeros(6, dtype=bool)
    return np.asarray(ctrl.compliant_axes, dtype=bool) & np.asarray(ownership.mask("force"))


class Admittance:
    """Bounded pose correction from the measured wrench on the admittance axes.

    The force target acts on the force loop's axes only (zero elsewhere)."""

    def __init__(self, ctrl: Controller, ownership: Ownership, dt_s: float) -> None:
        self.axes = admittance_axes(ctrl, ownership)
        a = ctrl.admittance
        self.M = np.asarray(a.mass, dtype=float)
        self.Dm = np.asarray(a.damping, dtype=float)
        self.Km = np.asarray(a.stiffness, dtype=float)
        self.max_corr = np.asarray(a.max_correction, dtype=float)
        self.F_target = np.where(self.axes, np.asarray(ctrl.force_target, dtype=float), 0.0)
        #: per axis, the wrench the loop ignores (0 where a force target regulates the axis)
        self.deadband = np.where(
            self.axes & (self.F_target == 0.0), np.asarray(a.deadband, dtype=float), 0.0
        )
        self.dt = dt_s
        self.x = np.zeros(6)
        self.active = bool(self.axes.any())
        # the loop runs on the admittance axes only (index subset, fixed per stage)
        self._idx = np.flatnonzero(self.axes)
        i = self._idx
        self._inv_m, self._D, self._K = 1.0 / self.M[i], self.Dm[i], self.Km[i]
        self._xmax, self._Ft, self._db = self.max_corr[i], self.F_target[i], self.deadband[i]
        self._x = np.zeros(len(i))
        self._v = np.zeros(len(i))

    @property
    def inverse_mass(self) -> np.ndarray:
        """``1 / M`` on the admittance axes, 0 elsewhere (6,)."""
        out = np.zeros(6)
        out[self._idx] = self._inv_m
        return out

    def reset(self) -> None:
        self.x = np.zeros(6)
        self._x = np.zeros(len(self._idx))
        self._v = np.zeros(len(self._idx))

    def step(self, F_ext_F: np.ndarray) -> np.ndarray:
        """Advance one tick (semi-implicit Euler); returns the correction twist in F."""
        if not self.active:
            return self.x
        i = self._idx
        f = F_ext_F[i]
        f = np.sign(f) * np.maximum(np.abs(f) - self._db, 0.0)
        acc = (f + self._Ft - self._D * self._v - self._K * self._x) * self._inv_m
        v = self._v + acc * self.dt
        x = self._x + v * self.dt
        clipped = np.minimum(np.maximum(x, -self._xmax), self._xmax)
        self._v = np.where(clipped != x, 0.0, v)  # stop at the correction bound
        self._x = clipped
        self.x = np.zeros(6)
        self.x[i] = clipped
        return self.x

    @staticmethod
    def apply(T_cmd: SE3, x_F: np.ndarray, R_W_F: np.ndarray) -> SE3:
        """Displace ``T_cmd`` by the correction ``x_F`` (axes of F, about the TCP)."""
        if not x_F.any():
            return T_cmd
        dp = R_W_F @ x_F[:3]
        dR = so3_exp(R_W_F @ x_F[3:])
        return SE3._fast(dR @ T_cmd.rotation, T_cmd.translation + dp)


class TorqueSafety:
    """Every tick: limit the torque rate and saturate to the joint torque limits.

    As on the Franka, the rate limit (1000 Nm/s) applies to the user torque — the command
    without gravity, which the robot compensates itself — and the total is saturated to the
    joint torque limits.
    """

    def __init__(self, limits: dict[str, Any], dt_s: float) -> None:
        self.tau_max = np.asarray(limits["joint_torque_nm"], dtype=float)
        self.dtau_max = float(limits["joint_torque_rate_nmps"]) * dt_s
        self.last_user = np.zeros_like(self.tau_max)
        self._last: tuple[np.ndarray, ...] | None = None

    @property
    def saturated(self) -> bool:
        """Whether the last call limited the rate or saturated the total (computed on read)."""
        if self._last is None:
            return False
        tau_user, user, total, gravity = self._last
        return bool((user != tau_user).any() or (total != user + gravity).any())

    def __call__(self, tau_user: np.ndarray, gravity: np.ndarray) -> np.ndarray:
        """``tau_user`` excludes gravity; returns the safe total torque (gravity included)."""
        if not math.isfinite(float(tau_user.sum())):
            tau_user = self.last_user  # a broken computation holds the last safe command
        lo, hi = self.last_user - self.dtau_max, self.last_user + self.dtau_max
        user = np.minimum(np.maximum(tau_user, lo), hi)
        total = np.minimum(np.maximum(user + gravity, -self.tau_max), self.tau_max)
        self._last = (tau_user, user, total, gravity)
        self.last_user = total - gravity
        return total
