"""Compile one stage: ground its anchor, build its nominal motion, resolve its packet.

Per stage k (paper Sec. 3.2–3.5):

1. **Anchor** ``T_W_I`` — the semantic behavior. A stage without residual terms anchors at
   its task frame exactly; with terms, the grounding solver minimises them, warm-started
   from the previous stage's anchor when the task frame is the same, else from the tool's
   pose at the stage start. ``current_pose`` grounding anchors at the stage's start TCP.
2. **Nominal motion** ``T_I_traj(t)`` — the predictive behavior: the execution template
   moves the *tool* frame (the TCP, or a part of the held object) in ``I``; the plan stores
   the TCP motion ``T_I_tcp(t) = T_I_tool(t) · T_tool_tcp`` sampled finely enough that
   interpolation stays within the calibration's resolution.
3. **Packet** ``U^k`` — the controller compiler (:mod:`controller_compiler`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from costream_compiler import controller_compiler as cc
from costream_compiler.errors import Diagnostic, InputError
from costream_compiler.feasibility import pad_chord, support
from costream_compiler.frames import FrameResolver
from costream_compiler.profiles import Calibration, ControllerProfile, GuardProfile
from costream_compiler.schema.stage import StageBase
from costream_plan.se3 import SE3
from costream_runtime.gripper import CLOSING_AXIS_TCP  # a Franka Hand fact, numpy only


@dataclass
class HeldObject:
    object_id: str
    grasp: str
    T_obj_tcp: SE3  # grasp frame: TCP pose in the object frame


def _grasp_force_n(res: Any, stage: StageBase) -> float | None:
    """The grip force the Scene Summary states for the grasp a closing stage takes."""
    if stage.gripper != "close":
        return None
    obj_id, _, part = (getattr(stage, "target", None) or "").partition(".")
    obj = res.objects.get(obj_id)
    g = next((g for g in (obj.grasps if obj else ()) if g.id == part), None)
    return None if g is None else g.force_n


def _held_width_m(res: Any, held: HeldObject | None) -> float | None:
    """How wide the held part is between the fingers (its longest chord along the closing
    axis through the pads); None with nothing held or for a mesh part."""
    obj = res.objects.get(held.object_id) if held is not None else None
    if obj is None or obj.geometry.type == "mesh":
        return None
    return pad_chord(obj.geometry, held.T_obj_tcp) or None


@dataclass
class StageContext:
    """What the compiler knows entering a stage (nominal, from the stages before)."""

    T_W_tcp: SE3
    held: HeldObject | None
    prev_task_frame: str | None
    prev_anchor: SE3 | None


@dataclass(frozen=True)
class StageAdjust:
    """What the joint-space check (:mod:`costream_compiler.joint_path`) asks of a stage.

    ``yaw_rad``: the anchor turned about its own z, for a stage whose objective leaves that
    turn free (``orientation_align`` with ``free_axis: z``; a multiple of the cavity's turn
    symmetry); ``slowdown``: the stage's motion timed that many times slower (speed limits
    divided by it, accelerations by its square)."""

    yaw_rad: float = 0.0
    slowdown: float = 1.0
    #: the controller's nullspace posture (the configuration the arm's redundancy is
    #: pulled toward during the stage); None: the calibration's home_q
    posture_q: tuple[float, ...] | None = None


def _rz(theta: float) -> np.ndarray:
    c, s_ = np.cos(theta), np.sin(theta)
    return np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])


def free_yaw(stage: StageBase) -> bool:
    """Does the stage's objective leave the anchor's turn about z free?"""
    return any(
        t.type == "orientation_align" and getattr(t, "free_axis", None) == "z"
        for t in (stage.objective.residuals or ())
    )


def _target(ref: str, res: FrameResolver) -> dict[str, Any]:
    """A frame reference as ``{object, T_obj_target}`` (object None: a world-fixed frame)."""
    obj_id = ref.partition(".")[0]
    if obj_id in res.objects:
        return {"object": obj_id, "T_obj_target": res.part_in_object(ref).as_dict()}
    return {"object": None, "T_obj_target": res.pose(ref).as_dict()}


def grounding_problem(stage: StageBase, task_frame: str, res: FrameResolver) -> list[dict]:
    """The stage's objective Φ as stored term records (see ``grounding.problem``)."""
    if not stage.objective.residuals:
        return [{"type": "frame_align", "weight": 1.0, "target": _target(task_frame, res)}]
    out = []
    for term in stage.objective.residuals:
        d = term.model_dump()
        d["target"] = _target(term.target, res)
        if d["type"] == "orientation_align" and d.get("free_axis") == "z":
            sym = _turn_symmetry_deg(term.target, res)
            if sym is not None:
                d["turn_symmetry_deg"] = sym
        out.append(d)
    return out


