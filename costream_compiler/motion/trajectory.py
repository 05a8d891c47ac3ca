"""Nominal motion ``T_I_traj(t)`` in the task frame: continuous pieces and stored samples.

A :class:`Motion` is a sequence of :class:`Piece` s, each a vectorised function of local
time ``τ ∈ [0, duration_s]`` returning TCP positions (m) and orientations (``wxyz``) in
the stage's task frame ``I``. Consecutive pieces must meet at the same pose (checked).

What the compiler freezes into a plan is not the function but samples
``(t_k, p_k, q_k)`` chosen by :meth:`Motion.resample` so that the runtime's interpolation

    p(t) = p_k + s (p_{k+1} - p_k),   q(t) = slerp(q_k, q_{k+1}, s),
    s = (t - t_k) / (t_{k+1} - t_k),  t_k <= t <= t_{k+1},

differs from the continuous motion by less than ``max_interp_error_m`` in position and
``max_interp_error_rad`` in rotation. Samples are placed by equidistributing the
interpolation error (``|ẍ| h² / 8``), then checked and bisected on a dense evaluation
grid (≤ 1 ms spacing, piece boundaries always kept); since the motions here have bounded
acceleration, the error between grid points is below ``a_max · dt² / 8`` (≈ 1e-7 m for
1 m/s² and 1 ms) on top of the tolerance.

:class:`SampledTrajectory` is the fast evaluator of those samples (the same formula the
runtime applies every 1 ms tick): O(1) amortised lookup for increasing times (cached
segment index, ``bisect`` otherwise), per-segment slerp constants precomputed.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from costream_plan.quat import qslerp, sign_continuous, spatial_angular_velocity
from costream_plan.se3 import SE3
from costream_plan.trajectory import SampledTrajectory

PoseFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""Vectorised pose function: local times ``(M,)`` -> positions ``(M, 3)``, quats ``(M, 4)``."""

GRID_DT_S = 1e-3
"""Spacing of the dense evaluation grid (the runtime's control period)."""
_MAX_GRID_POINTS_PER_PIECE = 20000
_JOIN_TOL_M = 1e-7
_JOIN_TOL_RAD = 1e-6


@dataclass(frozen=True, eq=False)
class Piece:
    """One continuous piece of motion on local time ``[0, duration_s]``.

    Attributes:
        duration_s: Length of the piece in seconds (>= 0).
        evaluate: Vectorised pose function of local time (clamped by the caller).
        label: What the piece does (``"approach"``, ``"hold"``, ...), for reports.
        grid_s: Optional local times at which linear interpolation is exact (e.g. the
            two ends of a hold, or the frames of a sampled motion); when given, the
            adaptive sampler evaluates only there instead of on the dense grid.
        keep_grid: Keep every ``grid_s`` time as a stored sample (for motions that are
            samples already, so a plan round-trips unchanged).
    """

    duration_s: float
    evaluate: PoseFn
    label: str = ""
    grid_s: np.ndarray | None = None
    keep_grid: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s >= 0.0):
            raise ValueError(f"piece duration must be finite and >= 0, got {self.duration_s}")

    def pose(self, tau_s: float) -> SE3:
        """Pose at local time ``tau_s`` (clamped to the piece)."""
        tau = min(max(float(tau_s), 0.0), self.duration_s)
        p, q = self.evaluate(np.array([tau]))
        return SE3.from_pos_quat(p[0], q[0])

    def grid(self) -> np.ndarray:
        """Local times of the dense evaluation grid (ends included)."""
        if self.grid_s is not None:
            return np.asarray(self.grid_s, dtype=float)
        if self.duration_s == 0.0:
            return np.zeros(1)
        n = math.ceil(self.duration_s / GRID_DT_S)
        n = max(2, min(n, _MAX_GRID_POINTS_PER_PIECE)) + 1
        return np.linspace(0.0, self.duration_s, n)


