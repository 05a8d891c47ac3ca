"""SE(3) grounding solver: ``T_W_I* = argmin_T Σ_j w_j J_j(T)`` (paper, App. "Semantic").

Method
------
Every term is a least-squares residual, ``w_j J_j = ||√w_j r_j||²`` (see
:mod:`.residuals`), so the problem is a small nonlinear least-squares problem on SE(3).

* **Local solve** — Levenberg–Marquardt on a local twist ``δ = [δv / L, δω]`` about the
  current estimate ``(R0, t0)``: ``R = R0 cay(δω)``, ``t = t0 + L R0 δv`` (Cayley map, no
  singularity near the estimate), re-linearised after every accepted step. A casadi
  ``SX`` function, built once per problem *structure* (term kinds, variants and count) and
  cached, returns the exact cost, gradient ``g = Jᵀ r`` and Gauss–Newton Hessian
  ``H = Jᵀ J`` at ``δ = 0``; only the parameters (targets, keypoints, weights) change
  between solves, so repeated solves never rebuild a graph.
* **Cold start (global stage)** — the terms that are point or direction pairs
  (PointAlign, Standoff, FrameAlign, sign-aware AxisAlign, OrientationAlign) form a
  weighted Wahba problem whose *global* minimum has a closed form (weighted centroids +
  SVD, Umeyama 1991). If every term is of that kind and the rotation is unique, that
  solution is refined once. Otherwise (PointOnPlane, sign-free axes, an ambiguous
  rotation) the closed form is one start among ``n_starts`` rotations sampled uniformly
  (seeded), each followed by a local solve; the lowest cost wins.
* **Warm start** — a single local solve from the previous anchor (stage to stage, or on
  re-observation); only if it ends above ``tolerance`` does the cold stage run.
* **Exact** — a problem made of one FrameAlign returns its frame with 0 iterations.

Acceptance: the local solve must converge, the cost must be ``<= tolerance`` and the
pose must be determined: ``H`` (balanced units, so rank is meaningful) augmented with
the declared free rotations (``OrientationAlign(free_axis=...)``) must have full rank.
Failures raise :class:`GroundingError`, which carries the result and the failing term.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from costream_plan.errors import CostreamError
from costream_plan.grounding.residuals import (
    _AXIS_INDEX,
    LENGTH_SCALE_M,
    WAHBA_REDUCIBLE,
    OrientationAlign,
    Residual,
    ResidualKind,
    cayley_np,
    term_value,
)
from costream_plan.se3 import SE3
from costream_plan.symmetry import snap_turn

GroundingMethod = Literal["exact", "warm", "cold"]
FailureReason = Literal[
    "no_terms", "all_weights_zero", "not_converged", "cost_above_tolerance", "degenerate"
]

RANK_RTOL = 1e-8
"""A Hessian eigenvalue below ``RANK_RTOL × λ_max`` counts as a null (free) direction."""
_MAX_ITERATIONS = 100


@dataclass(frozen=True)
class TermReport:
    """Final value of one residual term.

    Attributes:
        name: the term's name.
        kind: its residual kind.
        weight: ``w_j``.
        value: ``J_j`` at the solution (unweighted, dimensionless; see ``units``).
        units: what ``value`` measures (translation over the 0.01 m length scale, angle
            terms as ``2(1 - cos θ) ≈ θ²``).
        cost: ``w_j J_j``, its share of the total cost.
        translation_error_m: physical distance error, for terms that constrain position.
        rotation_error_rad: physical angle error, for terms that constrain orientation.
    """

    name: str
    kind: ResidualKind
    weight: float
    value: float
    units: str
    cost: float
    translation_error_m: float | None = None
    rotation_error_rad: float | None = None


@dataclass(frozen=True)
class GroundingResult:
    """Outcome of :func:`solve`.

    Attributes:
        T_W_I: the grounded anchor (pose of the task frame in the world).
        cost: ``Σ_j w_j J_j(T_W_I)`` (dimensionless; 1 ≙ 1 cm or 1 rad of error).
        terms: one :class:`TermReport` per input term, in input order.
        iterations: local-solver iterations, summed over all starts.
        time_s: wall time of the solve.
        converged: whether the local solve that produced ``T_W_I`` converged.
        method: ``"exact"`` (closed form, no iteration), ``"warm"`` or ``"cold"``.
        n_starts: number of local solves run.
    """

    T_W_I: SE3
    cost: float
    terms: tuple[TermReport, ...]
    iterations: int
    time_s: float
    converged: bool
    method: GroundingMethod
    n_starts: int = 1

    def worst_term(self) -> TermReport | None:
        """The term with the largest cost share (``None`` for an empty problem)."""
        return max(self.terms, key=lambda r: r.cost, default=None)


class GroundingError(CostreamError):
    """Grounding failed; ``result`` (when there is one) holds the best pose found.

    Attributes:
        reason: what went wrong.
        result: the best :class:`GroundingResult` found, or ``None``.
        term: name of the term that failed (largest cost share), or ``None``.
    """

    def __init__(
        self,
        reason: FailureReason,
        message: str,
        result: GroundingResult | None = None,
        term: str | None = None,
    ) -> None:
        self.reason: FailureReason = reason
        self.result = result
        self.term = term
        super().__init__(message)


# ---- compiled problem structure ------------------------------------------------------------
_EVALUATORS: dict[tuple[tuple[str, ...], ...], Evaluator] = {}


def _structure(terms: Sequence[Residual]) -> tuple[tuple[str, ...], ...]:
    return tuple(t.structure for t in terms)


def pack_params(terms: Sequence[Residual]) -> np.ndarray:
    """Parameter vector of a problem: per term ``[√w_j, params_j...]``."""
    out: list[float] = []
    for t in terms:
        out.append(math.sqrt(t.weight))
        out.extend(t.params())
    return np.asarray(out, dtype=float)


def _build_function(terms: Sequence[Residual], name: str) -> Any:
    import casadi as ca  # lazy: ~15-100 ms, kept out of `costream compile` start-up

    n_p = sum(1 + len(t.params()) for t in terms)
    z = ca.SX.sym("z", 12 + n_p)
    d = ca.SX.sym("delta", 6)
    R0 = ca.reshape(z[0:9], 3, 3).T
    g = d[3:6] / 2
    K = ca.skew(g)
    R = R0 @ (ca.SX.eye(3) + 2.0 / (1.0 + ca.dot(g, g)) * (K + K @ K))
    t = z[9:12] + LENGTH_SCALE_M * (R0 @ d[0:3])
    parts, k = [], 12
    for term in terms:
        n = len(term.params())
        parts.append(z[k] * term.residual_expr(ca, R, t, z[k + 1 : k + 1 + n]))
        k += 1 + n
    r = ca.vertcat(*parts)
    J = ca.jacobian(r, d)
    r0, J0 = ca.substitute([r, J], [d], [ca.SX.zeros(6)])
    # densify: the buffer holds nonzeros only, and H has structural zeros for some terms
    out = ca.densify(ca.vertcat(ca.dot(r0, r0), J0.T @ r0, ca.vec(J0.T @ J0)))
    return ca.Function(name, [z], [out], {"cse": True})


class Evaluator:
    """Exact cost, gradient and Gauss–Newton Hessian of one problem structure.

    Wraps a casadi ``SX`` function ``z = [R0 row-major (9), t0 (3), p] -> [cost, g (6),
    vec(H) (36)]`` evaluated at ``δ = 0`` (``g = Jᵀ r``, ``H = Jᵀ J``, ``J = ∂r/∂δ`` from
    ``casadi.jacobian``), called through ``Function.buffer()`` (≈1 µs a call instead of
    ≈35 µs through DM conversion). Not thread-safe: one buffer per structure.
    """

    def __init__(self, terms: Sequence[Residual]) -> None:
        self.structure = _structure(terms)
        self.function = _build_function(terms, f"grounding_{len(_EVALUATORS)}")
        n_p = sum(1 + len(t.params()) for t in terms)
        self._z = np.zeros(12 + n_p)
        self._out = np.zeros(43)
        assert self.function.nnz_out(0) == 43, "output must be dense for the buffer layout"
        buf, self._trigger = self.function.buffer()
        buf.set_arg(0, memoryview(self._z))
        buf.set_res(0, memoryview(self._out))
        self._buf = buf  # keeps the buffer alive

    def set_params(self, P: np.ndarray) -> None:
        self._z[12:] = P

    def __call__(self, R: np.ndarray, t: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        self._z[0:9] = R.reshape(9)
        self._z[9:12] = t
        self._trigger()
        o = self._out
        return float(o[0]), o[1:7].copy(), o[7:43].reshape(6, 6).T.copy()


def evaluator(terms: Sequence[Residual]) -> Evaluator:
    """The cached :class:`Evaluator` of the terms' structure (built on first use)."""
    key = _structure(terms)
    ev = _EVALUATORS.get(key)
    if ev is None:
        ev = _EVALUATORS[key] = Evaluator(terms)
    return ev


