"""Limit-respecting time parametrisation of task-frame motions (min-jerk / quintic).

Minimum-jerk profile (Flash & Hogan) on normalised time ``τ = t / T``:

    s(τ) = 10 τ³ − 15 τ⁴ + 6 τ⁵,   s(0) = 0, s(1) = 1,  ṡ, s̈ zero at both ends,
    max ds/dt   = 1.875 / T        (at τ = 1/2),
    max d²s/dt² = 5.7735 / T²      (= 10/√3, at τ = 1/2 ∓ √3/6).

A segment between poses ``T_0`` and ``T_1`` moves the translation along the straight
line (length ``L``) and the rotation along the geodesic (angle ``θ``) with the same
``s(t)``: ``T(t) = T_0.interpolate(T_1, s(t/T))``. Its linear speed is ``L ṡ`` and its
angular speed ``θ ṡ`` (constant body axis), so the smallest duration meeting the limits is

    T = max(1.875 L / v_max, sqrt(5.7735 L / a_max),
            1.875 θ / w_max, sqrt(5.7735 θ / α_max), T_floor).

For a general geometric path ``p(σ), R(σ)``, ``σ ∈ [0, 1]`` (spiral search, wiggle),
:func:`timed_path` uses the same ``σ = s(t/T)``; velocity scales as ``1/T`` and
acceleration as ``1/T²`` exactly, so evaluating the path once at ``T = 1`` on a fine grid
(finite differences) gives the smallest ``T`` in closed form.

Multi-segment paths (:func:`min_jerk_path`) are **rest-to-rest**: every segment starts
and ends at zero velocity and acceleration, so pose, velocity and acceleration are
continuous at every join (the robot stops briefly at each waypoint).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from costream_compiler.motion.trajectory import Motion, Piece, constant_piece
from costream_plan.quat import (
    qconj,
    qexp,
    qlog,
    qmul,
    sign_continuous,
    spatial_angular_velocity,
)
from costream_plan.se3 import SE3

MIN_JERK_PEAK_VEL = 1.875
"""Peak of ds/dτ for the min-jerk profile."""
MIN_JERK_PEAK_ACC = 10.0 / math.sqrt(3.0)
"""Peak of |d²s/dτ²| for the min-jerk profile (≈ 5.7735)."""


@dataclass(frozen=True)
class MotionLimits:
    """Cartesian limits of the nominal TCP motion (all > 0).

    Attributes:
        v_max_mps: Linear speed limit (m/s).
        a_max_mps2: Linear acceleration limit (m/s²).
        w_max_radps: Angular speed limit (rad/s).
        alpha_max_radps2: Angular acceleration limit (rad/s²).
        min_duration_s: Floor on the duration of any moving segment (s, >= 0).
    """

    v_max_mps: float
    a_max_mps2: float
    w_max_radps: float
    alpha_max_radps2: float
    min_duration_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("v_max_mps", "a_max_mps2", "w_max_radps", "alpha_max_radps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"MotionLimits.{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.min_duration_s) and self.min_duration_s >= 0.0):
            raise ValueError(f"MotionLimits.min_duration_s must be >= 0, got {self.min_duration_s}")

    def scaled(self, factor: float) -> MotionLimits:
        """Limits with speeds scaled by ``factor`` and accelerations by ``factor²``."""
        return MotionLimits(
            self.v_max_mps * factor,
            self.a_max_mps2 * factor**2,
            self.w_max_radps * factor,
            self.alpha_max_radps2 * factor**2,
            self.min_duration_s,
        )

    def with_speed(self, v_max_mps: float) -> MotionLimits:
        """The same limits with a lower linear speed cap (``min`` of both)."""
        return MotionLimits(
            min(self.v_max_mps, v_max_mps),
            self.a_max_mps2,
            self.w_max_radps,
            self.alpha_max_radps2,
            self.min_duration_s,
        )


FRANKA_CARTESIAN_LIMITS = MotionLimits(1.7, 13.0, 2.5, 25.0)
"""Franka Panda hardware Cartesian limits (DESIGN §5); never plan at these."""
DEFAULT_LIMITS = MotionLimits(0.25, 1.0, 1.0, 4.0)
"""Conservative default for nominal motions (≈ 15 % of the hardware speed limits)."""


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`` with ``τ`` clamped to ``[0, 1]``."""
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return x**3 * (10.0 + x * (-15.0 + 6.0 * x))


def min_jerk_duration(distance_m: float, angle_rad: float, limits: MotionLimits) -> float:
    """Smallest min-jerk duration for a move of ``distance_m`` and ``angle_rad`` (closed form)."""
    if distance_m < 0.0 or angle_rad < 0.0:
        raise ValueError("distance and angle must be >= 0")
    if distance_m == 0.0 and angle_rad == 0.0:
        return 0.0
    return max(
        MIN_JERK_PEAK_VEL * distance_m / limits.v_max_mps,
        math.sqrt(MIN_JERK_PEAK_ACC * distance_m / limits.a_max_mps2),
        MIN_JERK_PEAK_VEL * angle_rad / limits.w_max_radps,
        math.sqrt(MIN_JERK_PEAK_ACC * angle_rad / limits.alpha_max_radps2),
        limits.min_duration_s,
    )


