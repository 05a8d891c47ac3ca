"""Forward kinematics of the Franka Panda from its modified-DH (Craig) table, pure numpy.

Modified DH (Craig): the transform from link frame ``i-1`` to link frame ``i`` is

    T_{i-1,i} = RotX(alpha_{i-1}) · TransX(a_{i-1}) · RotZ(q_i) · TransZ(d_i),

so ``T_base_flange = T_01 · T_12 · ... · T_67 · TransZ(d_flange)``. Franka's published table
(DESIGN §5) is in the platform calibration (``profiles/platforms/franka_panda.yaml``,
``hardware.dh_*``). The Franka Hand is mounted at the flange rotated ``hand_yaw_rad`` (-45°)
about the flange z axis, and the tool centre point (TCP) lies ``tcp_offset_m`` (0.1034 m)
further along that z axis, so

    T_base_tcp = T_base_flange · RotZ(hand_yaw_rad) · TransZ(tcp_offset_m).

``tests/runtime/test_robot_model.py`` checks that the calibration agrees with the MJCF model
the simulator and the runtime's Pinocchio model use.

This module deliberately imports neither MuJoCo nor Pinocchio: the compiler uses it to compute
the robot's start pose from ``robot.q`` and must stay light.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from costream_plan.se3 import SE3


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


def calibrated_tcp_pose(q: Sequence[float] | np.ndarray, cal: Any) -> SE3:
    """TCP pose ``T_base_tcp`` from the platform calibration's kinematic parameters.

    Args:
        q: the arm's joint angles in rad.
        cal: a :class:`costream_compiler.profiles.Calibration`; its ``hardware`` gives the
            modified-DH table (``dh_a_m``, ``dh_d_m``, ``dh_alpha_rad``, ``flange_d_m``), the
            hand's yaw on the flange (``hand_yaw_rad``) and the TCP offset (``tcp_offset_m``).

    Returns:
        The TCP pose in the robot base frame (x/y as Franka's EE frame, z out of the hand).
    """
    hw = cal.hardware
    T_base_flange = dh_forward(q, hw.dh_a_m, hw.dh_d_m, hw.dh_alpha_rad, hw.flange_d_m)
    c, s = np.cos(hw.hand_yaw_rad), np.sin(hw.hand_yaw_rad)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return T_base_flange @ SE3(R, [0.0, 0.0, hw.tcp_offset_m])
