"""Joint-space feasibility of a compiled task: every stage's path, at its timing, within the
arm's joint position and speed limits.

Reachability (:mod:`costream_compiler.reachability`) asks whether each pose can be reached
at all; this module asks whether the arm can *follow* the stages' Cartesian paths one after
the other, as the runtime's Cartesian controller does — continuously, from the robot's start
configuration, with the redundancy resolved by a posture pull toward the calibration's
``home_q`` (the runtime's nullspace posture). A path that is reachable pose by pose can
still need joint speeds beyond the limits (a wrist that must flip on the way, a goal near a
singularity): the runtime's safety envelope would then stop the arm mid-stage.

The model, per control sample ``k`` (``dt`` = :data:`SAMPLE_DT_S`):

    q_{k+1} = q_k + J⁺ e_k + (I − J⁺J) · k_post (q_home − q_k)

with ``J⁺`` the damped pseudo-inverse of the geometric Jacobian and ``e_k`` the pose error
to the next sample (position, ``log(R_goal R(q)ᵀ)``), iterated until the TCP is within
:data:`TRACK_TOL_M`. The joint velocity is ``(q_{k+1} − q_k) / dt``.

For each stage the compiler then compares the peak ``|q̇_i| / q̇_max,i`` with the
calibration's ``safety_margin``; a stage above it is slowed uniformly (its motion's time
axis stretched by the factor needed, min-jerk shape kept) up to :data:`MAX_SLOWDOWN`, and
refused beyond that, or when a joint would leave its limits, with a located message.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from costream_compiler.stage_compiler import StageAdjust
from costream_plan.se3 import SE3, so3_log
from costream_plan.trajectory import SampledTrajectory

#: time between the samples at which the path is followed, s
SAMPLE_DT_S = 0.05
#: a sample is followed when the TCP is within this of it (the runtime's tolerance is 4 mm)
TRACK_TOL_M = 5e-4
TRACK_TOL_RAD = float(np.radians(0.3))
TRACK_ITERATIONS = 12
#: the posture pull toward home_q per sample (in the nullspace of the task)
POSTURE_GAIN = 0.05
DAMPING = 0.02
#: a stage is slowed by at most this factor before it is refused
MAX_SLOWDOWN = 4.0


@dataclass(frozen=True)
class StageJointPath:
    """How the arm follows one stage: peak speed ratio, the joint and time where it peaks."""

    peak_ratio: float  # max over the path of |dq_i| / dq_max_i
    joint: int  # 0-based joint index of the peak
    t_s: float  # time into the stage's motion of the peak
    min_limit_margin_rad: float  # smallest distance of any joint to its limit
    limit_joint: int
    tracked: bool  # every sample within the tracking tolerance
    worst_track_m: float
    q_end: np.ndarray


def follow(
    arm: object,
    q0: np.ndarray,
    poses_W: list[SE3],
    dt_s: float,
    q_home: np.ndarray,
    dq_max: np.ndarray,
) -> StageJointPath:
    """Follow TCP poses ``poses_W`` (one per ``dt_s``) from ``q0``; see the module docstring."""
    from costream_compiler.reachability import _batch_fk_jacobian

    q = np.asarray(q0, float).copy()
    lam2 = DAMPING**2 * np.eye(6)
    peak, peak_j, peak_k = 0.0, 0, 0
    margin, margin_j = np.inf, 0
    worst = 0.0
    for k, T in enumerate(poses_W):
        q_prev = q.copy()
        for it in range(TRACK_ITERATIONS):
            p, R, J = _batch_fk_jacobian(arm, q[None, :])  # type: ignore[arg-type]
            e = np.concatenate([T.translation - p[0], so3_log(T.rotation @ R[0].T)])
            if np.linalg.norm(e[:3]) < TRACK_TOL_M and np.linalg.norm(e[3:]) < TRACK_TOL_RAD:
                break
            Jk = J[0]
            Jp = Jk.T @ np.linalg.solve(Jk @ Jk.T + lam2, np.eye(6))
            dq = Jp @ e
            if it == 0:
                dq += (np.eye(7) - Jp @ Jk) @ (POSTURE_GAIN * (q_home - q))
            q = q + dq
        err = float(np.linalg.norm(e[:3]))
        worst = max(worst, err)
        if k > 0:
            r = np.abs(q - q_prev) / dt_s / dq_max
            j = int(np.argmax(r))
            if r[j] > peak:
                peak, peak_j, peak_k = float(r[j]), j, k
        lo = q - arm.q_min  # type: ignore[attr-defined]
        hi = arm.q_max - q  # type: ignore[attr-defined]
        m = np.minimum(lo, hi)
        j = int(np.argmin(m))
        if m[j] < margin:
            margin, margin_j = float(m[j]), j
    return StageJointPath(
        peak_ratio=peak,
        joint=peak_j,
        t_s=peak_k * dt_s,
        min_limit_margin_rad=margin,
        limit_joint=margin_j,
        tracked=worst <= 4e-3,
        worst_track_m=worst,
        q_end=q,
    )


def stage_poses_W(packet: dict, dt_s: float = SAMPLE_DT_S, stretch: float = 1.0) -> list[SE3]:
    """The stage's TCP poses in the world every ``dt_s`` along its motion (time stretched by
    ``stretch``)."""
    T_W_I = SE3.from_dict(packet["anchor"])
    m = packet["motion"]
    traj = SampledTrajectory(m["t"], m["pos"], m["quat_wxyz"])
    dur = float(traj.duration_s)
    n = max(2, int(np.ceil(dur * stretch / dt_s)) + 1)
    ts = np.linspace(0.0, dur, n)
    P, Q = traj.sample_many(ts)
    return [T_W_I @ SE3.from_pos_quat(P[i], Q[i]) for i in range(n)]


def follow_task(
    packets: list[dict], cal: object, q_start: np.ndarray, first: int = 0,
    q_first: np.ndarray | None = None,
) -> list[StageJointPath]:  # fmt: skip
    """:func:`follow` through the stages in order (from stage ``first``, entered at
    ``q_first``), a stage grounded on the current pose anchored where the one before ended,
    as the runtime anchors it."""
    from costream_compiler.reachability import Arm

    hw = cal.hardware  # type: ignore[attr-defined]
    # the hardware limits themselves (not the calibration's margin): the path may not
    # cross them, and how close it comes is what _ok judges against the margin
    arm = dataclasses.replace(
        Arm.from_calibration(cal),
        q_min=np.asarray(hw.joint_position_min_rad, float),
        q_max=np.asarray(hw.joint_position_max_rad, float),
    )
    q_home = np.asarray(cal.home_q, float)  # type: ignore[attr-defined]
    dq_max = np.asarray(hw.joint_velocity_limit_radps, float)
    q = np.asarray(q_start if q_first is None else q_first, float)
    out: list[StageJointPath] = []
    T_end: SE3 | None = None
    for k, packet in enumerate(packets):
        if k < first:
            continue
        poses = stage_poses_W(packet)
        if packet["grounding"]["source"] == "current_pose" and k > 0:
            T_end = T_end or SE3.from_dict(packets[k - 1]["goal_tcp_W"])
            shift = T_end @ poses[0].inverse()
            poses = [shift @ T for T in poses]
        posture = np.asarray(packet["controller"].get("nullspace_posture_q", q_home), float)
        r = follow(arm, q, poses, SAMPLE_DT_S, posture, dq_max)
        out.append(r)
        q, T_end = r.q_end, poses[-1]
    return out


#: turns tried about a free axis with no turn symmetry (a round bore), degrees
FREE_TURNS_DEG = (45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)


def _ok(r: StageJointPath, cal: object) -> bool:
    return (
        r.peak_ratio <= cal.safety_margin  # type: ignore[attr-defined]
        and r.min_limit_margin_rad >= cal.joint_limit_margin_rad  # type: ignore[attr-defined]
    )


def _first_bad(paths: list[StageJointPath], cal: object) -> int | None:
    return next((k for k, r in enumerate(paths) if not _ok(r, cal)), None)


def _score(paths: list[StageJointPath], cal: object) -> tuple[int, float, float]:
    """Larger is better: how far the task gets before a stage fails, then the smallest
    joint-limit margin, then the speed headroom."""
    bad = _first_bad(paths, cal)
    return (
        len(paths) if bad is None else bad,
        min(r.min_limit_margin_rad for r in paths),
        -max(r.peak_ratio for r in paths),
    )


def _turns(packet: dict) -> list[float]:
    """The anchor turns about z a stage's objective allows (degrees, 0 excluded)."""
    for term in packet["grounding"]["problem"]:
        if term.get("type") == "orientation_align" and term.get("free_axis") == "z":
            sym = term.get("turn_symmetry_deg")
            if sym is None:
                return list(FREE_TURNS_DEG)
            n = round(360.0 / float(sym))
            return [float(sym) * i for i in range(1, n)]
    return []


