"""Forward kinematics of the Franka Panda from its modified-DH (Craig) table, pure numpy.

Modified DH (Craig): the transform from link frame ``i-1`` to link frame ``i`` is

    T_{i-1,i} = RotX(alpha_{i-1}) · TransX(a_{i-1}) · RotZ(q_i) · TransZ(d_i),

so ``T_base_flange = T_01 · T_12 · ... · T_67 · TransZ(d_flange)``. Franka's published table
(DESIGN §5) is :data:`PANDA_DH`. The Franka Hand is mounted at the flange rotated -45° about
the flange z axis, and the tool centre point (TCP) lies ``tcp_offset_m`` = 0.1034 m further
along that z axis, so

    T_base_tcp = T_base_flange · RotZ(-π/4) · TransZ(tcp_offset_m).

This module deliberately imports neither MuJoCo nor Pinocchio: the compiler uses it to compute
the robot's start pose from ``robot.q`` and must stay light.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from costream_plan.se3 import SE3

PANDA_DH: dict[str, tuple[float, ...] | float] = {
    "a": (0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088),
    "d": (0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0),
    "alpha": (0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2),
    "flange_d": 0.107,
}
"""Franka Panda (FER) modified-DH table: ``a_{i-1}`` and ``d_i`` in m, ``alpha_{i-1}`` in rad."""

PANDA_HAND_YAW_RAD: float = -np.pi / 4
"""Rotation of the Franka Hand about the flange z axis."""

PANDA_TCP_OFFSET_M: float = 0.1034
"""Distance from the flange to the TCP along the flange (and hand) z axis."""


def _dh_link(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    ca, sa = np.cos(alpha), np.sin(alpha)
    ct, st = np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_forward(
    q: Sequence[float] | np.ndarray,
    a: Sequence[float],
    d: Sequence[float],
    alpha: Sequence[float],
    flange_d: float,
) -> SE3:
    """Flange pose ``T_base_flange`` of a serial arm given by a modified-DH table.

    Args:
        q: joint angles in rad, one per row of the table.
        a: link lengths ``a_{i-1}`` in m.
        d: link offsets ``d_i`` in m.
        alpha: link twists ``alpha_{i-1}`` in rad.
        flange_d: offset of the flange along the last joint's z axis, in m.

    Returns:
        The flange pose in the base frame.

    Raises:
        ValueError: if the lengths of ``q``, ``a``, ``d`` and ``alpha`` differ.
    """
    q = np.asarray(q, dtype=float).reshape(-1)
    n = len(q)
    if not (len(a) == len(d) == len(alpha) == n):
        raise ValueError(
            f"DH table and q must have the same length: len(q)={n}, len(a)={len(a)}, "
            f"len(d)={len(d)}, len(alpha)={len(alpha)}"
        )
    T = np.eye(4)
    for i in range(n):
        T = T @ _dh_link(float(a[i]), float(d[i]), float(alpha[i]), float(q[i]))
    T_flange = np.eye(4)
    T_flange[2, 3] = float(flange_d)
    return SE3.from_matrix(T @ T_flange)


def panda_tcp_pose(
    q: Sequence[float] | np.ndarray,
    dh: Mapping[str, Any] | None = None,
    tcp_offset_m: float = PANDA_TCP_OFFSET_M,
) -> SE3:
    """TCP pose ``T_base_tcp`` of the Panda with the Franka Hand.

    Args:
        q: the seven arm joint angles in rad.
        dh: a DH table like :data:`PANDA_DH` (keys ``a``, ``d``, ``alpha``, ``flange_d``);
            defaults to the Panda's.
        tcp_offset_m: TCP distance beyond the flange along its z axis, in m.

    Returns:
        The TCP pose in the robot base frame (x/y as Franka's EE frame, z out of the hand).
    """
    table = PANDA_DH if dh is None else dh
    flange_d_m = float(np.asarray(table["flange_d"], dtype=float).reshape(-1)[0])
    T_base_flange = dh_forward(q, table["a"], table["d"], table["alpha"], flange_d_m)
    c, s = np.cos(PANDA_HAND_YAW_RAD), np.sin(PANDA_HAND_YAW_RAD)
    T_flange_tcp = SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), [0, 0, tcp_offset_m])
    return T_base_flange @ T_flange_tcp
