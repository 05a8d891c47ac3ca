"""SE(3) rigid transforms as an immutable value type.

Convention (DESIGN §4): ``T_a_b`` is the pose of frame ``b`` in frame ``a``, so
``p_a = T_a_b @ p_b`` and ``T_a_c = T_a_b @ T_b_c``.

Parameter layout, stated once:

* rotation: unit quaternion ``wxyz`` (as MuJoCo; Eigen/Pinocchio use ``xyzw`` and are
  converted only at that boundary), also available as a 3x3 matrix;
* translation: ``[x, y, z]`` in metres;
* twist (the tangent vector used by :meth:`SE3.exp` / :meth:`SE3.log`):
  ``[vx, vy, vz, wx, wy, wz]`` — linear part first, as Pinocchio's ``Motion``.

``exp`` is the group exponential ``exp([v, w]^) = [[R, V v], [0, 1]]`` with
``R = exp([w]x)`` (Rodrigues) and ``V = I + (1 - cos θ)/θ² [w]x + (θ - sin θ)/θ³ [w]x²``.
``log`` is its inverse on rotations of angle below π.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import overload

import numpy as np

_EPS = 1e-9


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def quat_wxyz_to_matrix(q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``[w, x, y, z]`` (not renormalised)."""
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` with ``w >= 0`` of a rotation matrix (Shepperd)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array(
            [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array(
            [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
        )
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array(
            [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
        )
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array(
            [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
        )
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (fixed-axis XYZ, angles in radians)."""
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def so3_exp(w: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix ``exp([w]x)`` (Rodrigues)."""
    x, y, z = float(w[0]), float(w[1]), float(w[2])
    th2 = x * x + y * y + z * z
    if th2 < 1e-16:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    # R = I + a K + b K^2, written out (this runs several times per 1 kHz control tick)
    return np.array(
        [
            [1.0 - b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z],
            [a * z + b * x * y, 1.0 - b * (x * x + z * z), -a * x + b * y * z],
            [-a * y + b * x * z, a * x + b * y * z, 1.0 - b * (x * x + y * y)],
        ]
    )


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``w`` with ``exp([w]x) = R`` and ``|w| <= π``."""
    R = np.asarray(R, dtype=float)
    r = R.tolist()
    cos_th = min(1.0, max(-1.0, (r[0][0] + r[1][1] + r[2][2] - 1.0) * 0.5))
    th = math.acos(cos_th)
    vx, vy, vz = r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]
    if th < 1e-6:
        return np.array([0.5 * vx, 0.5 * vy, 0.5 * vz])
    if np.pi - th >= 1e-4:
        k = th / (2.0 * math.sin(th))
        return np.array([k * vx, k * vy, k * vz])
    vee = np.array([vx, vy, vz])
    if np.pi - th < 1e-4:
        # Near π the antisymmetric part vanishes: take the axis from the symmetric part.
        B = 0.5 * (R + np.eye(3))
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        i = int(np.argmax(axis))
        axis = B[i] / max(axis[i], _EPS)
        axis /= np.linalg.norm(axis)
        if axis @ vee < 0:
            axis = -axis
        return th * axis
    return th / (2.0 * math.sin(th)) * vee  # pragma: no cover - handled above


def _V(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = _skew(w)
    if th < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + (1.0 - np.cos(th)) / th**2 * K + (th - np.sin(th)) / th**3 * K @ K


def _V_inv(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = _skew(w)
    if th < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 12.0
    half = 0.5 * th
    return np.eye(3) - 0.5 * K + (1.0 - half * np.cos(half) / np.sin(half)) / th**2 * K @ K


class SE3:
    """An immutable rigid transform ``T_a_b`` (rotation matrix + translation).

    Construct with the classmethods (:meth:`identity`, :meth:`from_pos_quat`,
    :meth:`from_rpy_deg`, :meth:`from_matrix`, :meth:`exp`, :meth:`from_translation`).
    ``T @ U`` composes, ``T @ p`` transforms a point (shape ``(3,)``) or points
    (shape ``(N, 3)``).
    """

    __slots__ = ("_R", "_t")

    def __init__(self, rotation: np.ndarray, translation: np.ndarray) -> None:
        R = np.array(rotation, dtype=float).reshape(3, 3)
        t = np.array(translation, dtype=float).reshape(3)
        R.flags.writeable = False
        t.flags.writeable = False
        object.__setattr__(self, "_R", R)
        object.__setattr__(self, "_t", t)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("SE3 is immutable")

    def __reduce__(self) -> tuple:
        """Pickle as its rotation and translation (e.g. to a worker process)."""
        return (SE3, (self._R, self._t))

    @classmethod
    def _fast(cls, R: np.ndarray, t: np.ndarray) -> SE3:
        """Wrap freshly computed arrays without copying (internal; hot control path)."""
        self = object.__new__(cls)
        R.flags.writeable = False
        t.flags.writeable = False
        object.__setattr__(self, "_R", R)
        object.__setattr__(self, "_t", t)
        return self

    # ---- constructors -------------------------------------------------------------
    @classmethod
    def identity(cls) -> SE3:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_pos_quat(
        cls, pos: Sequence[float] | np.ndarray, quat_wxyz: Sequence[float] | np.ndarray
    ) -> SE3:
        q = np.asarray(quat_wxyz, dtype=float)
        n = float(np.linalg.norm(q))
        if not np.isfinite(n) or n < _EPS:
            raise ValueError("quaternion has zero or non-finite norm")
        return cls(quat_wxyz_to_matrix(q / n), np.asarray(pos, dtype=float))

    @classmethod
    def from_rpy_deg(
        cls, pos: Sequence[float] | np.ndarray, rpy_deg: Sequence[float] | np.ndarray
    ) -> SE3:
        r, p, y = np.deg2rad(np.asarray(rpy_deg, dtype=float))
        return cls(rpy_to_matrix(r, p, y), np.asarray(pos, dtype=float))

    @classmethod
    def from_matrix(cls, T: np.ndarray) -> SE3:
        T = np.asarray(T, dtype=float)
        return cls(T[:3, :3], T[:3, 3])

    @classmethod
    def from_translation(cls, xyz: Sequence[float] | np.ndarray) -> SE3:
        return cls(np.eye(3), np.asarray(xyz, dtype=float))

    @classmethod
    def from_rotation(cls, R: np.ndarray) -> SE3:
        return cls(R, np.zeros(3))

    @classmethod
    def exp(cls, twist: Sequence[float] | np.ndarray) -> SE3:
        """Group exponential of ``[vx, vy, vz, wx, wy, wz]``."""
        xi = np.asarray(twist, dtype=float).reshape(6)
        return cls._fast(so3_exp(xi[3:]), _V(xi[3:]) @ xi[:3])

    # ---- accessors ----------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation matrix (read-only view)."""
        return self._R

    @property
    def translation(self) -> np.ndarray:
        """Translation in metres (read-only view)."""
        return self._t

    @property
    def quat_wxyz(self) -> np.ndarray:
        return matrix_to_quat_wxyz(self._R)

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self._R
        T[:3, 3] = self._t
        return T

    # ---- group operations ---------------------------------------------------------
    def inverse(self) -> SE3:
        Rt = self._R.T.copy()
        return SE3._fast(Rt, -(Rt @ self._t))

    def log(self) -> np.ndarray:
        """Twist ``[v, w]`` with ``SE3.exp(T.log()) == T``."""
        w = so3_log(self._R)
        return np.concatenate([_V_inv(w) @ self._t, w])

    @overload
    def __matmul__(self, other: SE3) -> SE3: ...
    @overload
    def __matmul__(self, other: np.ndarray) -> np.ndarray: ...
    def __matmul__(self, other):  # type: ignore[no-untyped-def]
        if isinstance(other, SE3):
            return SE3._fast(self._R @ other._R, self._R @ other._t + self._t)
        p = np.asarray(other, dtype=float)
        if p.shape == (3,):
            return self._R @ p + self._t
        if p.ndim == 2 and p.shape[1] == 3:
            return p @ self._R.T + self._t
        raise ValueError(f"SE3 @ expects an SE3, a (3,) point or (N, 3) points, got {p.shape}")

    def adjoint(self) -> np.ndarray:
        """6x6 adjoint for twists ``[v, w]``: ``xi_a = Ad(T_a_b) xi_b``."""
        A = np.zeros((6, 6))
        A[:3, :3] = self._R
        A[3:, 3:] = self._R
        A[:3, 3:] = _skew(self._t) @ self._R
        return A

    def interpolate(self, other: SE3, s: float) -> SE3:
        """Pose a fraction ``s`` from ``self`` to ``other``: slerp rotation, linear translation.

        ``s = 0`` gives ``self`` and ``s = 1`` gives ``other`` exactly.
        """
        if s <= 0.0:
            return self
        if s >= 1.0:
            return other
        dR = self._R.T @ other._R
        R = self._R @ so3_exp(s * so3_log(dR))
        return SE3(R, (1.0 - s) * self._t + s * other._t)

    # ---- comparisons / display ----------------------------------------------------
    def distance(self, other: SE3) -> tuple[float, float]:
        """``(translation error in m, rotation error in rad)`` between two poses."""
        dt = float(np.linalg.norm(self._t - other._t))
        dr = float(np.linalg.norm(so3_log(self._R.T @ other._R)))
        return dt, dr

    def allclose(self, other: SE3, atol: float = 1e-9) -> bool:
        return bool(np.allclose(self._R, other._R, atol=atol)) and bool(
            np.allclose(self._t, other._t, atol=atol)
        )

    def as_dict(self, ndigits: int = 12) -> dict[str, list[float]]:
        """JSON form used in plans: ``{"pos": [...], "quat_wxyz": [...]}`` (rounded)."""
        q = self.quat_wxyz
        return {
            "pos": [_round(v, ndigits) for v in self._t],
            "quat_wxyz": [_round(v, ndigits) for v in q],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Sequence[float]]) -> SE3:
        return cls.from_pos_quat(d["pos"], d["quat_wxyz"])

    def __repr__(self) -> str:
        q = self.quat_wxyz
        return (
            f"SE3(pos=[{self._t[0]:.6f}, {self._t[1]:.6f}, {self._t[2]:.6f}], "
            f"quat_wxyz=[{q[0]:.6f}, {q[1]:.6f}, {q[2]:.6f}, {q[3]:.6f}])"
        )


def _round(v: float, ndigits: int) -> float:
    r = round(float(v), ndigits)
    return 0.0 if r == 0.0 else r  # no "-0.0" in canonical JSON
