"""Execution templates: built-in, parameterised nominal motions in the task frame ``I``.

Every template takes the TCP start pose ``T_start`` (and, where it has one, the goal
``T_goal``) expressed in the stage's task frame ``I`` — z is the progress axis, pointing
into the target; x, y are lateral — and returns a :class:`Motion` ``T_I_traj(t)`` that
starts exactly at ``T_start``. Translations such as "along z" are along the axes of
``I`` (not of the TCP). Moves are rest-to-rest min-jerk segments timed by
:mod:`costream_compiler.motion.timing`, so pose, velocity and acceleration are continuous.

Templates (the :data:`TemplateName` vocabulary; :func:`build` dispatches by name):

* ``min_jerk_to`` — one segment to ``T_goal`` (a standoff or a goal).
* ``guarded_descent`` — straight along +z to ``T_goal`` and ``overshoot_m`` beyond it, timed
  so that the speed when crossing the goal is at most ``max_contact_speed_mps``; the
  compliant controller keeps pressing until a contact guard fires.
* ``insertion`` — +z by ``depth_m`` with an optional search superimposed: an Archimedean
  spiral ``r = pitch · φ / 2π`` in the x-y plane out to ``search_radius_m`` (then back to
  the axis), or a roll/pitch wiggle ``(rx, ry) = A (sin 2πnσ, sin 4πnσ)`` about the TCP,
  or a ``contact_spiral``: down onto the face around the mouth, the spiral at that height
  (the part slides on the face under the stage's force target until it drops into the
  mouth), then down to the depth on the axis.
* ``press_and_hold`` — approach ``T_goal``, press ``press_depth_m`` beyond it along +z, hold.
* ``lift`` — straight by ``height_m`` along ``axis_W_in_I`` (world up expressed in I).
* ``transfer`` — up to a clearance height, across to above the goal, down to ``T_goal``.
* ``coverage`` — zigzag or rectangular-spiral lanes over a region of the x-y plane at
  ``z = z_m`` (wiping), stopping at each corner.
* ``release_retreat`` — dwell while the gripper opens, then back off along −z.
* ``hold`` — constant pose for ``duration_s``.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence
from typing import Any, Literal, get_args

import numpy as np

from costream_compiler.motion.timing import (
    MotionLimits,
    min_jerk,
    min_jerk_duration,
    min_jerk_path,
    min_jerk_segment,
    timed_path,
)
from costream_compiler.motion.trajectory import Motion, Piece, constant_piece
from costream_plan.quat import qexp, qmul
from costream_plan.se3 import SE3

TemplateName = Literal[
    "min_jerk_to",
    "guarded_descent",
    "insertion",
    "press_and_hold",
    "lift",
    "transfer",
    "coverage",
    "release_retreat",
    "hold",
]
SearchPattern = Literal["none", "spiral", "wiggle", "contact_spiral"]
CoveragePattern = Literal["zigzag", "spiral"]

_Z = np.array([0.0, 0.0, 1.0])


def _shifted(T: SE3, d_I: np.ndarray | Sequence[float]) -> SE3:
    """``T`` translated by ``d_I`` (expressed in I), rotation unchanged."""
    return SE3(T.rotation, np.asarray(T.translation) + np.asarray(d_I, dtype=float))


def _unit(v: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    n = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if not (math.isfinite(n) and n > 1e-9):
        raise ValueError(f"{name} must be a non-zero 3-vector, got {list(np.ravel(v))}")
    return a / n


def _nonneg(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be finite and >= 0, got {value}")
    return v


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")
    return v


# ---- templates ---------------------------------------------------------------------
def min_jerk_to(T_start: SE3, T_goal: SE3, limits: MotionLimits) -> Motion:
    """Move to ``T_goal`` in one limit-respecting min-jerk segment."""
    return Motion.from_pieces([min_jerk_segment(T_start, T_goal, limits, label="move")])


def _min_jerk_tau_at(fraction: float) -> float:
    """``τ`` with ``s(τ) = fraction`` (bisection; ``s`` is monotone)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if float(min_jerk(mid)) < fraction:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def guarded_descent(
    T_start: SE3,
    T_goal: SE3,
    limits: MotionLimits,
    overshoot_m: float = 0.01,
    max_contact_speed_mps: float = 0.03,
    max_lateral_m: float = 0.005,
) -> Motion:
    """Straight line along +z through ``T_goal`` to ``overshoot_m`` beyond it.

    The min-jerk duration is the larger of the limit-based one and the one for which
    the speed at the goal (expected contact) is ``max_contact_speed_mps``:
    ``T >= L · 30 τ_g² (1 − τ_g)² / v_c`` with ``s(τ_g) = z_goal / L``.

    Raises:
        ValueError: if the goal is not ahead along +z, or ``T_start`` is more than
            ``max_lateral_m`` off the goal's z line (move to a standoff first).
    """
    overshoot_m = _nonneg(overshoot_m, "overshoot_m")
    v_c = _positive(max_contact_speed_mps, "max_contact_speed_mps")
    d = np.asarray(T_goal.translation) - np.asarray(T_start.translation)
    lateral = float(np.linalg.norm(d[:2]))
    if d[2] < -1e-9:
        raise ValueError(f"guarded_descent: the goal is {-d[2]:.4f} m behind the start along z")
    if lateral > max_lateral_m:
        raise ValueError(
            f"guarded_descent: start is {lateral * 1e3:.2f} mm off the goal's z axis "
            f"(max {max_lateral_m * 1e3:.2f} mm); add a min_jerk_to standoff stage first"
        )
    T_end = _shifted(T_goal, overshoot_m * _Z)
    L = float(np.linalg.norm(np.asarray(T_end.translation) - np.asarray(T_start.translation)))
    th = T_start.distance(T_end)[1]
    T = min_jerk_duration(L, th, limits)
    if L > 0.0:
        f = float(np.linalg.norm(d)) / L
        tau_g = _min_jerk_tau_at(min(f, 1.0))
        T = max(T, L * 30.0 * tau_g**2 * (1.0 - tau_g) ** 2 / v_c)
    piece = min_jerk_segment(T_start, T_end, limits, duration_s=T, label="descent")
    return Motion.from_pieces([piece])