def _affordance(ref: str | None, res: FrameResolver) -> Any | None:
    """The affordance ``<object>.<affordance>`` names, or None (no such part, or a frame
    that is not an object's affordance)."""
    obj_id, _, part = (ref or "").partition(".")
    obj = res.objects.get(obj_id)
    return next((a for a in obj.affordances if a.id == part), None) if obj and part else None


def _floor_depth_m(ref: str | None, res: FrameResolver) -> float | None:
    """How deep into a cavity affordance a part meets what stops it: the floor of a bore,
    slot or socket with a ``depth``, or a latching slot's spring seat (its depth less the
    latch's travel); None for any other target."""
    aff = _affordance(ref, res)
    if aff is None or aff.type not in ("bore", "slot", "socket") or not aff.depth:
        return None
    latch = getattr(aff, "latch", None)
    return float(aff.depth) - (float(latch.travel) if latch is not None else 0.0)


def _turn_symmetry_deg(ref: str, res: FrameResolver) -> float | None:
    """The turn symmetry about z of a cavity affordance (90 square slot, 180 rectangular);
    None where the turn is free (a round bore) or the target states no cavity shape."""
    from costream_plan.symmetry import yaw_symmetry_deg

    aff = _affordance(ref, res)
    sym = yaw_symmetry_deg(aff.model_dump()) if aff is not None else None
    return sym if sym is not None and sym < 360.0 else None


def _lateral_search(
    stage: StageBase,
    res: FrameResolver,
    held: HeldObject | None,
    T_tool_tcp: SE3,
    goal_tool: SE3,
    locate,  # type: ignore[no-untyped-def]
) -> dict[str, Any]:
    """The lateral search of a ``search_retry`` rule (``LateralSearch`` in the plan).

    Its axis is the task frame's lateral direction across the fingers' closing axis: the
    fingers centre the part along the closing axis, so what the grasp leaves unknown lies
    across it (along a card's length, a peg's face). Its step is the cavity's capture
    range along that axis: its chamfer plus the play the part leaves there, so that
    neighbouring attempts' capture ranges meet.
    """
    i = next(k for k, r in enumerate(stage.recovery) if r.action == "search_retry")
    where = locate("recovery", i, "action")
    ref = stage.frames.task_frame or getattr(stage, "target", None) or ""
    aff = _affordance(ref, res)
    if held is None:
        raise InputError(Diagnostic(
            f"stage '{stage.name}': search_retry searches for a cavity with a held part, "
            "but the robot holds nothing here", where, code="search",
            choices=["back_off_retry", "reground", "safe_stop"],
        ))  # fmt: skip
    if aff is None or aff.type not in ("bore", "slot"):
        raise InputError(Diagnostic(
            f"stage '{stage.name}': search_retry needs a cavity as its task frame (a bore or a "
            f"slot); '{ref}' is {'not an affordance' if aff is None else 'a ' + aff.type}",
            where, code="search", choices=["back_off_retry", "reground", "safe_stop"],
        ))  # fmt: skip
    R_I_tcp = goal_tool.rotation @ T_tool_tcp.rotation
    c = R_I_tcp @ CLOSING_AXIS_TCP
    if float(np.hypot(c[0], c[1])) < 0.5:  # closing along the insertion axis: no preference
        a = np.array([1.0, 0.0, 0.0])
    else:
        a = np.array([-c[1], c[0], 0.0]) / float(np.hypot(c[0], c[1]))
    R_I_obj = R_I_tcp @ held.T_obj_tcp.rotation.T
    half_part = support(res.objects[held.object_id].geometry, R_I_obj, a)
    if aff.type == "bore":
        half_span = float(aff.diameter) / 2.0
    else:
        w, ln = float(aff.width), float(aff.length)
        half_span = 0.5 * (abs(float(a[0])) * w + abs(float(a[1])) * ln)
    play = 0.0 if half_part is None else max(0.0, half_span - half_part)
    step = float(aff.chamfer or 0.0) + play
    if step < 1e-4:
        raise InputError(Diagnostic(
            f"stage '{stage.name}': search_retry has no capture range to step by: '{ref}' "
            f"states no chamfer and leaves the held part {play * 1e3:.2f} mm of play across "
            "the search axis", where, code="search",
            choices=["back_off_retry", "reground", "safe_stop"],
        ))  # fmt: skip
    return {"axis_I": [round(float(v), 9) for v in a], "step_m": round(step, 6)}


