"""Can the arm reach a TCP pose within its joint limits? Damped least-squares IK.

The compiler uses this to refuse stages whose motion leaves the arm's workspace (a bore
1.5 m away, a grasp from below the table) before any run: a plan the arm cannot follow
would otherwise run until its stage timeout and fail, or worse, end in ``motion_done``
at the nearest pose it could reach.

The kinematics are those of :mod:`costream_compiler.kinematics` (modified DH, Craig), with
the table and joint limits from the platform calibration. The geometric Jacobian of the TCP
(world-frame twist ``[v, w]``) has, for joint ``i`` with axis ``z_i`` through ``o_i``,

    J_i = [z_i × (p_tcp - o_i); z_i].

The solver iterates ``dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`` (``e`` = position error and the
rotation error ``log(R_goal R(q)ᵀ)``), clamps ``q`` into the limits shrunk by the
calibration's margin, and restarts from a few seeds (the warm start, the robot's start
configuration, the home configuration, fixed pseudo-random configurations) — enough to
find a solution whenever one exists for the targets a task produces, in ~1 ms each.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from costream_plan.se3 import SE3, so3_log

#: Reached means within these of the target (the runtime's motion tolerance is 4 mm).
POSITION_TOL_M = 1e-3
ROTATION_TOL_RAD = np.radians(1.0)
MAX_ITERATIONS = 150
WARM_ITERATIONS = 25
#: A restart that has not improved for this many iterations is stuck.
STALL_ITERATIONS = 8
DAMPING = 0.05
MAX_STEP_RAD = 0.3
#: Fixed pseudo-random restarts: a first round, and a larger one before giving up (a
#: local minimum must not make a reachable target look unreachable).
RANDOM_SEEDS_PER_ROUND = (12, 24)


@dataclass(frozen=True)
class Arm:
    """A 7-DoF arm: modified-DH table, TCP offset and joint limits (rad)."""

    a: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    flange_d: float
    tcp_offset_m: float
    q_min: np.ndarray
    q_max: np.ndarray
    hand_yaw_rad: float = -np.pi / 4

    @classmethod
    def from_calibration(cls, cal: object) -> Arm:
        """The arm of a :class:`costream_compiler.profiles.Calibration`, with its margin."""
        hw = cal.hardware  # type: ignore[attr-defined]
        margin = float(cal.joint_limit_margin_rad)  # type: ignore[attr-defined]
        return cls(
            np.asarray(hw.dh_a_m, float),
            np.asarray(hw.dh_d_m, float),
            np.asarray(hw.dh_alpha_rad, float),
            float(hw.flange_d_m),
            float(hw.tcp_offset_m),
            np.asarray(hw.joint_position_min_rad, float) + margin,
            np.asarray(hw.joint_position_max_rad, float) - margin,
            float(hw.hand_yaw_rad),
        )


@dataclass(frozen=True)
class IKResult:
    """Best configuration found and its remaining error to the target."""

    ok: bool
    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float


def tcp_pose(arm: Arm, q: Sequence[float] | np.ndarray) -> SE3:
    """Forward kinematics: the TCP pose in the base frame."""
    p, R, _ = _batch_fk_jacobian(arm, np.asarray(q, float)[None, :])
    return SE3(R[0], p[0])


def _batch_fk_jacobian(arm: Arm, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """TCP positions (S, 3), rotations (S, 3, 3) and geometric Jacobians (S, 6, 7) of a
    batch of configurations ``Q`` (S, 7); batched so that all restarts share one numpy pass."""
    S = len(Q)
    T = np.broadcast_to(np.eye(4), (S, 4, 4)).copy()
    Z = np.empty((S, 7, 3))
    O = np.empty((S, 7, 3))
    for i in range(7):
        ca, sa = np.cos(arm.alpha[i]), np.sin(arm.alpha[i])
        ct, st = np.cos(Q[:, i]), np.sin(Q[:, i])
        A = np.zeros((S, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 3] = ct, -st, arm.a[i]
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st * ca, ct * ca, -sa, -sa * arm.d[i]
        A[:, 2, 0], A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = st * sa, ct * sa, ca, ca * arm.d[i]
        A[:, 3, 3] = 1.0
        T = T @ A
        Z[:, i], O[:, i] = T[:, :3, 2], T[:, :3, 3]
    c, s = np.cos(arm.hand_yaw_rad), np.sin(arm.hand_yaw_rad)
    T_tcp = np.array(
        [
            [c, -s, 0.0, 0.0],
            [s, c, 0.0, 0.0],
            [0.0, 0.0, 1.0, arm.flange_d + arm.tcp_offset_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    T = T @ T_tcp
    p = T[:, :3, 3]
    r = p[:, None, :] - O
    Jv = np.stack(  # z × r written out: np.cross costs ~10x more on these tiny arrays
        [
            Z[..., 1] * r[..., 2] - Z[..., 2] * r[..., 1],
            Z[..., 2] * r[..., 0] - Z[..., 0] * r[..., 2],
            Z[..., 0] * r[..., 1] - Z[..., 1] * r[..., 0],
        ],
        axis=-1,
    )  # (S, 7, 3)
    J = np.concatenate([Jv, Z], axis=2).transpose(0, 2, 1)  # (S, 6, 7)
    return p, T[:, :3, :3], J


def _batch_rot_log(R: np.ndarray) -> np.ndarray:
    """so3_log of a batch of rotations (S, 3, 3) -> (S, 3)."""
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(cos)
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    out = np.empty_like(v)
    small = th < 1e-6
    near_pi = th > np.pi - 1e-3
    mid = ~(small | near_pi)
    out[small] = 0.5 * v[small]
    out[mid] = (th[mid] / (2.0 * np.sin(th[mid])))[:, None] * v[mid]
    for k in np.flatnonzero(near_pi):  # rare: the exact formula
        out[k] = so3_log(R[k])
    return out


def solve_ik(arm: Arm, goal: SE3, seeds: Sequence[np.ndarray]) -> IKResult:
    """A configuration within the joint limits that puts the TCP at ``goal``, if found.

    The first of ``seeds`` alone, then all of them with fixed pseudo-random
    configurations (:data:`RANDOM_SEEDS_PER_ROUND`; deterministic: the same targets always
    give the same answer), each batch iterating together.

    Returns:
        The solution found (``ok``) from the earliest seed that converged, else the
        closest configuration seen.
    """
    # the flange lies tcp_offset_m behind the TCP along its z; no configuration puts it
    # farther from the shoulder than the links' lengths added up (a cheap early answer)
    p_flange = goal.translation - goal.rotation[:, 2] * arm.tcp_offset_m
    shoulder = np.array([0.0, 0.0, arm.d[0]])
    links = np.hypot(arm.a[1:], arm.d[1:]).sum() + arm.flange_d
    if np.linalg.norm(p_flange - shoulder) > links:
        q0 = np.clip(np.asarray(seeds[0] if seeds else arm.q_min, float), arm.q_min, arm.q_max)
        miss = float(np.linalg.norm(p_flange - shoulder) - links)
        return IKResult(False, q0, miss, np.inf)
    if seeds:  # a warm start near the solution usually converges in a few steps alone
        r = _iterate(arm, goal, np.asarray(seeds[:1], float), WARM_ITERATIONS)
        if r.ok:
            return r
    best: IKResult | None = None
    for round_, n_random in enumerate(RANDOM_SEEDS_PER_ROUND):
        rng = np.random.default_rng(round_)
        randoms = [rng.uniform(arm.q_min, arm.q_max) for _ in range(n_random)]
        starts = [*seeds, *randoms] if round_ == 0 else randoms
        r = _iterate(arm, goal, np.array(starts, float), MAX_ITERATIONS)
        if r.ok:
            return r
        if best is None or r.position_error_m < best.position_error_m:
            best = r
    assert best is not None
    return best


def _dls_step(J: np.ndarray, e: np.ndarray, lam2: np.ndarray) -> np.ndarray:
    """Batched damped least squares ``Jᵀ (J Jᵀ + λ² I)⁻¹ e``."""
    JJt = J @ J.transpose(0, 2, 1) + lam2
    return (J.transpose(0, 2, 1) @ np.linalg.solve(JJt, e[:, :, None]))[:, :, 0]


def _iterate(arm: Arm, goal: SE3, Q: np.ndarray, iterations: int) -> IKResult:
    """Damped least squares from every row of ``Q`` at once; the first to converge wins.

    Joints at a limit that the step would push further out are frozen for that step (their
    Jacobian column zeroed and the step solved again), so the other joints make up the
    motion instead of the clamp eating it.
    """
    Q = np.clip(Q, arm.q_min, arm.q_max)
    p_goal, R_goal = goal.translation, goal.rotation
    lam2 = DAMPING**2 * np.eye(6)
    best_err = np.full(len(Q), np.inf)
    stalled = np.zeros(len(Q), int)
    best = IKResult(False, Q[0].copy(), np.inf, np.inf)
    for _ in range(iterations):
        p, R, J = _batch_fk_jacobian(arm, Q)
        e = np.concatenate([p_goal - p, _batch_rot_log(R_goal @ R.transpose(0, 2, 1))], 1)
        ep, er = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
        done = np.flatnonzero((ep < POSITION_TOL_M) & (er < ROTATION_TOL_RAD))
        if len(done):
            k = int(done[0])
            return IKResult(True, Q[k].copy(), float(ep[k]), float(er[k]))
        score = ep + 0.1 * er
        k = int(np.argmin(score))
        if score[k] < best.position_error_m + 0.1 * best.rotation_error_rad:
            best = IKResult(False, Q[k].copy(), float(ep[k]), float(er[k]))
        stalled = np.where(score < best_err - 1e-7, 0, stalled + 1)
        best_err = np.minimum(best_err, score)
        if np.all(stalled >= STALL_ITERATIONS):  # every restart is stuck in a local minimum
            break
        dq = _dls_step(J, e, lam2)
        blocked = ((arm.q_min + 1e-9 >= Q) & (dq < 0)) | ((arm.q_max - 1e-9 <= Q) & (dq > 0))
        if blocked.any():
            dq = _dls_step(J * ~blocked[:, None, :], e, lam2) * ~blocked
        step = np.max(np.abs(dq), axis=1, keepdims=True)
        dq *= np.minimum(1.0, MAX_STEP_RAD / np.maximum(step, 1e-12))
        Q = np.clip(Q + dq, arm.q_min, arm.q_max)
    return best