def insertion(
    T_start: SE3,
    depth_m: float,
    limits: MotionLimits,
    search: SearchPattern = "none",
    search_radius_m: float = 0.002,
    search_pitch_m: float = 0.0005,
    wiggle_amplitude_rad: float = 0.02,
    wiggle_cycles: int = 4,
    max_speed_mps: float = 0.02,
    return_to_axis: bool = True,
    contact_m: float | None = None,
    spiral_speed_mps: float = 0.005,
    contact_speed_mps: float = 0.01,
) -> Motion:
    """Progress ``depth_m`` along +z with an optional search superimposed.

    Path parameter ``σ ∈ [0, 1]`` (min-jerk in time), offsets in I from ``T_start``:

    * ``none``: ``p = (0, 0, d σ)``.
    * ``spiral``: ``φ = φ_max σ``, ``r = pitch φ / 2π``, ``φ_max = 2π R / pitch``,
      ``p = (r cos φ, r sin φ, d σ)``; with ``return_to_axis`` a second segment returns
      laterally to ``(0, 0, d)`` so the motion ends on the axis.
    * ``wiggle``: ``p = (0, 0, d σ)``, ``R = exp([A sin 2πnσ, A sin 4πnσ, 0]) R_start``
      (rotation about the I axes through the TCP; zero at both ends).

    * ``contact_spiral`` (a cavity whose capture range — chamfer and play — is smaller than
      the anchor's lateral uncertainty): ``(0, 0, c)`` first, ``c = contact_m`` (the face
      plus a press depth), then the spiral at ``z = c`` (``r = pitch φ / 2π`` out to
      ``search_radius_m`` with ``φ ∝ √σ`` so the speed stays even, at most
      ``spiral_speed_mps``), then to ``(0, 0, d)``. The stage's
      force loop on the progress axis keeps the part on the face while it slides; the pitch
      is below twice the capture range so the spiral passes within it of every point.

    ``max_speed_mps`` caps the linear speed (insertion is a contact motion).
    """
    depth = _nonneg(depth_m, "depth_m")
    lim = limits.with_speed(_positive(max_speed_mps, "max_speed_mps"))
    p0 = np.asarray(T_start.translation, dtype=float)
    q0 = T_start.quat_wxyz
    T_end = _shifted(T_start, depth * _Z)
    if search == "none":
        return Motion.from_pieces([min_jerk_segment(T_start, T_end, lim, label="insert")])
    if search == "spiral":
        R = _positive(search_radius_m, "search_radius_m")
        pitch = _positive(search_pitch_m, "search_pitch_m")
        phi_max = 2.0 * math.pi * R / pitch

        def spiral(sig: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            sig = np.asarray(sig, dtype=float)
            phi = phi_max * sig
            r = pitch * phi / (2.0 * math.pi)
            off = np.stack([r * np.cos(phi), r * np.sin(phi), depth * sig], axis=1)
            return p0 + off, np.tile(q0, (len(sig), 1))

        piece = timed_path(spiral, lim, label="spiral_search")
        pieces: list[Piece] = [piece]
        if return_to_axis:
            pieces.append(
                min_jerk_segment(piece.pose(piece.duration_s), T_end, lim, label="center")
            )
        return Motion.from_pieces(pieces)
    if search == "contact_spiral":
        R = _positive(search_radius_m, "search_radius_m")
        pitch = _positive(search_pitch_m, "search_pitch_m")
        if contact_m is None or not 0.0 <= contact_m <= depth:
            raise ValueError(
                f"contact_spiral needs contact_m within [0, depth_m], got {contact_m!r}"
            )
        T_face = _shifted(T_start, contact_m * _Z)
        # onto the face no faster than a contact may be met: the force loop runs ahead of
        # the nominal in free space, so the part meets the face before the nominal does
        down = min_jerk_segment(
            T_start, T_face, limits.with_speed(min(lim.v_max_mps, contact_speed_mps)),
            label="to_face",
        )  # fmt: skip
        phi_max = 2.0 * math.pi * R / pitch
        p_face = np.asarray(T_face.translation, dtype=float)

        def on_face(sig: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # φ ∝ √σ: the arc length π r² / pitch grows linearly in σ (an even speed)
            sig = np.asarray(sig, dtype=float)
            phi = phi_max * np.sqrt(np.clip(sig, 0.0, 1.0))
            r = pitch * phi / (2.0 * math.pi)
            off = np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros_like(sig)], axis=1)
            return p_face + off, np.tile(q0, (len(sig), 1))

        v_spiral = min(_positive(spiral_speed_mps, "spiral_speed_mps"), lim.v_max_mps)
        spiral_piece = timed_path(on_face, limits.with_speed(v_spiral), label="face_spiral")
        T_spiral_end = spiral_piece.pose(spiral_piece.duration_s)
        end = min_jerk_segment(T_spiral_end, T_end, lim, label="insert")
        return Motion.from_pieces([down, spiral_piece, end])
    if search == "wiggle":
        A = _nonneg(wiggle_amplitude_rad, "wiggle_amplitude_rad")
        n = int(wiggle_cycles)
        if n < 1:
            raise ValueError(f"wiggle_cycles must be >= 1, got {wiggle_cycles}")

        def wiggle(sig: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            sig = np.asarray(sig, dtype=float)
            w = np.stack(
                [
                    A * np.sin(2 * math.pi * n * sig),
                    A * np.sin(4 * math.pi * n * sig),
                    np.zeros_like(sig),
                ],
                axis=1,
            )
            P = p0 + depth * sig[:, None] * _Z
            return P, qmul(qexp(w), q0)

        return Motion.from_pieces([timed_path(wiggle, lim, label="wiggle_insert")])
    raise ValueError(
        f"unknown search pattern {search!r}; valid: {', '.join(get_args(SearchPattern))}"
    )


def press_and_hold(
    T_start: SE3,
    T_goal: SE3,
    press_depth_m: float,
    hold_s: float,
    limits: MotionLimits,
    max_contact_speed_mps: float = 0.02,
) -> Motion:
    """Approach ``T_goal``, press ``press_depth_m`` beyond it along +z (slowly), hold ``hold_s``."""
    depth = _nonneg(press_depth_m, "press_depth_m")
    hold_s = _nonneg(hold_s, "hold_s")
    T_press = _shifted(T_goal, depth * _Z)
    press_limits = limits.with_speed(_positive(max_contact_speed_mps, "max_contact_speed_mps"))
    return Motion.from_pieces(
        [
            min_jerk_segment(T_start, T_goal, limits, label="approach"),
            min_jerk_segment(T_goal, T_press, press_limits, label="press"),
            constant_piece(T_press, hold_s, "hold"),
        ]
    )


def lift(
    T_start: SE3,
    height_m: float,
    limits: MotionLimits,
    axis_W_in_I: Sequence[float] = (0.0, 0.0, -1.0),
) -> Motion:
    """Move straight by ``height_m`` along ``axis_W_in_I`` (world up in I; default −z_I)."""
    h = _nonneg(height_m, "height_m")
    up = _unit(axis_W_in_I, "axis_W_in_I")
    return Motion.from_pieces(
        [min_jerk_segment(T_start, _shifted(T_start, h * up), limits, label="lift")]
    )


def transfer(
    T_start: SE3,
    T_goal: SE3,
    clearance_height_m: float,
    limits: MotionLimits,
    up_in_I: Sequence[float] = (0.0, 0.0, -1.0),
) -> Motion:
    """Up, across, down: rest-to-rest through two clearance waypoints.

    The clearance level is ``clearance_height_m`` above the higher of start and goal
    (heights measured along ``up_in_I``). The rotation changes only on the across leg.
    """
    c = _nonneg(clearance_height_m, "clearance_height_m")
    up = _unit(up_in_I, "up_in_I")
    h0 = float(up @ T_start.translation)
    h1 = float(up @ T_goal.translation)
    level = max(h0, h1) + c
    W1 = _shifted(T_start, (level - h0) * up)
    W2 = _shifted(T_goal, (level - h1) * up)
    return min_jerk_path([T_start, W1, W2, T_goal], limits, labels=["up", "across", "down"])


def coverage_waypoints_xy(
    region_size_m: Sequence[float],
    lane_spacing_m: float,
    pattern: CoveragePattern = "zigzag",
    center_xy_m: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """Lane corner points ``(M, 2)`` covering a ``lx × ly`` rectangle.

    ``zigzag``: ``n = ceil(ly / h)`` lanes along x at ``y_k = −ly/2 + (k + ½) ly/n``, so
    every point of the region is within ``h/2`` of the path. ``spiral``: rectangular rings
    inset by ``h/2 + k h`` (plus a centre line), every point within ``h/√2`` of the path.
    """
    lx, ly = (_positive(v, "region_size_m") for v in region_size_m)
    h = _positive(lane_spacing_m, "lane_spacing_m")
    hx, hy = 0.5 * lx, 0.5 * ly
    pts: list[tuple[float, float]] = []
    if pattern == "zigzag":
        n = max(1, math.ceil(ly / h - 1e-9))
        for k in range(n):
            y = -hy + (k + 0.5) * ly / n
            xs = (-hx, hx) if k % 2 == 0 else (hx, -hx)
            pts += [(xs[0], y), (xs[1], y)]
    elif pattern == "spiral":
        m = min(hx, hy)
        insets = []
        e = 0.5 * h
        while e < m - 1e-12:
            insets.append(e)
            e += h
        if not insets or m - insets[-1] > 0.5 * h:
            insets.append(m)  # centre line
        for k, e in enumerate(insets):
            ax, ay = hx - e, hy - e
            pts += [(-ax, -ay), (ax, -ay), (ax, ay), (-ax, ay)]
            if k + 1 < len(insets):
                pts.append((-ax, -(hy - insets[k + 1])))
    else:
        raise ValueError(f"unknown coverage pattern {pattern!r}; valid: zigzag, spiral")
    out = np.asarray(pts) + np.asarray(center_xy_m, dtype=float)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-9])
    return out[keep]