def _no_solve(method: str, source: str, frame: str | None, problem: list) -> dict[str, Any]:
    """The grounding record of an anchor that needed no solve (taken as it is)."""
    return {
        "method": method,
        "source": source,
        "frame": frame,
        "converged": True,
        "cost": 0.0,
        "iterations": 0,
        "tolerance": 0.0,
        "terms": [],
        "problem": problem,
    }


def _ground(
    stage: StageBase, res: FrameResolver, ctx: StageContext, T_W_tool: SE3, locate
) -> tuple[SE3, dict[str, Any]]:  # type: ignore[no-untyped-def]
    task_frame = stage.frames.task_frame or getattr(stage, "target", None)
    if stage.frames.grounding == "current_pose" or task_frame is None:
        return ctx.T_W_tcp, _no_solve("current_pose", "current_pose", None, [])
    from costream_plan.grounding import problem as gp

    problem = grounding_problem(stage, task_frame, res)
    if not stage.objective.residuals:
        return res.pose(task_frame), _no_solve("exact", stage.frames.grounding, task_frame, problem)
    from costream_plan import grounding as g

    terms = gp.build_terms(problem, res.pose)
    if ctx.prev_task_frame == task_frame:
        warm = ctx.prev_anchor  # stage to stage on the same task frame
    elif gp.has_full_orientation(problem):
        warm = None  # orientation fully determined: a cold (closed-form) solve is exact
    else:
        warm = T_W_tool  # a free rotation stays where the tool already is
    tol = {"tight": 1e-8, "medium": 1e-5, "loose": 1e-3}[stage.objective.tolerance]
    try:
        r = g.solve(terms, warm_start=warm, tolerance=tol)
    except g.GroundingError as e:
        raise InputError(
            Diagnostic(
                f"grounding of stage '{stage.name}' failed: {e}",
                locate("objective", "residuals"),
                code="grounding",
            )
        ) from None
    report = {
        "method": r.method,
        "source": stage.frames.grounding,
        "frame": task_frame,
        "converged": bool(r.converged),
        "cost": float(f"{r.cost:.3e}"),
        "iterations": int(r.iterations),
        "tolerance": tol,
        "terms": [
            {"name": t.name, "weight": t.weight, "value": float(f"{t.value:.3e}"), "units": t.units}
            for t in r.terms
        ],
        "problem": problem,
    }
    return r.T_W_I, report


def _contact_spiral_geometry(stage: StageBase, res: FrameResolver, cal: Calibration) -> Any:
    """The insertion geometry (insertion_strategy.py) of a stage's held tool and cavity."""
    from costream_compiler.insertion_strategy import insertion_geometry

    tool = stage.frames.tool
    target = getattr(stage, "target", None) or stage.frames.task_frame or ""
    part = res.objects.get(tool.partition(".")[0])
    host = res.objects.get(target.partition(".")[0])
    aff = _affordance(target, res)
    if part is None or host is None or aff is None or "." not in tool:
        return None
    return insertion_geometry(part, res.part_in_object(tool), host, aff, cal)


