"""Small writers for generated task and scene files: numbers rounded to what a person would
write (0.1 µm, 1e-6 of a quaternion), poses and objects as YAML flow mappings."""

from __future__ import annotations

import math

import numpy as np

from costream_plan.se3 import SE3


def num(x: float, digits: int = 7) -> str:
    """``x`` rounded to ``digits`` decimals, without a trailing ``.0`` noise or ``-0``."""
    v = round(float(x), digits)
    if v == 0.0:
        v = 0.0
    s = f"{v:.{digits}f}".rstrip("0").rstrip(".")
    return s if s not in ("", "-") else "0"


def vec(xs: list[float] | np.ndarray, digits: int = 7) -> str:
    return "[" + ", ".join(num(x, digits) for x in xs) + "]"


def quat_of(T: SE3) -> list[float]:
    """``T``'s rotation as a unit quaternion [w, x, y, z], w >= 0, rounded to 1e-7."""
    q = np.asarray(T.quat_wxyz, dtype=float)
    if q[0] < 0 or (q[0] == 0 and next(v for v in q if v != 0) < 0):
        q = -q
    q = q / np.linalg.norm(q)
    return [round(float(v), 7) for v in q]


def pose(T: SE3) -> str:
    return f"{{pos: {vec(T.translation)}, quat_wxyz: {vec(quat_of(T))}}}"


def rot_z(deg: float) -> SE3:
    return SE3.from_rpy_deg([0.0, 0.0, 0.0], [0.0, 0.0, deg])


def rot_y(deg: float) -> SE3:
    return SE3.from_rpy_deg([0.0, 0.0, 0.0], [0.0, deg, 0.0])


#: the frame turned half a turn about its x: z points the other way (into a face, out of a tip)
FLIP_X = SE3.from_pos_quat([0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0])


def facing_base_deg(x: float, y: float) -> float:
    """The yaw (deg) of a frame at (x, y) whose x axis points away from the robot base."""
    return math.degrees(math.atan2(y, x))


def lowest_centre_height(T_rot: SE3, size: list[float]) -> float:
    """The height of a box's centre (turned by ``T_rot``) standing on its lowest corner."""
    R = T_rot.rotation
    return float(sum(abs(R[2, i]) * size[i] / 2.0 for i in range(3)))


ROBOT_HOME = (
    "robot:\n"
    "  q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]\n"
    "  gripper_width: {width}\n"
    "  held_object: null\n"
)