# ---- local solve ---------------------------------------------------------------------------
@dataclass
class _Local:
    R: np.ndarray
    t: np.ndarray
    cost: float
    H: np.ndarray
    iterations: int
    converged: bool


def local_solve(
    f: Evaluator, R: np.ndarray, t: np.ndarray, max_iterations: int = _MAX_ITERATIONS
) -> _Local:
    """Levenberg–Marquardt (Nielsen's damping update) on the re-linearised local twist."""
    cost, g, H = f(R, t)
    mu = 1e-6 * max(float(np.max(np.diag(H))), 1e-12)
    nu = 2.0
    converged = False
    it = 0
    eye = np.eye(6)
    while it < max_iterations:
        if cost <= 1e-28 or float(np.max(np.abs(g))) <= 1e-12 * (1.0 + math.sqrt(cost)):
            converged = True
            break
        it += 1
        step = np.linalg.solve(H + mu * eye, -g)
        R_new = R @ cayley_np(step[3:6])
        t_new = t + LENGTH_SCALE_M * (R @ step[0:3])
        cost_new, g_new, H_new = f(R_new, t_new)
        predicted = -(2.0 * float(step @ g) + float(step @ H @ step))
        if cost_new < cost:
            rho = (cost - cost_new) / max(predicted, 1e-300)
            small = cost - cost_new <= 1e-15 * cost and float(step @ step) <= 1e-20
            R, t, cost, g, H = R_new, t_new, cost_new, g_new, H_new
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if small:
                converged = True
                break
        else:
            if float(step @ step) <= 1e-24 * (1.0 + float(t @ t)):
                converged = True  # no representable improvement left
                break
            mu *= nu
            nu *= 2.0
    return _Local(R, t, cost, H, it, converged)