def _contact_spiral(
    stage: StageBase, T_I_tool_start: SE3, res: FrameResolver, cal: Calibration, locate
) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    """The contact spiral's geometry from the cavity (insertion_strategy.py): its radius
    the lateral uncertainty, its pitch below twice the capture range, on the face pressed
    by less than the no_progress guard's advance (so the stall timer does not run while
    the part slides on the face under the force target)."""
    g = _contact_spiral_geometry(stage, res, cal)
    if g is None:
        raise InputError(
            Diagnostic(
                f"stage '{stage.name}': a contact_spiral needs a cavity target (bore, slot or "
                "socket with its size) and a held part whose cross-section is known",
                locate("execution", "params", "search"),
                code="motion",
            )
        )
    radius, pitch = g.spiral(cal)
    press = min(float(cal.search["contact_press_m"]), 0.5 * cal.no_progress_min_advance_m)
    return {
        "search_radius_m": radius,
        "search_pitch_m": pitch,
        "contact_m": -float(T_I_tool_start.translation[2]) + press,
        "spiral_speed_mps": float(cal.search["contact_spiral_speed_mps"]),
    }


def _limits(stage: StageBase, cal: Calibration, slowdown: float = 1.0):  # type: ignore[no-untyped-def]
    from costream_compiler.motion.timing import MotionLimits

    s = cal.speed[stage.execution.speed]
    lim = MotionLimits(
        v_max_mps=s.v_mps,
        a_max_mps2=s.a_mps2,
        w_max_radps=s.w_radps,
        alpha_max_radps2=s.alpha_radps2,
    )
    return lim if slowdown == 1.0 else lim.scaled(1.0 / slowdown)