def constant_piece(T: SE3, duration_s: float, label: str = "hold") -> Piece:
    """A piece that holds pose ``T`` for ``duration_s`` seconds."""
    p0 = np.asarray(T.translation, dtype=float)
    q0 = T.quat_wxyz

    def evaluate(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = len(np.atleast_1d(tau))
        return np.tile(p0, (m, 1)), np.tile(q0, (m, 1))

    return Piece(float(duration_s), evaluate, label, grid_s=np.array([0.0, float(duration_s)]))


def _interp_errors(
    t: np.ndarray, P: np.ndarray, Q: np.ndarray, sel: np.ndarray, tol_m: float, tol_rad: float
) -> np.ndarray:
    """Per grid point: interpolation error between selected samples / tolerance (max of both)."""
    seg = np.clip(np.searchsorted(sel, np.arange(len(t)), side="right") - 1, 0, len(sel) - 2)
    i, j = sel[seg], sel[seg + 1]
    s = (t - t[i]) / (t[j] - t[i])
    e_m = np.linalg.norm(P[i] + s[:, None] * (P[j] - P[i]) - P, axis=1)
    q_hat = qslerp(Q[i], Q[j], s)
    d = np.clip(np.abs(np.sum(q_hat * Q, axis=1)), 0.0, 1.0)
    e_rad = 2.0 * np.arccos(d)
    return np.maximum(e_m / tol_m, e_rad / tol_rad)


def _select_samples(
    t: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    keep: np.ndarray,
    tol_m: float,
    tol_rad: float,
) -> np.ndarray:
    """Indices of grid samples whose interpolation stays within tolerance at every grid point.

    Equidistribution: linear interpolation over a step ``h`` errs by about ``|ẍ| h² / 8``,
    so samples are placed where ``u(t) = ∫ sqrt(max(|p̈|/tol_m, |ω̇|/tol_rad) / 8) dt``
    crosses multiples of 0.7; every segment is then checked on the grid and bisected until
    none exceeds the tolerance (a handful of vectorised passes, no per-sample Python).
    """
    n = len(t)
    if n <= 2:
        return np.arange(n)
    acc_p = np.linalg.norm(np.gradient(np.gradient(P, t, axis=0), t, axis=0), axis=1)
    w = spatial_angular_velocity(Q, 1.0) / np.diff(t)[:, None]
    w = np.vstack([w[:1], 0.5 * (w[1:] + w[:-1]), w[-1:]])
    acc_r = np.linalg.norm(np.gradient(w, t, axis=0), axis=1)
    dens = np.sqrt(np.maximum(acc_p / tol_m, acc_r / tol_rad) / 8.0)
    u = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(t))])
    bins = np.floor(u / 0.7)
    mask = keep.copy()
    mask[0] = mask[-1] = True
    mask[1:] |= bins[1:] != bins[:-1]
    sel = np.flatnonzero(mask)
    for _ in range(64):
        r = _interp_errors(t, P, Q, sel, tol_m, tol_rad)
        bad = np.flatnonzero(r > 1.0)
        if len(bad) == 0:
            break
        seg = np.unique(np.searchsorted(sel, bad, side="right") - 1)
        mids = (sel[seg] + sel[seg + 1]) // 2
        sel = np.union1d(sel, mids)
    return sel