# ---- global stage --------------------------------------------------------------------------
def wahba_start(terms: Sequence[Residual]) -> tuple[np.ndarray, np.ndarray | None, bool]:
    """Closed-form global minimum of the point/vector-pair terms (weighted Wahba).

    Returns ``(R, t, unique)``; ``t`` is ``None`` when no term fixes a position.
    With point pairs ``(w_k, p_k, q_k)`` and vector pairs ``(u_i, a_i, b_i)``:
    ``t = q̄ - R p̄`` (weighted centroids) and ``R`` maximises ``tr(Rᵀ B)``,
    ``B = Σ w_k/L² (q_k - q̄)(p_k - p̄)ᵀ + Σ u_i b_i a_iᵀ`` (SVD with det correction).
    """
    pts = [pp for t in terms for pp in t.point_pairs() if pp[0] > 0.0]
    vecs = [vp for t in terms for vp in t.vector_pairs() if vp[0] > 0.0]
    B = np.zeros((3, 3))
    t_out: np.ndarray | None = None
    p_bar = q_bar = np.zeros(3)
    if pts:
        w = np.array([pp[0] for pp in pts])
        Pm = np.array([pp[1] for pp in pts])
        Qm = np.array([pp[2] for pp in pts])
        p_bar, q_bar = w @ Pm / w.sum(), w @ Qm / w.sum()
        B += ((Qm - q_bar) * (w / LENGTH_SCALE_M**2)[:, None]).T @ (Pm - p_bar)
    for u, a, b in vecs:
        B += u * np.outer(b, a)
    U, S, Vt = np.linalg.svd(B)
    dsign = 1.0 if np.linalg.det(U @ Vt) > 0.0 else -1.0
    R = U @ np.diag([1.0, 1.0, dsign]) @ Vt
    unique = S[0] > 0.0 and S[1] + dsign * S[2] > 1e-9 * S[0]
    if pts:
        t_out = q_bar - R @ p_bar
    return R, t_out, bool(unique)