def _motion(
    stage: StageBase,
    T_I_tool_start: SE3,
    T_W_I: SE3,
    cal: Calibration,
    res: FrameResolver,
    locate,
    task_dir,
    contact_speed_mps: float | None = None,
    slowdown: float = 1.0,
):  # type: ignore[no-untyped-def]
    """The tool's nominal motion in I and its nominal goal (where the next stage starts).
    ``contact_speed_mps``: the fastest a guarded descent may meet its contact (the
    calibration's figure for the stage's force limit; None: the template's default)."""
    from costream_compiler.motion import templates as mt

    p = stage.execution.params
    lim = _limits(stage, cal, slowdown)
    name = stage.execution.template
    dwell = cal.dwell_s[p.dwell or "short"]
    if name == "min_jerk_to":
        if stage.kind == "home":  # type: ignore[attr-defined]
            from costream_compiler.kinematics import calibrated_tcp_pose

            goal = T_W_I.inverse() @ calibrated_tcp_pose(np.array(cal.home_q), cal)
        elif stage.kind == "retreat":  # type: ignore[attr-defined]
            goal = T_I_tool_start @ SE3.from_translation([0, 0, -(p.retreat_m or 0.0)])
        else:
            goal = SE3.from_translation([0.0, 0.0, -(p.standoff_m or 0.0)])
        m = mt.min_jerk_to(T_I_tool_start, goal, lim)
    elif name == "guarded_descent":
        # the contact is expected at depth_m into the target (a part set into a pocket
        # meets the pocket's floor); default at the target frame itself
        goal = SE3.from_translation([0.0, 0.0, p.depth_m or 0.0])
        over = (
            p.overshoot_m
            if p.overshoot_m is not None
            else (0.0 if stage.kind == "grasp" else cal.overshoot_m)
        )  # type: ignore[attr-defined]
        kw = {} if contact_speed_mps is None else {"max_contact_speed_mps": contact_speed_mps}
        m = mt.guarded_descent(T_I_tool_start, goal, lim, overshoot_m=over, **kw)
    elif name == "insertion":
        depth = p.depth_m or 0.0
        goal = SE3.from_translation([0.0, 0.0, depth])
        s = cal.search
        kw: dict[str, Any] = {
            "search_radius_m": s["spiral_radius_m"],
            "search_pitch_m": s["spiral_pitch_m"],
            "wiggle_amplitude_rad": s["wiggle_amplitude_rad"],
        }
        if p.search == "contact_spiral":
            kw |= _contact_spiral(stage, T_I_tool_start, res, cal, locate)
            # onto the face at the calibration's gentlest contact speed
            kw["contact_speed_mps"] = min((cal.contact_speed_mps or {"": 0.01}).values())
        m = mt.insertion(
            T_I_tool_start,
            depth - float(T_I_tool_start.translation[2]) + cal.insertion_overtravel_m,
            lim,
            search=p.search,
            **kw,
        )
    elif name == "press_and_hold":
        # the press starts where the part meets what it presses (depth_m into the target:
        # a board seated in a slot presses on from there); default at the target frame
        goal = SE3.from_translation([0.0, 0.0, p.depth_m or 0.0])
        depth = cal.overshoot_m if p.press_depth_m is None else p.press_depth_m  # 0 is valid
        m = mt.press_and_hold(T_I_tool_start, goal, depth, dwell, lim)
    elif name == "lift":
        up_I = T_W_I.rotation.T @ np.array([0.0, 0.0, 1.0])
        m = mt.lift(T_I_tool_start, p.height_m or 0.0, lim, up_I)
        goal = m.end
    elif name == "transfer":
        up_I = T_W_I.rotation.T @ np.array([0.0, 0.0, 1.0])
        goal = SE3.from_translation([0.0, 0.0, -(p.standoff_m or 0.0)])
        m = mt.transfer(T_I_tool_start, goal, p.clearance_m or 0.05, lim, up_I)
    elif name == "coverage":
        if p.region_m is None or p.lane_spacing_m is None:
            raise InputError(
                Diagnostic(
                    "template 'coverage' needs params region_m and lane_spacing_m",
                    locate("execution", "params"),
                    code="schema",
                )
            )
        m = mt.coverage(T_I_tool_start, tuple(p.region_m), p.lane_spacing_m, lim, p.pattern)
        goal = m.end
    elif name == "release_retreat":
        m = mt.release_retreat(T_I_tool_start, p.retreat_m or 0.0, lim, dwell_s=dwell)
        goal = m.end
    elif name == "hold":
        m = mt.hold(T_I_tool_start, dwell)
        goal = T_I_tool_start
    elif name == "keypoint_track":
        if not p.track_file:
            raise InputError(
                Diagnostic(
                    "template 'keypoint_track' needs params.track_file",
                    locate("execution", "params"),
                    code="schema",
                )
            )
        m, goal = _track_motion(
            stage, p.track_file, T_I_tool_start, T_W_I, res, locate, task_dir, lim
        )
    else:  # pragma: no cover - the schema's Literal prevents this
        raise AssertionError(name)
    return m, goal


def _track_motion(stage, track_file, T_I_tool_start, T_W_I, res, locate, task_dir, lim):  # type: ignore[no-untyped-def]
    """Lift keypoint tracks of the held object (e.g. from a video world model) to the tool's
    motion in I. Frame 0 of the tracks is the object where this stage starts; the lifted
    motion is re-anchored at the exact start pose with a short min-jerk join."""
    from costream_compiler.motion import keypoint_tracks as kt
    from costream_compiler.motion import templates as mt
    from costream_compiler.motion.trajectory import Motion

    path = (task_dir / track_file).resolve()
    if not path.is_relative_to(task_dir.resolve()):
        raise InputError(
            Diagnostic(
                f"track file '{track_file}' leaves the task's folder",
                locate("execution", "params", "track_file"),
                code="path-escape",
            )
        )
    tool = stage.frames.tool
    T_obj_tool = res.part_in_object(tool) if tool != "tcp" else SE3.identity()
    T_W_obj0 = T_W_I @ T_I_tool_start @ T_obj_tool.inverse()
    try:
        tracks = kt.load_tracks(path)
        m = kt.lift_tracks(tracks, T_W_I, T_W_obj0, T_obj_tcp=T_obj_tool, limits=lim)
    except kt.TrackFileError as e:
        raise InputError(
            Diagnostic(str(e), locate("execution", "params", "track_file"), code="track-file")
        ) from None
    d_m, d_rad = T_I_tool_start.distance(m.start)
    if d_m > 1e-6 or d_rad > 1e-6:
        m = Motion.concatenate([mt.min_jerk_to(T_I_tool_start, m.start, lim), m])
    return m, m.end


