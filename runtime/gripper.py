"""Franka Hand commands with libfranka's ``franka::Gripper`` semantics, for any backend.

The real hand is not a position servo the controller drives every tick: it is sent one goal
at a time, ``move(width, speed)`` or ``grasp(width, speed, force, epsilon_inner,
epsilon_outer)`` (libfranka ``franka::Gripper``; the same fields as franka_ros'
``franka_gripper/Move`` and ``Grasp`` actions). A grasp closes at ``speed`` until the
fingers are blocked, then squeezes with ``force``; it counts as grasped when the width it
stops at lies within ``[width - epsilon_inner, width + epsilon_outer]`` (libfranka's
``GripperState.is_grasped``). A :class:`GripperGoal` carries one such goal in each tick's
:class:`~costream_runtime.backend.Command`, so the stage code that drives the simulated hand
drives the hardware unchanged.

Limits of the Franka Hand (Franka Emika product data sheet and libfranka / franka_ros
documentation): 0–80 mm opening, 70 N continuous and 140 N peak grasp force, speed at most
about 0.1 m/s of opening width (franka_ros' Grasp action: "speed of gripper, default 0.1",
force "within [0, 70]"). Goals outside these are clipped by :func:`move` / :func:`grasp`.
"""

from __future__ import annotations

import math
from typing import Any, Literal, NamedTuple

import numpy as np

from costream_plan.se3 import SE3

MAX_WIDTH_M: float = 0.08
#: opening-width speed limit of the hand (both fingers together), m/s
MAX_SPEED_MPS: float = 0.1
#: continuous grasp force (the commandable maximum), N
CONTINUOUS_FORCE_N: float = 70.0
#: peak force of the hand, N (never commanded; the simulated actuator cannot exceed it)
PEAK_FORCE_N: float = 140.0
#: libfranka's default grasp tolerances, m
DEFAULT_EPSILON_M: float = 0.005
#: speed used when the calibration states none, m/s (a cautious grasp, half the limit)
DEFAULT_SPEED_MPS: float = 0.05
#: the fingers' closing axis in the TCP frame (the line between the two pads; measured on the
#: MuJoCo model, checked by tests/runtime/test_gripper.py)
CLOSING_AXIS_TCP: np.ndarray = np.array([0.0, 1.0, 0.0])
#: half the side of a (square) fingertip pad, centred on the TCP in its x-z plane, m
#: (the MuJoCo model's pads are 18 x 18 mm)
PAD_HALF_M: float = 0.009


class GripperGoal(NamedTuple):
    """One goal for the hand, as ``franka::Gripper::move`` or ``::grasp`` takes it.

    Attributes:
        action: ``"move"`` (to a width, with the hand's moving force) or ``"grasp"``
            (close until blocked, then squeeze with ``force_n``).
        width_m: target opening for ``move``; the expected object width for ``grasp``.
        speed_mps: opening-width speed, m/s (0 < speed <= :data:`MAX_SPEED_MPS`).
        force_n: grasp force, N (0 .. :data:`CONTINUOUS_FORCE_N`); unused by ``move``.
        epsilon_inner_m: how much narrower than ``width_m`` a grasp may end, m.
        epsilon_outer_m: how much wider than ``width_m`` a grasp may end, m.
    """

    action: Literal["move", "grasp"]
    width_m: float
    speed_mps: float
    force_n: float = 0.0
    epsilon_inner_m: float = DEFAULT_EPSILON_M
    epsilon_outer_m: float = DEFAULT_EPSILON_M

    def grasped(self, width_m: float) -> bool:
        """libfranka's ``is_grasped`` for a hand that stopped at ``width_m``."""
        lo, hi = self.width_m - self.epsilon_inner_m, self.width_m + self.epsilon_outer_m
        return self.action == "grasp" and lo <= width_m <= hi


def _speed(speed_mps: float) -> float:
    if not math.isfinite(speed_mps) or speed_mps <= 0:
        raise ValueError(f"gripper speed must be a positive number of m/s, got {speed_mps!r}")
    return min(float(speed_mps), MAX_SPEED_MPS)


def move(width_m: float, speed_mps: float) -> GripperGoal:
    """``franka::Gripper::move(width, speed)``: go to an opening, clipped to the hand's range."""
    return GripperGoal("move", min(max(float(width_m), 0.0), MAX_WIDTH_M), _speed(speed_mps))


def grasp(
    width_m: float,
    speed_mps: float,
    force_n: float,
    epsilon_inner_m: float = DEFAULT_EPSILON_M,
    epsilon_outer_m: float = DEFAULT_EPSILON_M,
) -> GripperGoal:
    """``franka::Gripper::grasp(width, speed, force, epsilon_inner, epsilon_outer)``."""
    if not math.isfinite(force_n) or force_n < 0:
        raise ValueError(f"grasp force must be >= 0 N, got {force_n!r}")
    return GripperGoal(
        "grasp",
        min(max(float(width_m), 0.0), MAX_WIDTH_M),
        _speed(speed_mps),
        min(float(force_n), CONTINUOUS_FORCE_N),
        max(0.0, float(epsilon_inner_m)),
        max(0.0, float(epsilon_outer_m)),
    )


def expected_grasp_width(obj: dict[str, Any], grasp_pose: dict[str, Any]) -> float | None:
    """The opening at which the pads meet ``obj`` when grasped at ``grasp_pose`` (the grasp's
    ``T_obj_tcp``): the extent of the object's primitive geometry along the closing axis.
    None for geometry without a closed-form extent (meshes): the caller then accepts any
    width, as franka_ros advises for an object of unknown width."""
    geom = obj.get("geometry") or {}
    R_obj_tcp = SE3.from_dict(grasp_pose).rotation
    axis_obj = R_obj_tcp @ CLOSING_AXIS_TCP
    kind = geom.get("type")
    if kind == "box":
        half = 0.5 * np.asarray(geom["size"], dtype=float)
        return float(2.0 * np.abs(axis_obj) @ half)
    if kind == "cylinder":
        # the extent of a cylinder (axis z) along a unit direction d: 2 r |d_xy| + h |d_z|
        r, h = float(geom["radius"]), float(geom["height"])
        return float(2.0 * r * np.linalg.norm(axis_obj[:2]) + h * abs(axis_obj[2]))
    if kind == "sphere":
        return float(2.0 * geom["radius"])
    if kind == "cloth":  # pinched: the pads gather the sheet and close on one layer
        return float(geom["thickness"])
    return None


#: a pinched cloth may gather up to this many layers between the pads (a fold or two)
CLOTH_MAX_LAYERS: int = 4


def grasp_goal_for(
    obj: dict[str, Any] | None,
    grasp_pose: dict[str, Any] | None,
    speed_mps: float,
    force_n: float,
    epsilon_m: float = DEFAULT_EPSILON_M,
) -> GripperGoal:
    """The grasp goal for closing on ``obj``: its expected width with ``epsilon_m`` either
    side, or any width (0 .. max, as for an unknown object) when it cannot be predicted."""
    width = expected_grasp_width(obj, grasp_pose) if obj and grasp_pose else None
    if width is None:
        return grasp(0.0, speed_mps, force_n, 0.0, MAX_WIDTH_M)
    if (obj or {}).get("geometry", {}).get("type") == "cloth":  # squeezed to half, or folded
        return grasp(width, speed_mps, force_n, width / 2, (CLOTH_MAX_LAYERS - 1) * width)
    return grasp(width, speed_mps, force_n, epsilon_m, epsilon_m)
