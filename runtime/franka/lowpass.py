"""libfranka's first-order low-pass filter on commands, ported (``src/lowpass_filter.cpp``,
``include/franka/lowpass_filter.h``, libfranka 0.21 / commit 155ddac).

``Robot::control`` filters every command at ``cutoff_frequency`` (default
``kDefaultCutoffFrequency`` = 100 Hz) against the robot's record of the previous one
(``O_T_EE_c``, ``tau_J_d``; ``src/control_loop.cpp``, ``convertMotion`` /
``spinControl``), then rate-limits it. pylibfranka's ``readOnce``/``writeOnce`` applies
neither, so the backend does both, in the same order, on both inner loops.

The Cartesian filter interpolates the translation linearly and the orientation by
spherical linear interpolation (Eigen's ``Quaterniond::slerp``, which takes the shorter
arc), with the same gain ``dt / (dt + 1 / (2 pi f_c))``.
"""

from __future__ import annotations

import math

import numpy as np

#: include/franka/lowpass_filter.h
MAX_CUTOFF_FREQUENCY = 1000.0
DEFAULT_CUTOFF_FREQUENCY = 100.0


def _check(sample_time: float, cutoff_frequency: float, what: str) -> None:
    if sample_time < 0 or not math.isfinite(sample_time):
        raise ValueError(f"{what}: sample_time is negative, infinite or NaN.")
    if cutoff_frequency <= 0 or not math.isfinite(cutoff_frequency):
        raise ValueError(f"{what}: cutoff_frequency is zero, negative, infinite or NaN.")


def gain(sample_time: float, cutoff_frequency: float) -> float:
    return sample_time / (sample_time + (1.0 / (2.0 * math.pi * cutoff_frequency)))


def lowpass_filter(
    sample_time: float, y: np.ndarray, y_last: np.ndarray, cutoff_frequency: float
) -> np.ndarray:
    """``franka::lowpassFilter``, element-wise on arrays (joint torques)."""
    _check(sample_time, cutoff_frequency, "lowpass-filter")
    y, y_last = np.asarray(y, dtype=float), np.asarray(y_last, dtype=float)
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(y_last))):
        raise ValueError(
            "lowpass-filter: current or past input value of the signal to be filtered is "
            "infinite or NaN."
        )
    g = gain(sample_time, cutoff_frequency)
    return g * y + (1 - g) * y_last


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Eigen's algorithm)."""
    t = float(np.trace(R))
    if t > 0.0:
        s = math.sqrt(t + 1.0)
        w = 0.5 * s
        s = 0.5 / s
        return np.array(
            [w, (R[2, 1] - R[1, 2]) * s, (R[0, 2] - R[2, 0]) * s, (R[1, 0] - R[0, 1]) * s]
        )
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
    q = np.zeros(4)
    q[1 + i] = 0.5 * s
    s = 0.5 / s
    q[0] = (R[k, j] - R[j, k]) * s
    q[1 + j] = (R[j, i] + R[i, j]) * s
    q[1 + k] = (R[k, i] + R[i, k]) * s
    return q


def _rotation(A: np.ndarray) -> np.ndarray:
    """``Eigen::Transform::rotation()``: the rotation of the polar decomposition of the
    linear part (``computeRotationScaling``: ``U diag(1, 1, det(U V^T)) V^T``), which
    re-orthonormalises a matrix that has drifted (a pose streamed as float32, say)."""
    U, _, Vt = np.linalg.svd(A)
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt)) or 1.0
    return U @ D @ Vt


def _slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """``Eigen::QuaternionBase::slerp`` (``q0.slerp(t, q1)``)."""
    one = 1.0 - float(np.finfo(float).eps)
    d = float(q0 @ q1)
    ad = abs(d)
    if ad >= one:
        s0, s1 = 1.0 - t, t
    else:
        th = math.acos(ad)
        sth = math.sin(th)
        s0 = math.sin((1.0 - t) * th) / sth
        s1 = math.sin(t * th) / sth
    if d < 0.0:
        s1 = -s1
    return s0 * q0 + s1 * q1


def _rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def cartesian_lowpass_filter(
    sample_time: float, y: np.ndarray, y_last: np.ndarray, cutoff_frequency: float
) -> np.ndarray:
    """``franka::cartesianLowpassFilter`` on 4x4 poses (row-major here; libfranka's arrays
    are column-major, the matrices the same)."""
    _check(sample_time, cutoff_frequency, "Cartesian lowpass-filter")
    y, y_last = np.asarray(y, dtype=float), np.asarray(y_last, dtype=float)
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(y_last))):
        raise ValueError(
            "Cartesian lowpass-filter: current or past input value of the signal to be "
            "filtered is infinite or NaN."
        )
    g = gain(sample_time, cutoff_frequency)
    out = np.array(y, dtype=float)
    out[:3, 3] = g * y[:3, 3] + (1.0 - g) * y_last[:3, 3]
    q_last, q = _quat(_rotation(y_last[:3, :3])), _quat(_rotation(y[:3, :3]))
    out[:3, :3] = _rot(_slerp(q_last, q, g))
    return out