def coverage(
    T_start: SE3,
    region_size_m: Sequence[float],
    lane_spacing_m: float,
    limits: MotionLimits,
    pattern: CoveragePattern = "zigzag",
    center_xy_m: Sequence[float] = (0.0, 0.0),
    z_m: float = 0.0,
) -> Motion:
    """Wipe a ``region_size_m = (lx, ly)`` rectangle of the task x-y plane at ``z = z_m``.

    Moves from ``T_start`` to the first lane corner, then rest-to-rest along the lanes of
    :func:`coverage_waypoints_xy`, keeping the start orientation.
    """
    xy = coverage_waypoints_xy(region_size_m, lane_spacing_m, pattern, center_xy_m)
    R = T_start.rotation
    waypoints = [T_start] + [SE3(R, [x, y, float(z_m)]) for x, y in xy]
    labels = ["approach"] + [f"lane{i}" for i in range(len(xy) - 1)]
    return min_jerk_path(waypoints, limits, labels=labels)


def release_retreat(
    T_start: SE3, retreat_m: float, limits: MotionLimits, dwell_s: float = 0.5
) -> Motion:
    """Hold for ``dwell_s`` (gripper opens), then back off ``retreat_m`` along −z."""
    d = _nonneg(retreat_m, "retreat_m")
    T_back = _shifted(T_start, -d * _Z)
    return Motion.from_pieces(
        [
            constant_piece(T_start, _nonneg(dwell_s, "dwell_s"), "release"),
            min_jerk_segment(T_start, T_back, limits, label="retreat"),
        ]
    )


