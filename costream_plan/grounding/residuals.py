"""Residual library of the grounding problem (paper, Appendix "Semantic behavior").

The semantic behavior grounds a stage's task-frame anchor ``T_W_I`` by solving

    T_W_I* = argmin_{T in SE(3)}  sum_j  w_j J_j(T),        J_j(T) = ||r_j(T)||^2,

over residuals on *resolved numeric inputs* (the compiler has already turned frame
references such as ``fixture.bore`` into world poses). Every term is a frozen dataclass
with a ``name``, a ``weight`` and two independent implementations of its residual
``r_j``: a casadi expression builder (:meth:`residual_expr`, used by the solver for exact
derivatives) and a numpy evaluator (:meth:`residual`, used for reports and tests).

Units and weight normalisation
------------------------------
One length scale, :data:`LENGTH_SCALE_M` ``= 0.01 m``, makes metres and radians
commensurable: every translational residual is divided by it and every rotational
residual is built so that ``J ≈ θ²`` for a small angle error ``θ`` in radians. So
``J = 1`` means "1 cm off" or "1 rad off", and a weight means the same in every task:

============================  ======================================  ===============
term                          ``J(T)``                                 small error
============================  ======================================  ===============
PointAlign                    ``||T p_I - p_W||² / L²``                ``(d / L)²``
Standoff                      ``||T p_I - (p_W + s a_W)||² / L²``      ``(d / L)²``
PointOnPlane                  ``(n · (T p_I - c))² / L²``              ``(d / L)²``
AxisAlign (sign-aware)        ``||R a_I - a_W||² = 2(1 - a_W·R a_I)``  ``θ²``
AxisAlign (sign-free)         ``||a_W × R a_I||² = 1 - (a_W·R a_I)²``  ``θ²``
OrientationAlign              ``½ ||R - R_W||_F² = 2(1 - cos θ)``      ``θ²``
OrientationAlign(free_axis)   ``||R e_k - R_W e_k||²``                 ``θ_k²``
FrameAlign                    ``||t - t_W||² / L² + ½ ||R - R_W||_F²`` ``(d/L)² + θ²``
============================  ======================================  ===============

(The paper's sign-aware ``1 - a_W·R a_I`` is scaled by 2 here so that it reads ``θ²``.)

Parametrisation used for derivatives
------------------------------------
The casadi builder receives the pose as a function of a local twist ``δ = [δv, δω]``
about the current estimate ``(R0, t0)``: ``R = R0 cay(δω)``, ``t = t0 + L R0 δv`` with
the Cayley map ``cay(ω) = I + 2/(1 + |g|²) ([g]x + [g]x²)``, ``g = ω / 2``. It is smooth
and non-singular near ``δ = 0`` (its first order agrees with ``T0 exp(δ)``); the solver
re-linearises about every new estimate, so the singularity at 180° is never approached.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from costream_plan.se3 import SE3, so3_log

if TYPE_CHECKING:  # casadi is imported lazily by the solver (import time of the CLI).
    import casadi

LENGTH_SCALE_M: float = 0.01
"""Reference length L: a translational error of L weighs as much as 1 rad of rotation."""

ResidualKind = Literal[
    "point_align", "axis_align", "orientation_align", "standoff", "point_on_plane", "frame_align"
]
FreeAxis = Literal["x", "y", "z"]
_AXIS_INDEX: dict[str, int] = {"x": 0, "y": 1, "z": 2}
_SQRT_HALF = math.sqrt(0.5)

Vec3 = tuple[float, float, float]


# ---- shared validation ----------------------------------------------------------------
def _vec3(v: Sequence[float] | np.ndarray, what: str) -> Vec3:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be 3 finite numbers, got {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def _unit3(v: Sequence[float] | np.ndarray, what: str) -> Vec3:
    a = np.asarray(_vec3(v, what))
    n = float(np.linalg.norm(a))
    if n < 1e-9:
        raise ValueError(f"{what} must be a non-zero direction, got {v!r}")
    a = a / n
    return (float(a[0]), float(a[1]), float(a[2]))


def _rotation9(R: np.ndarray | SE3 | Sequence[Sequence[float]], what: str) -> tuple[float, ...]:
    M = R.rotation if isinstance(R, SE3) else np.asarray(R, dtype=float)
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        raise ValueError(f"{what} must be a 3x3 rotation matrix or an SE3")
    if not np.allclose(M.T @ M, np.eye(3), atol=1e-6) or np.linalg.det(M) < 0.0:
        raise ValueError(f"{what} is not a rotation matrix (R^T R != I or det(R) < 0)")
    return tuple(float(x) for x in M.reshape(9))


def _weight(w: float) -> float:
    w = float(w)
    if not math.isfinite(w) or w < 0.0:
        raise ValueError(f"weight must be a finite number >= 0, got {w!r}")
    return w


def _init(obj: object, **values: Any) -> None:
    for k, v in values.items():
        object.__setattr__(obj, k, v)


def _angle_between(u: np.ndarray, v: np.ndarray) -> float:
    return float(math.atan2(np.linalg.norm(np.cross(u, v)), float(u @ v)))


def cayley(ca: Any, w: Any) -> Any:
    """Cayley map ``cay(w)`` for a casadi 3-vector; ``cay(w) ≈ I + [w]x`` to first order."""
    g = w / 2
    K = ca.skew(g)
    return ca.SX.eye(3) + 2.0 / (1.0 + ca.dot(g, g)) * (K + K @ K)


def cayley_np(w: np.ndarray) -> np.ndarray:
    """numpy twin of :func:`cayley` (used to apply a solver step)."""
    g = 0.5 * np.asarray(w, dtype=float)
    K = np.array([[0.0, -g[2], g[1]], [g[2], 0.0, -g[0]], [-g[1], g[0], 0.0]])
    return np.eye(3) + 2.0 / (1.0 + g @ g) * (K + K @ K)


# ---- terms -------------------------------------------------------------------------------
@dataclass(frozen=True)
class PointAlign:
    """Keypoint ``p_I`` of the task frame onto keypoint ``p_W`` of the target (``J_align``).

    ``r = (R p_I + t - p_W) / L`` (3 components); ``J = d² / L²`` with ``d`` in metres.
    """

    p_I: Vec3
    p_W: Vec3
    weight: float = 1.0
    name: str = "point_align"
    kind: ClassVar[ResidualKind] = "point_align"
    units: ClassVar[str] = "(distance / 0.01 m)^2"

    def __post_init__(self) -> None:
        _init(
            self,
            p_I=_vec3(self.p_I, "p_I"),
            p_W=_vec3(self.p_W, "p_W"),
            weight=_weight(self.weight),
        )

    @property
    def structure(self) -> tuple[str, ...]:
        return (self.kind,)

    def params(self) -> list[float]:
        return [*self.p_I, *self.p_W]

    def residual_expr(self, ca: Any, R: Any, t: Any, p: Any) -> Any:
        return (R @ p[0:3] + t - p[3:6]) / LENGTH_SCALE_M

    def residual(self, T: SE3) -> np.ndarray:
        return (T @ np.asarray(self.p_I) - np.asarray(self.p_W)) / LENGTH_SCALE_M

    def errors(self, T: SE3) -> tuple[float | None, float | None]:
        return float(np.linalg.norm(T @ np.asarray(self.p_I) - np.asarray(self.p_W))), None

    def point_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return [(self.weight, self.p_I, self.p_W)]

    def vector_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return []


@dataclass(frozen=True)
class Standoff:
    """Keypoint ``p_I`` held ``distance_m`` along ``axis_W`` from the target point ``p_W``.

    ``r = (R p_I + t - (p_W + distance_m · axis_W)) / L``; ``J = d² / L²``.
    """

    p_I: Vec3
    p_W: Vec3
    axis_W: Vec3
    distance_m: float
    weight: float = 1.0
    name: str = "standoff"
    kind: ClassVar[ResidualKind] = "standoff"
    units: ClassVar[str] = "(distance / 0.01 m)^2"

    def __post_init__(self) -> None:
        if not math.isfinite(float(self.distance_m)):
            raise ValueError(f"distance_m must be finite, got {self.distance_m!r}")
        _init(
            self,
            p_I=_vec3(self.p_I, "p_I"),
            p_W=_vec3(self.p_W, "p_W"),
            axis_W=_unit3(self.axis_W, "axis_W"),
            distance_m=float(self.distance_m),
            weight=_weight(self.weight),
        )

    @property
    def target_W(self) -> Vec3:
        q = np.asarray(self.p_W) + self.distance_m * np.asarray(self.axis_W)
        return (float(q[0]), float(q[1]), float(q[2]))

    @property
    def structure(self) -> tuple[str, ...]:
        return (self.kind,)

    def params(self) -> list[float]:
        return [*self.p_I, *self.p_W, *self.axis_W, self.distance_m]

    def residual_expr(self, ca: Any, R: Any, t: Any, p: Any) -> Any:
        return (R @ p[0:3] + t - p[3:6] - p[9] * p[6:9]) / LENGTH_SCALE_M

    def residual(self, T: SE3) -> np.ndarray:
        return (T @ np.asarray(self.p_I) - np.asarray(self.target_W)) / LENGTH_SCALE_M

    def errors(self, T: SE3) -> tuple[float | None, float | None]:
        return float(np.linalg.norm(self.residual(T))) * LENGTH_SCALE_M, None

    def point_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return [(self.weight, self.p_I, self.target_W)]

    def vector_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return []


@dataclass(frozen=True)
class PointOnPlane:
    """Keypoint ``p_I`` on the plane through ``plane_point_W`` with normal ``plane_normal_W``.

    ``r = n · (R p_I + t - c) / L`` (1 component, signed); ``J = d² / L²``.
    """

    p_I: Vec3
    plane_point_W: Vec3
    plane_normal_W: Vec3
    weight: float = 1.0
    name: str = "point_on_plane"
    kind: ClassVar[ResidualKind] = "point_on_plane"
    units: ClassVar[str] = "(distance / 0.01 m)^2"

    def __post_init__(self) -> None:
        _init(
            self,
            p_I=_vec3(self.p_I, "p_I"),
            plane_point_W=_vec3(self.plane_point_W, "plane_point_W"),
            plane_normal_W=_unit3(self.plane_normal_W, "plane_normal_W"),
            weight=_weight(self.weight),
        )

    @property
    def structure(self) -> tuple[str, ...]:
        return (self.kind,)

    def params(self) -> list[float]:
        return [*self.p_I, *self.plane_point_W, *self.plane_normal_W]

    def residual_expr(self, ca: Any, R: Any, t: Any, p: Any) -> Any:
        return ca.dot(p[6:9], R @ p[0:3] + t - p[3:6]) / LENGTH_SCALE_M

    def residual(self, T: SE3) -> np.ndarray:
        d = float(
            np.asarray(self.plane_normal_W)
            @ (T @ np.asarray(self.p_I) - np.asarray(self.plane_point_W))
        )
        return np.array([d / LENGTH_SCALE_M])

    def errors(self, T: SE3) -> tuple[float | None, float | None]:
        return abs(float(self.residual(T)[0])) * LENGTH_SCALE_M, None

    def point_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return []

    def vector_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return []


@dataclass(frozen=True)
class AxisAlign:
    """Direction ``a_I`` of the task frame onto direction ``a_W`` (both normalised).

    Sign-aware: ``r = R a_I - a_W``, ``J = 2 (1 - a_W · R a_I) = 2 (1 - cos θ)``.
    Sign-free (``a_W`` and ``-a_W`` equivalent, e.g. a symmetric slot):
    ``r = a_W × R a_I``, ``J = 1 - (a_W · R a_I)² = sin² θ``. Both read ``θ²`` for small θ.
    The rotation about the aligned axis is left free.
    """

    a_I: Vec3
    a_W: Vec3
    weight: float = 1.0
    sign_aware: bool = True
    name: str = "axis_align"
    kind: ClassVar[ResidualKind] = "axis_align"
    units: ClassVar[str] = "2(1 - cos angle) ~ rad^2"

    def __post_init__(self) -> None:
        _init(
            self,
            a_I=_unit3(self.a_I, "a_I"),
            a_W=_unit3(self.a_W, "a_W"),
            weight=_weight(self.weight),
            sign_aware=bool(self.sign_aware),
        )

    @property
    def structure(self) -> tuple[str, ...]:
        return (self.kind, "signed" if self.sign_aware else "unsigned")

    def params(self) -> list[float]:
        return [*self.a_I, *self.a_W]

    def residual_expr(self, ca: Any, R: Any, t: Any, p: Any) -> Any:
        a = R @ p[0:3]
        return a - p[3:6] if self.sign_aware else ca.cross(p[3:6], a)

    def residual(self, T: SE3) -> np.ndarray:
        a = T.rotation @ np.asarray(self.a_I)
        b = np.asarray(self.a_W)
        return a - b if self.sign_aware else np.cross(b, a)

    def errors(self, T: SE3) -> tuple[float | None, float | None]:
        th = _angle_between(T.rotation @ np.asarray(self.a_I), np.asarray(self.a_W))
        return None, th if self.sign_aware else min(th, math.pi - th)

    def point_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return []

    def vector_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return [(self.weight, self.a_I, self.a_W)] if self.sign_aware else []


@dataclass(frozen=True)
class OrientationAlign:
    """Task-frame orientation ``R`` onto ``R_W``.

    Full: ``r = vec(R - R_W) / √2``, ``J = ½ ||R - R_W||_F² = 2 (1 - cos θ)`` (smooth
    everywhere, unlike the geodesic ``θ²``, which it matches to fourth order).
    With ``free_axis = "z"`` (say, a round bit whose yaw does not matter) only that axis is
    aligned, ``r = R e_z - R_W e_z``, and the rotation about it is declared free: the
    solver accepts the resulting one-dimensional null space.

    ``R_W`` may be given as a 3x3 rotation matrix or an :class:`SE3` (its rotation); it is
    stored row-major as 9 floats (:attr:`R_W_matrix` gives the matrix back).
    """

    R_W: tuple[float, ...]
    weight: float = 1.0
    free_axis: FreeAxis | None = None
    #: the free turn lands on a multiple of this angle relative to ``R_W`` (a square
    #: slot: 90, a rectangular one: 180; None: any turn, a round bore)
    turn_symmetry_deg: float | None = None
    name: str = "orientation_align"
    kind: ClassVar[ResidualKind] = "orientation_align"
    units: ClassVar[str] = "2(1 - cos angle) ~ rad^2"

    def __post_init__(self) -> None:
        if self.free_axis is not None and self.free_axis not in _AXIS_INDEX:
            raise ValueError(
                f"free_axis must be one of 'x', 'y', 'z' or None, got {self.free_axis!r}"
            )
        sym = self.turn_symmetry_deg
        if sym is not None and not (self.free_axis and math.isfinite(sym) and 0 < sym <= 360):
            raise ValueError(
                "turn_symmetry_deg needs a free_axis and lies in (0, 360], got "
                f"{sym!r} with free_axis {self.free_axis!r}"
            )
        _init(self, R_W=_rotation9(self.R_W, "R_W"), weight=_weight(self.weight))

    @property
    def R_W_matrix(self) -> np.ndarray:
        return np.asarray(self.R_W).reshape(3, 3)

    @property
    def structure(self) -> tuple[str, ...]:
        return (self.kind, self.free_axis or "full")

    def params(self) -> list[float]:
        return list(self.R_W)

    def residual_expr(self, ca: Any, R: Any, t: Any, p: Any) -> Any:
        R_W = ca.reshape(p[0:9], 3, 3).T  # p holds R_W row-major; casadi reshapes column-major
        if self.free_axis is None:
            return ca.vec(R - R_W) * _SQRT_HALF
        k = _AXIS_INDEX[self.free_axis]
        return R[:, k] - R_W[:, k]

    def residual(self, T: SE3) -> np.ndarray:
        if self.free_axis is None:
            return (T.rotation - self.R_W_matrix).reshape(9) * _SQRT_HALF
        k = _AXIS_INDEX[self.free_axis]
        return T.rotation[:, k] - self.R_W_matrix[:, k]

    def errors(self, T: SE3) -> tuple[float | None, float | None]:
        if self.free_axis is None:
            return None, float(np.linalg.norm(so3_log(self.R_W_matrix.T @ T.rotation)))
        k = _AXIS_INDEX[self.free_axis]
        return None, _angle_between(T.rotation[:, k], self.R_W_matrix[:, k])

    def point_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return []

    def vector_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        ks = [_AXIS_INDEX[self.free_axis]] if self.free_axis else [0, 1, 2]
        # ½||R - R_W||² = ½ Σ_k ||R e_k - R_W e_k||²; a single free axis keeps weight 1.
        w = self.weight * (0.5 if self.free_axis is None else 1.0)
        e = np.eye(3)
        return [(w, _vec3(e[k], "e"), _vec3(self.R_W_matrix[:, k], "R_W e")) for k in ks]


@dataclass(frozen=True)
class FrameAlign:
    """The anchor equals a given frame: ``J = ||t - t_W||² / L² + ½ ||R - R_W||_F²``.

    ``r = [(t - t_W) / L, vec(R - R_W) / √2]``. A problem made of a single FrameAlign is
    answered exactly (``T_W_I = T_W_target``) without iterating.
    """

    T_W_target: SE3
    weight: float = 1.0
    name: str = "frame_align"
    kind: ClassVar[ResidualKind] = "frame_align"
    units: ClassVar[str] = "(distance / 0.01 m)^2 + 2(1 - cos angle)"
    _R9: tuple[float, ...] = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.T_W_target, SE3):
            raise ValueError(f"T_W_target must be an SE3, got {type(self.T_W_target).__name__}")
        _init(
            self,
            weight=_weight(self.weight),
            _R9=_rotation9(self.T_W_target.rotation, "T_W_target.rotation"),
        )

    @property
    def structure(self) -> tuple[str, ...]:
        return (self.kind,)

    def params(self) -> list[float]:
        return [*self._R9, *(float(x) for x in self.T_W_target.translation)]

    def residual_expr(self, ca: Any, R: Any, t: Any, p: Any) -> Any:
        R_W = ca.reshape(p[0:9], 3, 3).T
        return ca.vertcat((t - p[9:12]) / LENGTH_SCALE_M, ca.vec(R - R_W) * _SQRT_HALF)

    def residual(self, T: SE3) -> np.ndarray:
        Tg = self.T_W_target
        return np.concatenate(
            [
                (T.translation - Tg.translation) / LENGTH_SCALE_M,
                (T.rotation - Tg.rotation).reshape(9) * _SQRT_HALF,
            ]
        )

    def errors(self, T: SE3) -> tuple[float | None, float | None]:
        return T.distance(self.T_W_target)

    def point_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        return [(self.weight, (0.0, 0.0, 0.0), _vec3(self.T_W_target.translation, "t"))]

    def vector_pairs(self) -> list[tuple[float, Vec3, Vec3]]:
        e, R = np.eye(3), self.T_W_target.rotation
        return [(0.5 * self.weight, _vec3(e[k], "e"), _vec3(R[:, k], "R e")) for k in range(3)]


Residual = PointAlign | Standoff | PointOnPlane | AxisAlign | OrientationAlign | FrameAlign
"""Any grounding term."""

WAHBA_REDUCIBLE: frozenset[tuple[str, ...]] = frozenset(
    {
        ("point_align",),
        ("standoff",),
        ("frame_align",),
        ("axis_align", "signed"),
        ("orientation_align", "full"),
        ("orientation_align", "x"),
        ("orientation_align", "y"),
        ("orientation_align", "z"),
    }
)
"""Term structures whose cost is a weighted point/vector-pair (Wahba) cost, solvable in
closed form; ``PointOnPlane`` and sign-free axes are not."""


def term_value(term: Residual, T: SE3) -> float:
    """``J_j(T) = ||r_j(T)||²`` (unweighted, dimensionless) from the numpy evaluator."""
    r = term.residual(T)
    return float(r @ r)


def casadi_residual(term: Residual, R: casadi.SX, t: casadi.SX, p: casadi.SX) -> casadi.SX:
    """Casadi expression of ``r_j`` for a pose ``(R, t)`` (imports casadi lazily)."""
    import casadi as ca

    return term.residual_expr(ca, R, t, p)