def min_jerk_segment(
    T_start: SE3,
    T_goal: SE3,
    limits: MotionLimits,
    duration_s: float | None = None,
    label: str = "move",
) -> Piece:
    """A rest-to-rest min-jerk piece ``T_start → T_goal`` (straight line + geodesic).

    Args:
        T_start: Start pose in the task frame.
        T_goal: Goal pose in the task frame (reached exactly at the end).
        limits: Cartesian limits; the duration is the smallest that respects them.
        duration_s: Optional longer duration (must be at least the limit-based one).
        label: Name of the piece.
    """
    p0 = np.asarray(T_start.translation, dtype=float)
    p1 = np.asarray(T_goal.translation, dtype=float)
    q0 = T_start.quat_wxyz
    q1 = T_goal.quat_wxyz
    w_body = qlog(qmul(qconj(q0), q1))
    L = float(np.linalg.norm(p1 - p0))
    th = float(np.linalg.norm(w_body))
    if L < 1e-12 and th < 1e-12:
        return constant_piece(T_start, 0.0 if duration_s is None else duration_s, label)
    T = min_jerk_duration(L, th, limits)
    if duration_s is not None:
        if duration_s < T * (1.0 - 1e-9):
            raise ValueError(
                f"duration {duration_s:.4f} s is shorter than the {T:.4f} s the limits allow"
            )
        T = float(duration_s)

    def evaluate(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        s = min_jerk(tau / T)
        P = p0 + s[:, None] * (p1 - p0)
        Q = qmul(q0, qexp(s[:, None] * w_body))
        done = s >= 1.0
        P[done] = p1
        Q[done] = q1
        return P, Q

    return Piece(T, evaluate, label)


def min_jerk_path(
    waypoints: Sequence[SE3],
    limits: MotionLimits,
    dwell_s: float = 0.0,
    labels: Sequence[str] | None = None,
) -> Motion:
    """Rest-to-rest min-jerk motion through ``waypoints`` (first = start, last = goal).

    Each segment gets its own limit-based duration; ``dwell_s`` holds at every interior
    waypoint. Velocity and acceleration are zero at every join, hence continuous.
    """
    if len(waypoints) < 1:
        raise ValueError("min_jerk_path needs at least one waypoint")
    pieces: list[Piece] = []
    if len(waypoints) == 1:
        return Motion.from_pieces([constant_piece(waypoints[0], 0.0, "hold")])
    for i in range(len(waypoints) - 1):
        label = labels[i] if labels is not None else f"segment{i}"
        if i > 0 and dwell_s > 0.0:
            pieces.append(constant_piece(waypoints[i], dwell_s, "dwell"))
        pieces.append(min_jerk_segment(waypoints[i], waypoints[i + 1], limits, label=label))
    return Motion.from_pieces(pieces)


GeometricPath = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""Path parameter ``σ ∈ [0, 1]`` ``(M,)`` -> positions ``(M, 3)`` and quaternions ``(M, 4)``."""


def timed_path(
    path: GeometricPath,
    limits: MotionLimits,
    label: str = "path",
    n_grid: int = 4001,
    safety: float = 1.002,
) -> Piece:
    """Time a geometric path with ``σ = s(t/T)`` and the smallest ``T`` meeting ``limits``.

    The path is evaluated once at ``T = 1`` on ``n_grid`` points; finite differences give
    the peak linear/angular speed ``V₁, W₁`` and acceleration ``A₁, Α₁``, and
    ``T = safety · max(V₁/v_max, √(A₁/a_max), W₁/w_max, √(Α₁/α_max), T_floor)``.
    The ``safety`` factor covers the finite-difference error (curvatures here are smooth).
    """
    tau = np.linspace(0.0, 1.0, n_grid)
    d = tau[1] - tau[0]
    P, Q = path(min_jerk(tau))
    Q = sign_continuous(Q)
    v = np.gradient(P, d, axis=0)
    a = np.gradient(v, d, axis=0)
    w = spatial_angular_velocity(Q, d)
    al = np.diff(w, axis=0) / d
    V1 = float(np.max(np.linalg.norm(v, axis=1)))
    A1 = float(np.max(np.linalg.norm(a, axis=1)))
    W1 = float(np.max(np.linalg.norm(w, axis=1), initial=0.0))
    Al1 = float(np.max(np.linalg.norm(al, axis=1), initial=0.0))
    T = safety * max(
        V1 / limits.v_max_mps,
        math.sqrt(A1 / limits.a_max_mps2),
        W1 / limits.w_max_radps,
        math.sqrt(Al1 / limits.alpha_max_radps2),
        limits.min_duration_s,
    )
    P1, Q1 = path(np.array([1.0]))

    def evaluate(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = min_jerk(t / T)
        Pt, Qt = path(s)
        done = s >= 1.0
        Pt[done] = P1[0]
        Qt[done] = Q1[0]
        return Pt, Qt

    return Piece(T, evaluate, label)