def make_followable(
    packets: list[dict],
    compile_with: Callable[[dict[int, StageAdjust]], list[dict]],
    cal: object,
    q_start: np.ndarray,
    notes: list[str],
    locate: Callable[..., object],
    stage_names: list[str],
) -> list[dict]:
    """The stages, turned about free axes and slowed where needed so that the arm can
    follow every one within its joint position and speed limits; raises InputError (a
    located diagnostic on the stage) when no turn and no slowdown up to
    :data:`MAX_SLOWDOWN` does (see the module docstring)."""
    from costream_compiler.errors import CostreamError, Diagnostic, InputError

    adjust: dict[int, StageAdjust] = {}
    postured: set[int] = set()
    paths = follow_task(packets, cal, q_start)
    for _ in range(2 * len(packets)):
        bad = _first_bad(paths, cal)
        if bad is None:
            return packets
        if paths[bad].min_limit_margin_rad >= cal.joint_limit_margin_rad:  # type: ignore[attr-defined]
            # only the speed is over: a slower stage is the least change
            slowed = _slower(bad, adjust, paths, compile_with, cal, q_start, notes, stage_names)
            if slowed is not None:
                adjust, packets, paths = slowed
                continue
        best = (_score(paths, cal), adjust, packets, paths)
        # 1. another turn of a free axis, on the failing stage or the ones leading to it
        for j in range(bad, -1, -1):
            if adjust.get(j, StageAdjust()).yaw_rad:
                continue  # turned already
            for deg in _turns(packets[j]):
                trial = {
                    **adjust,
                    j: dataclasses.replace(adjust.get(j, StageAdjust()), yaw_rad=np.radians(deg)),
                }
                try:
                    cand = compile_with(trial)
                except CostreamError:
                    continue
                q_j = _q_before(paths, j, q_start)
                cpaths = paths[:j] + follow_task(cand, cal, q_start, j, q_j)
                if _score(cpaths, cal) > best[0]:
                    best = (_score(cpaths, cal), trial, cand, cpaths)
        if best[1] is adjust and bad not in postured:
            # 2. another arm configuration: the redundancy pulled, from this stage on,
            # toward a configuration that reaches the stage's goal within the limits
            postured.add(bad)
            q_in = _q_before(paths, bad, q_start)
            for q_goal in goal_configurations(packets[bad], cal, q_in):
                trial = {
                    **adjust,
                    **{
                        j: dataclasses.replace(
                            adjust.get(j, StageAdjust()), posture_q=tuple(map(float, q_goal))
                        )
                        for j in range(bad, len(packets))
                    },
                }
                try:
                    cand = compile_with(trial)
                except CostreamError:
                    continue
                cpaths = paths[:bad] + follow_task(cand, cal, q_start, bad, q_in)
                if _score(cpaths, cal) > best[0]:
                    best = (_score(cpaths, cal), trial, cand, cpaths)
            if best[1] is not adjust:
                adjust, packets, paths = best[1], best[2], best[3]
                notes.append(
                    f"stage '{stage_names[bad]}' on: the arm's redundancy pulled toward "
                    "another configuration that reaches its goal, so that it follows the "
                    "task within its joint limits and speeds (joint_path.py)"
                )
                continue
        if best[1] is not adjust:
            turned = {
                k: a
                for k, a in best[1].items()
                if adjust.get(k, StageAdjust()).yaw_rad != a.yaw_rad
            }
            adjust, packets, paths = best[1], best[2], best[3]
            for k, a in turned.items():
                notes.append(
                    f"stage '{stage_names[k]}' turned {np.degrees(a.yaw_rad):.0f} deg about its "
                    "free axis: the arm then follows the task within its joint limits and "
                    "speeds (joint_path.py)"
                )
            continue
        # 4. slower, where only the speed is over (a joint limit does not move with time)
        slowed = _slower(bad, adjust, paths, compile_with, cal, q_start, notes, stage_names)
        if slowed is not None:
            adjust, packets, paths = slowed
            continue
        break
    bad = _first_bad(paths, cal)
    if bad is None:
        return packets
    r = paths[bad]
    hw = cal.hardware  # type: ignore[attr-defined]
    if r.min_limit_margin_rad < cal.joint_limit_margin_rad:  # type: ignore[attr-defined]
        m = r.min_limit_margin_rad
        why = (
            f"joint {r.limit_joint + 1} would go {-m:.2f} rad past its limit"
            if m < 0
            else f"joint {r.limit_joint + 1} comes within {m:.2f} rad of its limit "
            f"(the calibration keeps {cal.joint_limit_margin_rad:.2f} rad)"  # type: ignore[attr-defined]
        )
    else:
        why = (
            f"joint {r.joint + 1} at {r.peak_ratio:.2f}x its speed limit "
            f"({hw.joint_velocity_limit_radps[r.joint]:.2f} rad/s; at most "
            f"{cal.safety_margin:.2f}x), {r.t_s:.2f} s into the motion"  # type: ignore[attr-defined]
        )
    raise InputError(
        Diagnostic(
            f"stage '{stage_names[bad]}': the arm cannot follow its path from the stages "
            f"before it: {why}; no turn of a free axis and no slower timing (up to "
            f"{MAX_SLOWDOWN:g}x) avoids it. Move the target, or start from another robot "
            "configuration",
            locate(bad, "target") if packets[bad].get("target") else locate(bad, "execution"),
            code="joint-path",
        )
    )


