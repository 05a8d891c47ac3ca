"""Evaluation of a stored nominal motion ``T_I_traj(t)``: the samples a plan carries.

A plan's motion is samples ``(t_k, p_k, q_k)`` in the stage's task frame ``I``; between
samples the pose is

    p(t) = p_k + s (p_{k+1} - p_k),   q(t) = slerp(q_k, q_{k+1}, s),
    s = (t - t_k) / (t_{k+1} - t_k),  t_k <= t <= t_{k+1}.

The compiler chooses the samples (``costream_compiler.motion.trajectory.Motion.resample``)
so that this interpolation stays within a tolerance of the continuous motion; the runtime
evaluates it every control tick with :class:`SampledTrajectory`. Both use this one class.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

from costream_plan.quat import qslerp, sign_continuous, spatial_angular_velocity
from costream_plan.se3 import SE3


class SampledTrajectory:
    """Fast piecewise linear + slerp interpolation of stored samples.

    Args:
        times_s: Strictly increasing sample times ``(N,)`` (N >= 1).
        pos: Positions ``(N, 3)`` in metres.
        quat_wxyz: Unit quaternions ``(N, 4)`` (renormalised, signs made continuous).

    ``sample(t)`` clamps ``t`` to ``[times_s[0], times_s[-1]]``.
    """

    __slots__ = (
        "_a_coef",
        "_dp",
        "_inv_dt",
        "_k",
        "_n",
        "_pos",
        "_quat",
        "_theta",
        "_times",
        "_times_list",
        "_v",
        "_w",
    )

    def __init__(
        self,
        times_s: Sequence[float] | np.ndarray,
        pos: Sequence[Sequence[float]] | np.ndarray,
        quat_wxyz: Sequence[Sequence[float]] | np.ndarray,
    ) -> None:
        t = np.asarray(times_s, dtype=float).reshape(-1)
        p = np.asarray(pos, dtype=float)
        q = np.asarray(quat_wxyz, dtype=float)
        n = len(t)
        if n < 1 or p.shape != (n, 3) or q.shape != (n, 4):
            raise ValueError(
                f"expected times (N,), pos (N, 3), quat_wxyz (N, 4); got {t.shape}, "
                f"{p.shape}, {q.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise ValueError("trajectory samples contain NaN or inf")
        if n > 1 and np.any(np.diff(t) <= 0.0):
            k = int(np.argmax(np.diff(t) <= 0.0))
            raise ValueError(f"sample times must increase strictly (t[{k + 1}] <= t[{k}])")
        norms = np.linalg.norm(q, axis=1)
        if np.any(norms < 1e-9):
            raise ValueError("trajectory contains a zero quaternion")
        q = sign_continuous(q / norms[:, None])
        self._times = t
        self._times_list = t.tolist()
        self._pos = p
        self._quat = q
        self._n = n
        self._k = 0
        if n > 1:
            dt = np.diff(t)
            self._inv_dt = (1.0 / dt).tolist()
            self._dp = np.diff(p, axis=0)
            d = np.clip(np.sum(q[:-1] * q[1:], axis=1), -1.0, 1.0)
            theta = np.arccos(d)
            self._theta = theta.tolist()
            sin_th = np.sin(theta)
            self._a_coef = np.where(sin_th > 1e-9, 1.0 / np.where(sin_th > 1e-9, sin_th, 1), 0)
            self._v = self._dp / dt[:, None]
            self._w = spatial_angular_velocity(q, 1.0) / dt[:, None]
        else:
            self._inv_dt, self._theta = [], []
            self._dp = self._v = self._w = np.zeros((0, 3))
            self._a_coef = np.zeros(0)

    # ---- read-only views ---------------------------------------------------------
    @property
    def times_s(self) -> np.ndarray:
        return self._times

    @property
    def pos(self) -> np.ndarray:
        return self._pos

    @property
    def quat_wxyz(self) -> np.ndarray:
        return self._quat

    @property
    def duration_s(self) -> float:
        return float(self._times[-1] - self._times[0])

    def __len__(self) -> int:
        return self._n

    def segment_arrays(self) -> dict[str, np.ndarray]:
        """What :meth:`sample` and :meth:`velocity` evaluate, as arrays (for a compiled
        evaluator): ``times (n,)``, ``pos (n, 3)``, ``quat (n, 4)`` and per segment
        ``inv_dt``, ``dp (·, 3)``, ``theta`` (slerp angle), ``a_coef`` (1 / sin theta, 0 when
        tiny), ``v (·, 3)``, ``w (·, 3)``."""
        return {
            "times": self._times,
            "pos": self._pos,
            "quat": self._quat,
            "inv_dt": np.asarray(self._inv_dt, dtype=float),
            "dp": self._dp,
            "theta": np.asarray(self._theta, dtype=float),
            "a_coef": self._a_coef,
            "v": self._v,
            "w": self._w,
        }

    # ---- evaluation --------------------------------------------------------------
    def _segment(self, t: float) -> int:
        """Index k of the segment ``[t_k, t_{k+1}]`` holding ``t`` (already clamped)."""
        tl = self._times_list
        k = self._k
        if tl[k] <= t <= tl[k + 1]:
            return k
        if k + 2 < self._n and tl[k + 1] <= t <= tl[k + 2]:
            self._k = k + 1
            return k + 1
        k = min(max(bisect.bisect_right(tl, t) - 1, 0), self._n - 2)
        self._k = k
        return k

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position ``(3,)`` and quaternion ``wxyz`` ``(4,)`` at time ``t_s`` (clamped)."""
        tl = self._times_list
        if self._n == 1 or t_s <= tl[0]:
            return self._pos[0].copy(), self._quat[0].copy()
        if t_s >= tl[-1]:
            return self._pos[-1].copy(), self._quat[-1].copy()
        k = self._segment(t_s)
        s = (t_s - tl[k]) * self._inv_dt[k]
        p = self._pos[k] + s * self._dp[k]
        th = self._theta[k]
        if th < 1e-6:
            q = (1.0 - s) * self._quat[k] + s * self._quat[k + 1]
            q /= math.sqrt(float(q @ q))
        else:
            c = self._a_coef[k]
            q = (math.sin((1.0 - s) * th) * c) * self._quat[k] + (
                math.sin(s * th) * c
            ) * self._quat[k + 1]
        return p, q

    def sample_se3(self, t_s: float) -> SE3:
        """Pose at time ``t_s`` as an :class:`SE3`."""
        p, q = self.sample(t_s)
        return SE3.from_pos_quat(p, q)

    def velocity(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Piecewise-constant linear (m/s) and angular (rad/s, in I) velocity at ``t_s``."""
        tl = self._times_list
        if self._n == 1 or t_s < tl[0] or t_s > tl[-1]:
            return np.zeros(3), np.zeros(3)
        k = self._segment(min(t_s, tl[-1]))
        return self._v[k].copy(), self._w[k].copy()

    def sample_many(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`sample`: positions ``(M, 3)`` and quaternions ``(M, 4)``."""
        t = np.clip(np.asarray(t_s, dtype=float).reshape(-1), self._times[0], self._times[-1])
        if self._n == 1:
            return np.tile(self._pos[0], (len(t), 1)), np.tile(self._quat[0], (len(t), 1))
        k = np.clip(np.searchsorted(self._times, t, side="right") - 1, 0, self._n - 2)
        s = (t - self._times[k]) / (self._times[k + 1] - self._times[k])
        p = self._pos[k] + s[:, None] * self._dp[k]
        q = qslerp(self._quat[k], self._quat[k + 1], s)
        return p, q