def _right_multiply(motion, T_tool_tcp: SE3):  # type: ignore[no-untyped-def]
    """The motion of the TCP given the tool's motion: ``T_I_tcp(t) = T_I_tool(t) T_tool_tcp``."""
    import dataclasses

    from costream_compiler.motion.trajectory import Motion
    from costream_plan.quat import qmul, qrotate

    if T_tool_tcp.allclose(SE3.identity(), atol=1e-15):
        return motion
    t_off, q_off = np.asarray(T_tool_tcp.translation), T_tool_tcp.quat_wxyz

    def wrap(fn):  # type: ignore[no-untyped-def]
        def evaluate(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            P, Q = fn(tau)
            return P + qrotate(Q, np.broadcast_to(t_off, P.shape)), qmul(Q, q_off)

        return evaluate

    pieces = tuple(
        dataclasses.replace(pc, evaluate=wrap(pc.evaluate), keep_grid=False) for pc in motion.pieces
    )
    return Motion(pieces, motion.max_interp_error_m, motion.max_interp_error_rad)


def compile_stage(
    index: int,
    stage: StageBase,
    ctx: StageContext,
    res: FrameResolver,
    cal: Calibration,
    ctrl: ControllerProfile,
    guard: GuardProfile,
    locate,
    task_dir,
    adjust: StageAdjust | None = None,
) -> tuple[dict[str, Any], StageContext]:  # type: ignore[no-untyped-def]
    # ---- tool frame ------------------------------------------------------------------
    tool = stage.frames.tool
    if tool == "tcp":
        T_tool_tcp = SE3.identity()
    else:
        obj_id = tool.partition(".")[0]
        if ctx.held is None or ctx.held.object_id != obj_id:
            held = ctx.held.object_id if ctx.held else "nothing"
            raise InputError(
                Diagnostic(
                    f"stage '{stage.name}' moves tool '{tool}' but the robot holds {held} here",
                    locate("frames", "tool"),
                    choices=["tcp"] + ([f"{ctx.held.object_id}.<part>"] if ctx.held else []),
                    code="not-held",
                )
            )
        T_tool_tcp = res.part_in_object(tool).inverse() @ ctx.held.T_obj_tcp
    T_W_tool = ctx.T_W_tcp @ T_tool_tcp.inverse()

    # ---- anchor (semantic) and motion (predictive) -------------------------------------
    T_W_I, grounding = _ground(stage, res, ctx, T_W_tool, locate)
    adjust = adjust or StageAdjust()
    if adjust.yaw_rad and free_yaw(stage):
        # the objective leaves the turn about the task frame's z free: the joint-space
        # check chose another turn than the one nearest the tool's (see joint_path.py)
        T_W_I = T_W_I @ SE3.from_rotation(_rz(adjust.yaw_rad))
    T_I_tool_start = T_W_I.inverse() @ T_W_tool
    try:
        v_contact = (cal.contact_speed_mps or {}).get(guard.force_limit)
        motion_tool, goal_tool = _motion(
            stage,
            T_I_tool_start,
            T_W_I,
            cal,
            res,
            locate,
            task_dir,
            v_contact,
            adjust.slowdown,
        )
    except ValueError as e:  # a template refused its geometry (e.g. descent off its axis)
        raise InputError(
            Diagnostic(
                f"stage '{stage.name}': template '{stage.execution.template}' cannot plan "
                f"this motion: {e}",
                locate("execution", "template"),
                code="motion",
            )
        ) from None
    motion_tcp = _right_multiply(motion_tool, T_tool_tcp).resample(
        max_interp_error_m=cal.motion_resolution["max_interp_error_m"]
    )
    T_W_tcp_goal = T_W_I @ goal_tool @ T_tool_tcp

    # ---- gripper state ---------------------------------------------------------------
    held_after = ctx.held
    if stage.gripper == "close":
        target = getattr(stage, "target", None)
        obj_id, _, part = (target or "").partition(".")
        if obj_id in res.objects and part:
            held_after = HeldObject(obj_id, part, res.part_in_object(target))
    elif stage.gripper == "open":
        held_after = None

    # ---- packet (controller compiler) ------------------------------------------------
    duration = float(motion_tcp.duration_s)
    # a contact spiral puts the part on the face first: that touch measures the mouth
    # (contact localisation), within the lateral uncertainty's reach of the plane
    touch_window_m = None
    if (
        stage.execution.template == "insertion"
        and stage.execution.params.search == "contact_spiral"
    ):
        g = _contact_spiral_geometry(stage, res, cal)
        # only a sharp mouth: with a chamfer the first touch is on the chamfer, below the
        # face, and would be taken for the mouth (a part ended 0.9 mm too deep)
        if g is not None and g.chamfer_m == 0.0:
            touch_window_m = float(g.uncertainty_m)
    bounds = cc.compile_bounds(stage, guard, cal, duration)
    depth = stage.execution.params.depth_m
    packet: dict[str, Any] = {
        "index": index,
        "name": stage.name,
        "kind": stage.kind,  # type: ignore[attr-defined]
        "description": stage.description,
        "relation": stage.objective.relation,
        "target": getattr(stage, "target", None),
        "task_frame": stage.frames.task_frame or getattr(stage, "target", None),
        "tool": tool,
        "grounding": grounding,
        "anchor": T_W_I.as_dict(),
        "T_tool_tcp": T_tool_tcp.as_dict(),
        "start_tcp_W": ctx.T_W_tcp.as_dict(),
        "goal_tcp_W": T_W_tcp_goal.as_dict(),
        "goal_tool_I": goal_tool.as_dict(),
        "motion": {
            "template": stage.execution.template,
            "speed": stage.execution.speed,
            "duration_s": round(duration, 6),
            "path_length_m": round(float(motion_tcp.path_length_m), 6),
            "peak_linear_speed_mps": round(float(motion_tcp.peak_linear_speed_mps), 6),
            "peak_angular_speed_radps": round(float(motion_tcp.peak_angular_speed_radps), 6),
            **motion_tcp.to_json(),
        },
        "controller": (controller := cc.compile_controller(stage, ctrl, cal, adjust.posture_q)),
        "bounds": bounds,
        "guards": cc.compile_guards(
            stage,
            bounds,
            cal,
            depth,
            controller["force_target"],
            _held_width_m(res, ctx.held or held_after),
            _floor_depth_m(getattr(stage, "target", None), res),
            touch_window_m,
        ),
        "recovery": cc.compile_recovery(
            stage,
            guard,
            cal,
            search=_lateral_search(stage, res, ctx.held, T_tool_tcp, goal_tool, locate)
            if any(r.action == "search_retry" for r in stage.recovery)
            else None,
        ),
        "composition": cc.compile_composition(stage, cal),
        "gripper": cc.compile_gripper(stage, cal, _grasp_force_n(res, stage)),
        "held_object": None
        if held_after is None
        else {
            "id": held_after.object_id,
            "grasp": held_after.grasp,
            "T_obj_tcp": held_after.T_obj_tcp.as_dict(),
        },
    }
    task_frame = packet["task_frame"]
    return packet, StageContext(T_W_tcp_goal, held_after, task_frame, T_W_I)