def _q_before(paths: list[StageJointPath], j: int, q_start: np.ndarray) -> np.ndarray:
    return paths[j - 1].q_end if j > 0 else np.asarray(q_start, float)


#: IK restarts tried for another configuration at a stage's goal
GOAL_SEEDS = 24


def goal_configurations(
    packet: dict, cal: object, q_in: np.ndarray, n: int = 4
) -> list[np.ndarray]:
    """Up to ``n`` distinct configurations within the joint limits (less the calibration's
    margin) that put the TCP at the stage's goal, the nearest to ``q_in`` first."""
    from costream_compiler.reachability import Arm, _iterate

    arm = Arm.from_calibration(cal)
    goal = SE3.from_dict(packet["goal_tcp_W"])
    rng = np.random.default_rng(0)  # deterministic: the same task, the same candidates
    seeds = np.array(
        [q_in, np.asarray(cal.home_q, float)]  # type: ignore[attr-defined]
        + [rng.uniform(arm.q_min, arm.q_max) for _ in range(GOAL_SEEDS)]
    )
    found: list[np.ndarray] = []
    for q0 in seeds:
        r = _iterate(arm, goal, q0[None, :], 150)
        if r.ok and all(np.abs(r.q - f).max() > 0.3 for f in found):
            found.append(r.q)
    found.sort(key=lambda q: float(np.abs(q - q_in).max()))
    return found[:n]