def hold(T_start: SE3, duration_s: float) -> Motion:
    """Constant pose for ``duration_s`` seconds (grasp / release dwell)."""
    return Motion.from_pieces([constant_piece(T_start, _nonneg(duration_s, "duration_s"))])


# ---- dispatch ------------------------------------------------------------------------
_TEMPLATES: dict[str, Callable[..., Motion]] = {
    "min_jerk_to": min_jerk_to,
    "guarded_descent": guarded_descent,
    "insertion": insertion,
    "press_and_hold": press_and_hold,
    "lift": lift,
    "transfer": transfer,
    "coverage": coverage,
    "release_retreat": release_retreat,
    "hold": hold,
}
assert set(_TEMPLATES) == set(get_args(TemplateName))
_SUPPLIED = ("T_start", "T_goal", "limits")
REQUIRED = inspect.Parameter.empty
"""Marker in :func:`template_parameters` for a parameter without a default."""


def template_parameters(template: TemplateName) -> dict[str, Any]:
    """Parameters a template takes from ``params`` → default (or :data:`REQUIRED`)."""
    fn = _get(template)
    return {
        name: p.default
        for name, p in inspect.signature(fn).parameters.items()
        if name not in _SUPPLIED
    }


def uses_goal(template: TemplateName) -> bool:
    """Whether the template needs ``T_goal``."""
    return "T_goal" in inspect.signature(_get(template)).parameters