@dataclass(frozen=True, eq=False)
class Motion:
    """A nominal TCP motion in the task frame: continuous pieces plus chosen samples.

    Build with :meth:`from_pieces`, :meth:`from_samples`, :meth:`from_json` or
    :meth:`concatenate` (templates in :mod:`costream_compiler.motion.templates` do).
    Times start at 0. :attr:`times_s`, :attr:`pos`, :attr:`quat_wxyz` are the stored
    samples for the current tolerances (computed lazily); :meth:`sample` evaluates the
    continuous motion itself.
    """

    pieces: tuple[Piece, ...]
    max_interp_error_m: float = 5e-5
    max_interp_error_rad: float = 5e-4

    def __post_init__(self) -> None:
        if not self.pieces:
            raise ValueError("a motion needs at least one piece")
        if self.max_interp_error_m <= 0.0 or self.max_interp_error_rad <= 0.0:
            raise ValueError("interpolation tolerances must be > 0")
        for i in range(1, len(self.pieces)):
            a, b = self.pieces[i - 1], self.pieces[i]
            dm, dr = a.pose(a.duration_s).distance(b.pose(0.0))
            if dm > _JOIN_TOL_M or dr > _JOIN_TOL_RAD:
                raise ValueError(
                    f"pieces {i - 1} ({a.label!r}) and {i} ({b.label!r}) do not meet: "
                    f"gap {dm * 1e3:.4f} mm, {math.degrees(dr):.4f} deg"
                )

    # ---- constructors -------------------------------------------------------------
    @classmethod
    def from_pieces(cls, pieces: Sequence[Piece]) -> Motion:
        return cls(tuple(pieces))

    @classmethod
    def from_samples(
        cls,
        times_s: Sequence[float] | np.ndarray,
        pos: Sequence[Sequence[float]] | np.ndarray,
        quat_wxyz: Sequence[Sequence[float]] | np.ndarray,
        label: str = "samples",
    ) -> Motion:
        """A motion that *is* the interpolation of given samples (times shifted to 0)."""
        t = np.asarray(times_s, dtype=float).reshape(-1)
        traj = SampledTrajectory(t - (t[0] if len(t) else 0.0), pos, quat_wxyz)
        return cls(
            (Piece(traj.duration_s, traj.sample_many, label, grid_s=traj.times_s, keep_grid=True),)
        )

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Motion:
        """Inverse of :meth:`to_json` (``{"t": [...], "pos": [...], "quat_wxyz": [...]}``)."""
        try:
            return cls.from_samples(d["t"], d["pos"], d["quat_wxyz"])
        except KeyError as e:
            raise ValueError(f"motion JSON misses key {e}; expected t, pos, quat_wxyz") from None

    @classmethod
    def concatenate(cls, motions: Sequence[Motion]) -> Motion:
        """One motion running ``motions`` back to back (each must start where the last ended)."""
        if not motions:
            raise ValueError("nothing to concatenate")
        return cls(
            tuple(p for m in motions for p in m.pieces),
            motions[0].max_interp_error_m,
            motions[0].max_interp_error_rad,
        )

    def resample(
        self, max_interp_error_m: float = 5e-5, max_interp_error_rad: float = 5e-4
    ) -> Motion:
        """The same motion whose stored samples meet the given interpolation tolerances."""
        return dataclasses.replace(
            self, max_interp_error_m=max_interp_error_m, max_interp_error_rad=max_interp_error_rad
        )

    # ---- timing -------------------------------------------------------------------
    @cached_property
    def _starts_s(self) -> list[float]:
        return np.concatenate([[0.0], np.cumsum([p.duration_s for p in self.pieces])]).tolist()

    @property
    def duration_s(self) -> float:
        return self._starts_s[-1]

    @property
    def knots_s(self) -> np.ndarray:
        """Times at which pieces begin and end (``(len(pieces) + 1,)``)."""
        return np.asarray(self._starts_s)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(p.label for p in self.pieces)

    # ---- continuous evaluation ------------------------------------------------------
    def sample(self, t_s: float) -> SE3:
        """Pose ``T_I_tcp`` at time ``t_s`` (clamped to ``[0, duration_s]``)."""
        t = min(max(float(t_s), 0.0), self.duration_s)
        i = min(max(bisect.bisect_right(self._starts_s, t) - 1, 0), len(self.pieces) - 1)
        return self.pieces[i].pose(t - self._starts_s[i])

    def evaluate(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised continuous evaluation: positions ``(M, 3)``, quaternions ``(M, 4)``."""
        t = np.clip(np.asarray(t_s, dtype=float).reshape(-1), 0.0, self.duration_s)
        starts = np.asarray(self._starts_s)
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.pieces) - 1)
        P = np.empty((len(t), 3))
        Q = np.empty((len(t), 4))
        for i in np.unique(idx):
            m = idx == i
            P[m], Q[m] = self.pieces[i].evaluate(t[m] - starts[i])
        return P, Q

    @property
    def start(self) -> SE3:
        return self.sample(0.0)

    @property
    def end(self) -> SE3:
        return self.sample(self.duration_s)

    @cached_property
    def _dense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Dense grid ``(t, P, Q, is_knot)`` over the whole motion (joins deduplicated)."""
        ts, Ps, Qs, knots = [], [], [], []
        for i, piece in enumerate(self.pieces):
            g = piece.grid()
            P, Q = piece.evaluate(g)
            if i > 0:  # the previous piece already supplied this join sample
                g, P, Q = g[1:], P[1:], Q[1:]
            if len(g) == 0:
                continue
            k = np.full(len(g), piece.keep_grid and piece.grid_s is not None)
            k[-1] = True
            if i == 0:
                k[0] = True
            ts.append(g + self._starts_s[i])
            Ps.append(P)
            Qs.append(Q)
            knots.append(k)
        t = np.concatenate(ts)
        # Zero-length pieces can leave repeated times: keep the last sample of each time.
        last = np.append(np.diff(t) > 0.0, True)
        return (
            t[last],
            np.concatenate(Ps)[last],
            sign_continuous(np.concatenate(Qs)[last]),
            (np.concatenate(knots)[last]),
        )

    # ---- stored samples ------------------------------------------------------------
    @cached_property
    def _samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t, P, Q, knots = self._dense
        knots = knots.copy()
        knots[0] = knots[-1] = True
        # 2 % margin so the bound also holds between grid points.
        idx = _select_samples(
            t, P, Q, knots, 0.98 * self.max_interp_error_m, 0.98 * self.max_interp_error_rad
        )
        return t[idx], P[idx], Q[idx]

    @property
    def times_s(self) -> np.ndarray:
        return self._samples[0]

    @property
    def pos(self) -> np.ndarray:
        return self._samples[1]

    @property
    def quat_wxyz(self) -> np.ndarray:
        return self._samples[2]

    @property
    def poses(self) -> tuple[SE3, ...]:
        """Stored samples as :class:`SE3` values (allocates; prefer the arrays)."""
        return tuple(SE3.from_pos_quat(p, q) for p, q in zip(self.pos, self.quat_wxyz, strict=True))

    def sampled(self) -> SampledTrajectory:
        """Fast evaluator of the stored samples (what the runtime interpolates)."""
        return SampledTrajectory(*self._samples)

    # ---- figures -------------------------------------------------------------------
    @cached_property
    def _rates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Finite-difference velocity and acceleration on a uniform 1 ms grid."""
        n = max(3, math.ceil(self.duration_s / GRID_DT_S) + 1)
        t = np.linspace(0.0, self.duration_s, n)
        dt = t[1] - t[0] if self.duration_s > 0 else 1.0
        P, Q = self.evaluate(t)
        Q = sign_continuous(Q)
        v = np.diff(P, axis=0) / dt
        w = spatial_angular_velocity(Q, dt)
        return v, w, np.diff(v, axis=0) / dt, np.diff(w, axis=0) / dt

    @property
    def path_length_m(self) -> float:
        """Length of the TCP path (m), on the dense grid."""
        _, P, _, _ = self._dense
        return float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))

    @cached_property
    def _dense_speeds(self) -> tuple[float, float]:
        """Peak linear and angular speed by finite differences on the dense grid (the one
        the samples were chosen on, so no second evaluation of the motion is needed)."""
        t, P, Q, _ = self._dense
        if len(t) < 2:
            return 0.0, 0.0
        dt = np.diff(t)
        v = np.linalg.norm(np.diff(P, axis=0), axis=1) / dt
        w = np.linalg.norm(spatial_angular_velocity(Q, 1.0), axis=1) / dt
        return float(v.max(initial=0.0)), float(w.max(initial=0.0))

    @property
    def peak_linear_speed_mps(self) -> float:
        return self._dense_speeds[0]

    @property
    def peak_angular_speed_radps(self) -> float:
        return self._dense_speeds[1]

    @property
    def peak_linear_accel_mps2(self) -> float:
        return float(np.max(np.linalg.norm(self._rates[2], axis=1), initial=0.0))

    @property
    def peak_angular_accel_radps2(self) -> float:
        return float(np.max(np.linalg.norm(self._rates[3], axis=1), initial=0.0))

    # ---- serialisation -------------------------------------------------------------
    def to_json(self, ndigits: int = 9) -> dict[str, list[Any]]:
        """``{"t": [...], "pos": [[x, y, z], ...], "quat_wxyz": [[w, x, y, z], ...]}``."""
        t, P, Q = self._samples
        Q = np.where(Q[:, :1] < 0.0, -Q, Q)  # canonical sign; the reader re-links signs

        def r(a: np.ndarray) -> list[Any]:
            out = np.round(a, ndigits) + 0.0  # + 0.0 turns -0.0 into 0.0
            return out.tolist()

        return {"t": r(t), "pos": r(P), "quat_wxyz": r(Q)}