def _sample_rotations(n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for q in rng.normal(size=(n, 4)):
        out.append(SE3.from_pos_quat(np.zeros(3), q).rotation)
    return out


def _translation_for(terms: Sequence[Residual], R: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    pts = [pp for t in terms for pp in t.point_pairs() if pp[0] > 0.0]
    if not pts:
        return fallback
    w = np.array([pp[0] for pp in pts])
    return w @ (np.array([pp[2] for pp in pts]) - np.array([pp[1] for pp in pts]) @ R.T) / w.sum()


# ---- reports / checks -----------------------------------------------------------------------
def _reports(terms: Sequence[Residual], T: SE3) -> tuple[TermReport, ...]:
    out = []
    for term in terms:
        v = term_value(term, T)
        e_t, e_r = term.errors(T)
        out.append(
            TermReport(term.name, term.kind, term.weight, v, term.units, term.weight * v, e_t, e_r)
        )
    return tuple(out)


def _free_directions(terms: Sequence[Residual]) -> list[np.ndarray]:
    free = []
    for term in terms:
        if isinstance(term, OrientationAlign) and term.free_axis is not None:
            u = np.zeros(6)
            u[3 + _AXIS_INDEX[term.free_axis]] = 1.0
            free.append(u)
    return free


def _null_directions(H: np.ndarray, free: list[np.ndarray]) -> list[np.ndarray]:
    """Undeclared null directions of ``H``: declared free rotations are added to ``H``."""
    lam, V = np.linalg.eigh(H)
    scale = max(float(lam[-1]), 0.0)
    if scale <= 0.0:
        return [V[:, i] for i in range(6)]
    Ha = H + scale * sum((np.outer(u, u) for u in free), np.zeros((6, 6)))
    lam, V = np.linalg.eigh(Ha)
    return [V[:, i] for i in range(6) if lam[i] <= RANK_RTOL * scale]


def _describe(n: np.ndarray) -> str:
    v, w = n[:3], n[3:]
    if np.linalg.norm(w) < 1e-6 * np.linalg.norm(v):
        d = v / np.linalg.norm(v)
        return f"translation along {np.round(d, 3).tolist()} (task frame)"
    d = w / np.linalg.norm(w)
    return f"rotation about {np.round(d, 3).tolist()} (task frame)"


# ---- entry point ------------------------------------------------------------------------------
def solve(
    terms: Sequence[Residual],
    *,
    warm_start: SE3 | None = None,
    tolerance: float = 1e-8,
    n_starts: int = 8,
    seed: int = 0,
    max_iterations: int = _MAX_ITERATIONS,
    closed_form_start: bool = True,
) -> GroundingResult:
    """Ground the task-frame anchor ``T_W_I`` from residual terms.

    Args:
        terms: the residual terms (see :mod:`costream_plan.grounding.residuals`).
        warm_start: previous anchor; if given, a single local solve starts there.
        tolerance: largest acceptable final cost (dimensionless; ``1e-8`` ≙ 1 µm / 1 µrad
            on one term). Raise it for noisy observations.
        n_starts: sampled rotations of the cold global stage (when it is needed).
        seed: seed of the sampled rotations (the solve is deterministic).
        max_iterations: iteration cap of each local solve.
        closed_form_start: start the cold stage from the closed-form (Wahba) solution;
            ``False`` leaves only the sampled rotations (an ablation for benchmarks).

    Returns:
        The accepted :class:`GroundingResult`.

    Raises:
        GroundingError: no terms, all weights zero, no convergence, cost above
            ``tolerance``, or a pose direction no term determines (and none declares free).
    """
    t_start = time.perf_counter()
    terms = tuple(terms)
    if n_starts < 0:
        raise ValueError(f"n_starts must be >= 0, got {n_starts}")
    if not terms:
        raise GroundingError("no_terms", "grounding problem has no residual terms")
    if all(t.weight == 0.0 for t in terms):
        names = ", ".join(t.name for t in terms)
        raise GroundingError("all_weights_zero", f"all residual weights are zero ({names})")

    if len(terms) == 1 and terms[0].kind == "frame_align":
        T = terms[0].T_W_target  # type: ignore[union-attr]
        return GroundingResult(
            T, 0.0, _reports(terms, T), 0, time.perf_counter() - t_start, True, "exact"
        )

    if warm_start is None and all(t.structure in WAHBA_REDUCIBLE for t in terms):
        # A unique closed-form (weighted Wahba) answer whose cost is already at machine
        # level needs no iterations — and no casadi import on `costream compile`.
        R_w, t_w, unique = wahba_start(terms)
        if unique and t_w is not None:
            T = SE3(R_w, t_w)
            cost = float(sum(t.weight * term_value(t, T) for t in terms))
            if cost <= 1e-3 * tolerance:
                return _snap_turns(
                    terms,
                    GroundingResult(
                        T,
                        cost,
                        _reports(terms, T),
                        0,
                        time.perf_counter() - t_start,
                        True,
                        "cold",
                        0,
                    ),
                )

    f = evaluator(terms)
    f.set_params(pack_params(terms))
    best: _Local | None = None
    method: GroundingMethod = "warm"
    iterations, runs = 0, 0
    if warm_start is not None:
        best = local_solve(
            f, np.array(warm_start.rotation), np.array(warm_start.translation), max_iterations
        )
        iterations, runs = best.iterations, 1
    if best is None or not (best.converged and best.cost <= tolerance):
        method = "cold"
        fallback_t = np.array(warm_start.translation) if warm_start else np.zeros(3)
        R_w, t_w, unique = wahba_start(terms)
        reducible = all(t.structure in WAHBA_REDUCIBLE for t in terms)
        starts = [(R_w, t_w if t_w is not None else fallback_t)] if closed_form_start else []
        if not starts or not (reducible and unique):
            starts += [
                (R, _translation_for(terms, R, fallback_t))
                for R in _sample_rotations(n_starts, seed)
            ]
        if not starts:  # closed_form_start=False and n_starts=0: still one start
            starts = [(R_w, t_w if t_w is not None else fallback_t)]
        for R0, t0 in starts:
            run = local_solve(f, R0, np.asarray(t0, dtype=float), max_iterations)
            iterations += run.iterations
            runs += 1
            if best is None or (run.converged, -run.cost) > (best.converged, -best.cost):
                best = run
            if best.converged and best.cost <= 1e-3 * tolerance:
                break
    assert best is not None
    T = SE3(best.R, best.t)
    result = GroundingResult(
        T,
        best.cost,
        _reports(terms, T),
        iterations,
        time.perf_counter() - t_start,
        best.converged,
        method,
        runs,
    )
    _check(terms, result, best.H, tolerance)
    return _snap_turns(terms, result)


def _snap_turns(terms: Sequence[Residual], result: GroundingResult) -> GroundingResult:
    """Land each free turn declared with a symmetry (``OrientationAlign.turn_symmetry_deg``)
    on the nearest symmetric turn of its target (:func:`costream_plan.symmetry.snap_turn`).
    A turn about a term's free axis leaves that term's cost unchanged."""
    T = result.T_W_I
    turned = False
    for t in terms:
        if isinstance(t, OrientationAlign) and t.free_axis and t.turn_symmetry_deg:
            k = _AXIS_INDEX[t.free_axis]
            R, delta = snap_turn(t.R_W_matrix, T.rotation, t.turn_symmetry_deg, k)
            if abs(delta) > 1e-9:
                T, turned = SE3(R, T.translation), True
    if not turned:
        return result
    cost = float(sum(t.weight * term_value(t, T) for t in terms))
    return replace(result, T_W_I=T, cost=cost, terms=_reports(terms, T))


def _check(terms: Sequence[Residual], result: GroundingResult, H: np.ndarray, tol: float) -> None:
    worst = result.worst_term()
    wname = worst.name if worst else None
    if not result.converged:
        raise GroundingError(
            "not_converged",
            f"grounding did not converge after {result.iterations} iterations "
            f"(cost {result.cost:.3g}; largest term '{wname}')",
            result,
            wname,
        )
    if result.cost > tol:
        assert worst is not None
        raise GroundingError(
            "cost_above_tolerance",
            f"grounding cost {result.cost:.3g} exceeds tolerance {tol:.3g}: term '{wname}' "
            f"({worst.kind}) contributes {worst.cost:.3g}; its constraints are inconsistent "
            f"with the others",
            result,
            wname,
        )
    null = _null_directions(H, _free_directions(terms))
    if null:
        what = "; ".join(_describe(n) for n in null)
        raise GroundingError(
            "degenerate",
            f"too few constraints to determine the anchor pose: {what} is free. Add a "
            f"keypoint or an axis term, or declare the symmetry with "
            f"OrientationAlign(free_axis=...)",
            result,
            None,
        )