def _get(template: str) -> Callable[..., Motion]:
    try:
        return _TEMPLATES[template]
    except KeyError:
        raise ValueError(
            f"unknown motion template {template!r}; valid: {', '.join(_TEMPLATES)}"
        ) from None


def build(
    template: TemplateName,
    params: dict[str, Any],
    T_start: SE3,
    T_goal: SE3 | None,
    limits: MotionLimits,
) -> Motion:
    """Build the motion of ``template`` with ``params`` (dispatch by name).

    Raises:
        ValueError: unknown template (lists the valid names), unknown or missing params
            (lists the accepted ones), or a template that needs ``T_goal`` without one.
    """
    fn = _get(template)
    sig = inspect.signature(fn)
    accepted = template_parameters(template)
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise ValueError(
            f"template {template!r}: unknown parameter(s) {', '.join(unknown)}; "
            f"accepted: {', '.join(accepted) or '(none)'}"
        )
    missing = [k for k, d in accepted.items() if d is REQUIRED and k not in params]
    if missing:
        raise ValueError(f"template {template!r}: missing parameter(s) {', '.join(missing)}")
    kwargs: dict[str, Any] = dict(params)
    kwargs["T_start"] = T_start
    if "T_goal" in sig.parameters:
        if T_goal is None:
            raise ValueError(f"template {template!r} needs a goal pose (T_goal)")
        kwargs["T_goal"] = T_goal
    if "limits" in sig.parameters:
        kwargs["limits"] = limits
    return fn(**kwargs)
