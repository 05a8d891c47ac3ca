"""Vectorised unit-quaternion helpers (``wxyz``, arrays of shape ``(..., 4)``).

The batch forms of :mod:`costream_plan.se3`'s rotations, for evaluating and sampling
thousands of poses without creating Python objects (the scalar SE(3) type lives there).

Conventions: ``qmul(a, b)`` is the Hamilton product (rotation ``a`` then body rotation
``b``, i.e. ``R(a) R(b)``); ``qlog(q)`` is the rotation vector ``w`` with
``qexp(w) = ±q`` and ``|w| <= π``.
"""

from __future__ import annotations

import numpy as np


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` (broadcasting)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def qexp(w: np.ndarray) -> np.ndarray:
    """Unit quaternion of rotation vector(s) ``w`` (shape ``(..., 3)``)."""
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w, axis=-1, keepdims=True)
    half = 0.5 * th
    # sin(th/2)/th with its Taylor series near 0.
    k = np.where(th > 1e-8, np.sin(half) / np.where(th > 1e-8, th, 1.0), 0.5 - th**2 / 48.0)
    return np.concatenate([np.cos(half), k * w], axis=-1)


def qlog(q: np.ndarray) -> np.ndarray:
    """Rotation vector(s) of unit quaternion(s), shortest (``|w| <= π``)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    th = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, th / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * v


def qangle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions ``a`` and ``b`` (broadcasting)."""
    d = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    rel = qmul(qconj(a), b)
    return 2.0 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), d)


def qrotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector(s) ``v`` (``(..., 3)``) by unit quaternion(s) ``q``."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u = q[..., 1:]
    w = q[..., :1]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def qslerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation ``q0 → q1`` at fractions ``s`` (shortest arc).

    ``q0``, ``q1`` have shape ``(M, 4)`` (or broadcast), ``s`` shape ``(M,)``.
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    s = np.asarray(s, dtype=float)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0.0, -q1, q1)
    d = np.clip(np.abs(d), -1.0, 1.0)
    th = np.arccos(d)
    sin_th = np.sin(th)
    small = sin_th < 1e-9
    safe = np.where(small, 1.0, sin_th)
    a = np.where(small, 1.0 - s, np.sin((1.0 - s) * th) / safe)
    b = np.where(small, s, np.sin(s * th) / safe)
    q = a * q0 + b * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def sign_continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions have a non-negative dot product."""
    q = np.array(q, dtype=float)
    if len(q) < 2:
        return q
    flips = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0.0, -1.0, 1.0)
    signs = np.concatenate([[1.0], np.cumprod(flips)])
    return q * signs[:, None]


def spatial_angular_velocity(q: np.ndarray, dt: float) -> np.ndarray:
    """Angular velocity (in the fixed frame) between consecutive samples, shape ``(M-1, 3)``.

    ``ω_k = R_k log(R_kᵀ R_{k+1}) / dt`` (the body increment rotated into the fixed frame).
    """
    rel = qmul(qconj(q[:-1]), q[1:])
    return qrotate(q[:-1], qlog(rel)) / dt