def _slower(
    bad: int,
    adjust: dict[int, StageAdjust],
    paths: list[StageJointPath],
    compile_with: Callable[[dict[int, StageAdjust]], list[dict]],
    cal: object,
    q_start: np.ndarray,
    notes: list[str],
    stage_names: list[str],
) -> tuple[dict[int, StageAdjust], list[dict], list[StageJointPath]] | None:
    """Stage ``bad`` timed slower by what its peak joint speed needs (up to
    :data:`MAX_SLOWDOWN`), when only its speed is over; None when that does not do."""
    r = paths[bad]
    if r.min_limit_margin_rad < cal.joint_limit_margin_rad:  # type: ignore[attr-defined]
        return None
    was = adjust.get(bad, StageAdjust())
    slow = was.slowdown * r.peak_ratio / float(cal.safety_margin) * 1.1  # type: ignore[attr-defined]
    if slow > MAX_SLOWDOWN:
        return None
    trial = {**adjust, bad: dataclasses.replace(was, slowdown=slow)}
    cand = compile_with(trial)
    cpaths = paths[:bad] + follow_task(cand, cal, q_start, bad, _q_before(paths, bad, q_start))
    if not _ok(cpaths[bad], cal):
        return None
    notes.append(
        f"stage '{stage_names[bad]}' timed {slow:.2f}x slower: at its speed joint "
        f"{r.joint + 1} would need {r.peak_ratio:.2f}x its limit (joint_path.py)"
    )
    return trial, cand, cpaths
