"""The trust check on a plan's own content: where it moves, what it holds, what guards it.

The safety envelope (:mod:`costream_runtime.envelope`) bounds every *number* of a plan; a
resealed plan inside it can still send the hand into a fixture, below the table or open
the hand under a lifted part. What can be judged from the plan's own Scene Summary,
without the compiler, is checked here, one line per offending field:

* **where the hand goes**: the commanded TCP (the anchor applied to each motion sample)
  and, while a part is held by a tool frame, that frame (``TCP · T_tool_tcp⁻¹``, the
  drill bit's tip) are not inside a solid fixed object nor below the table top (z = 0),
  beyond :data:`FREE_TOL_M`. A stage's *planned* contact is allowed more,
  :data:`CONTACT_TOL_M` (a guarded descent's overshoot), and only on its own target
  object: a stage whose motion ends in contact (:data:`CONTACT_TEMPLATES`), that goes into
  its target or that pushes presses on what it names, and carries an excess-force guard
  (below). A min-jerk approach is not a planned contact. A stage
  that goes *into* its target (:data:`INTO_RELATIONS`: an insertion, a place into or onto
  a socket, a press on a button) may enter that affordance's open volume (a ``bore``,
  ``slot`` or ``socket`` within its mouth and chamfer down to its depth, a button's travel);
  inside the fixture's solid outside the cavity it may not, nor may any other stage (an
  approach that dives into the bore it aligns with is refused);
* **the tool offset**: ``T_tool_tcp`` is the identity for the bare hand (tool ``tcp``);
  a tool frame lies on the part the stage holds, the TCP and the tool frame within that
  part's extent (:data:`PART_MARGIN_M`), and a named affordance or grasp where the scene
  has it;
* **the hand**: no stage opens the gripper while it holds a part, and no stage holds a part
  after an opening without a grasp (a ``close``) in between;
* **the guards**: every stage that approaches or touches carries an ``excess_force``
  guard; stage kinds and relations are the compiler's vocabulary;
* **the grounding**: the grounding problem's targets are objects of the scene, and the
  anchor satisfies its ``frame_align`` and ``point_align`` terms (:data:`FRAME_TOL_M`,
  :data:`FRAME_TOL_RAD`: the compiler solves them exactly), so an anchor moved without its
  problem, or a problem a ``reground`` would solve elsewhere, is refused;
* **continuity**: each stage starts where the one before ends (within
  :data:`CONTACT_TOL_M`: a guarded descent's overshoot is not where the next stage starts);
* **the scene**: geometry the world builder can make from the plan alone
  (:mod:`costream_runtime.scene_checks`).

It imports numpy and the plan model only (no compiler, no mujoco).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from costream_plan.model import Plan, Stage
from costream_plan.se3 import SE3
from costream_runtime.scene_checks import mesh_half_extent, scene_problems, short

#: The compiler's stage kinds and relations (costream_compiler/schema/stage.py).
STAGE_KINDS = (
    "move_free", "pre_grasp", "grasp", "lift", "transfer", "approach", "insert", "press",
    "place", "wipe", "release", "retreat", "home",
)  # fmt: skip
RELATIONS = (
    "reach", "grasp", "lift", "carry", "align", "insert_into", "press_on", "place_on",
    "place_in", "wipe_over", "release", "retreat_from", "go_home",
)  # fmt: skip
#: What makes a stage approach or touch the world (the lint's CS105 kinds, their relations
#: and the motion templates that end in contact).
CONTACT_KINDS = ("grasp", "approach", "insert", "press", "place", "wipe")
CONTACT_RELATIONS = ("grasp", "align", "insert_into", "press_on", "place_on", "place_in",
                     "wipe_over")  # fmt: skip
CONTACT_TEMPLATES = ("guarded_descent", "insertion", "press_and_hold", "coverage")
#: Relations whose stage goes into its target affordance (its open volume is not solid).
INTO_RELATIONS = ("insert_into", "place_in", "place_on", "press_on")
#: How far a commanded point may lie inside a solid or below the table, m: anywhere (the
#: grounding's and the samples' rounding), and on the target of a planned contact (a
#: guarded descent's overshoot, a press into a surface, a place's contact depth).
FREE_TOL_M = 0.002
CONTACT_TOL_M = 0.015
#: The closed fingertips reach this far past the TCP along its z (docs/conventions.md): they,
#: not the TCP, meet the table first.
FINGERTIP_M = 0.009
#: How far outside the held part's extent its tool frame may lie, m; the TCP may lie a pad's
#: half width (9 mm, the Franka Hand's 18 mm pads) farther: a flat part is pinched by the
#: pads' lower edge, the TCP above it.
PART_MARGIN_M = 0.005
TCP_MARGIN_M = 0.009 + PART_MARGIN_M
#: A named tool frame matches the scene's within these.
FRAME_TOL_M = 1e-3
FRAME_TOL_RAD = float(np.radians(1.0))
#: A button's cap reaches this far past its travel into its housing (world_builder).
BUTTON_SKIRT_M = 0.008
#: A latching slot's seat plate below its depth (runtime/sim/cavities.py LATCH_SEAT_T_M).
LATCH_SEAT_M = 0.002


def _pushes(s: Stage) -> bool:
    ct = s.controller
    return ct.mode == "admittance" or any(ct.force_target) or bool(s.composition.owned.force)


def plans_contact(s: Stage) -> bool:
    """Is the stage's motion meant to end pressed on its target (a guarded descent's
    overshoot, an insertion, a press, a wipe)?"""
    return (
        s.motion.template in CONTACT_TEMPLATES
        or s.relation in INTO_RELATIONS
        or s.gripper.command == "close"  # a grasp closes on its target (a pinch at a surface)
        or _pushes(s)
    )


def is_contact_stage(s: Stage) -> bool:
    """Does the stage approach or touch the world (and so need an excess-force guard)?"""
    return s.kind in CONTACT_KINDS or s.relation in CONTACT_RELATIONS or plans_contact(s)


# --- solids -------------------------------------------------------------------------------


def _geom(obj: Any) -> dict[str, Any]:
    g = (obj.model_extra or {}).get("geometry")
    return g if isinstance(g, dict) else {}


def half_extent(obj: Any) -> np.ndarray | None:
    """Half extents of an object's bounding box in its frame (None: unknown geometry)."""
    g = _geom(obj)
    kind = g.get("type")
    try:
        if kind == "box":
            return np.asarray(g["size"], float) / 2
        if kind == "cylinder":
            r = float(g["radius"])
            return np.array([r, r, float(g["height"]) / 2])
        if kind == "sphere":
            return np.full(3, float(g["radius"]))
        if kind == "cloth":
            sx, sy = g["size"]
            return np.array([float(sx) / 2, float(sy) / 2, float(g.get("thickness", 0.002)) / 2])
        if kind == "mesh":
            h = mesh_half_extent(g)
            return None if h is None else np.asarray(h, float)
    except (KeyError, TypeError, ValueError):
        return None
    return None


def open_regions(obj: Any, only: str | None = None) -> list[tuple[SE3, str, tuple[float, ...]]]:
    """The empty volumes cut into a solid: (T_O_A, shape, dims) per cavity or button (of
    affordance ``only``, when given)."""
    out = []
    for a in obj.affordances:
        if only is not None and a.id != only:
            continue
        x = a.model_extra or {}
        c = float(x.get("chamfer") or 0.0)
        try:
            if a.type == "bore":
                dims = (float(x["diameter"]) / 2 + c, float(x["depth"]) + LATCH_SEAT_M)
                out.append((a.pose.to_se3(), "round", dims))
            elif a.type in ("slot", "socket"):
                depth = float(x["depth"]) + (LATCH_SEAT_M if x.get("latch") else 0.0)
                dims = (float(x["width"]) / 2 + c, float(x["length"]) / 2 + c, depth)
                out.append((a.pose.to_se3(), "rect", dims))
            elif a.type == "button" and x.get("travel") is not None:
                dims = (float(x["diameter"]) / 2, float(x["travel"]) + BUTTON_SKIRT_M)
                out.append((a.pose.to_se3(), "round", dims))
        except (KeyError, TypeError, ValueError):
            continue  # scene_problems names the field
    return out


def _in_open(p_O: np.ndarray, regions: list[tuple[SE3, str, tuple[float, ...]]]) -> bool:
    for T_O_A, shape, d in regions:
        q = T_O_A.inverse() @ p_O
        if shape == "round":
            if float(np.hypot(q[0], q[1])) <= d[0] and q[2] <= d[1]:
                return True
        elif abs(q[0]) <= d[0] and abs(q[1]) <= d[1] and q[2] <= d[2]:
            return True
    return False


def solid_depth(obj: Any, p_W: np.ndarray, regions: list | None = None) -> float:
    """How deep ``p_W`` lies inside the object's solid, m (<= 0: outside it or in a cavity).
    Meshes and cloths count as not solid here (a convex hull is the compiler's business)."""
    g = _geom(obj)
    kind = g.get("type")
    p = obj.pose.to_se3().inverse() @ np.asarray(p_W, float)
    try:
        if kind == "box":
            depth = float(np.min(np.asarray(g["size"], float) / 2 - np.abs(p)))
        elif kind == "cylinder":
            rho = float(np.hypot(p[0], p[1]))
            depth = min(float(g["radius"]) - rho, float(g["height"]) / 2 - abs(float(p[2])))
        elif kind == "sphere":
            depth = float(g["radius"]) - float(np.linalg.norm(p))
        else:
            return 0.0
    except (KeyError, TypeError, ValueError):
        return 0.0
    if depth > 0 and _in_open(p, open_regions(obj) if regions is None else regions):
        return 0.0
    return depth


# --- per stage ----------------------------------------------------------------------------


def commanded_points(s: Stage) -> list[tuple[str, np.ndarray]]:
    """(what, points (n, 3) in the world) a stage commands: its anchor's origin, the TCP and
    the closed fingertips at each motion sample and, with a tool frame on a held part, that
    frame at each sample."""
    T_W_I = s.anchor.to_se3()
    pos = np.asarray(s.motion.pos, float)
    quat = np.asarray(s.motion.quat_wxyz, float)
    tcp = (T_W_I.rotation @ pos.T).T + T_W_I.translation
    tips = []
    for p, q in zip(pos, quat, strict=True):
        T = T_W_I @ SE3.from_pos_quat(p, q)
        tips.append(T.translation + FINGERTIP_M * T.rotation[:, 2])
    out = [("anchor", T_W_I.translation[None, :]), ("TCP", tcp), ("fingertips", np.asarray(tips))]
    if s.tool != "tcp":
        T_tcp_tool = s.T_tool_tcp.to_se3().inverse()
        tools = []
        for p, q in zip(pos, quat, strict=True):
            tools.append((T_W_I @ SE3.from_pos_quat(p, q) @ T_tcp_tool).translation)
        out.append((f"tool frame '{s.tool}'", np.asarray(tools)))
    return out


def _where(s: Stage, plan: Plan, p: str, out: list[str]) -> None:
    target_obj, _, target_aff = (s.target or "").partition(".")
    target_obj = target_obj if plans_contact(s) else None
    into = target_aff if s.relation in INTO_RELATIONS else None
    held = s.held_object.id if s.held_object is not None else None
    fixed = [
        (o, open_regions(o, into) if o.id == target_obj and into else [])
        for o in plan.scene.objects
        if o.fixed and o.id != held
    ]
    n = len(s.motion.t)
    for what, pts in commanded_points(s):
        low = int(np.argmin(pts[:, 2]))
        tol = CONTACT_TOL_M if target_obj is not None else FREE_TOL_M
        if pts[low, 2] < -tol:
            out.append(
                f"{p}: the commanded {what}: {-pts[low, 2] * 1000:.1f} mm below the "
                f"table top{_at(what, low, n)} (at most {tol * 1000:g} mm)"
            )
        if what == "fingertips":
            continue  # they meet the table; inside fixtures the TCP and the tool frame speak
        for o, regions in fixed:
            tol = CONTACT_TOL_M if o.id == target_obj else FREE_TOL_M
            depths = np.array([solid_depth(o, x, regions) for x in pts])
            k = int(np.argmax(depths))
            if depths[k] > tol:
                out.append(
                    f"{p}: the commanded {what}: {depths[k] * 1000:.1f} mm into the solid "
                    f"of fixed object '{o.id}'{_at(what, k, n)}, outside the cavity it goes "
                    "into (at most "
                    f"{tol * 1000:g} mm{' on a planned contact' if o.id == target_obj else ''})"
                )


def _at(what: str, k: int, n: int) -> str:
    return "" if what == "anchor" else f" (motion sample {k} of {n})"


def _tool(s: Stage, plan: Plan, p: str, out: list[str]) -> None:
    T = s.T_tool_tcp.to_se3()
    if s.tool == "tcp":
        ang = float(np.linalg.norm(T.log()[3:]))
        if float(np.linalg.norm(T.translation)) > 1e-6 or ang > 1e-6:
            out.append(f"{p}.T_tool_tcp: the bare hand's tool (tcp) has no offset, got {_pose(T)}")
        return
    part_id, _, frame = s.tool.partition(".")
    held = s.held_object
    if held is None or held.id != part_id:
        out.append(
            f"{p}.tool = {short(s.tool)}: a tool frame on a part the stage does not hold "
            f"(held: {held.id if held else 'nothing'})"
        )
        return
    obj = next((o for o in plan.scene.objects if o.id == part_id), None)
    if obj is None:
        return  # _hand names the missing object
    T_obj_tcp = held.T_obj_tcp.to_se3()
    T_obj_tool = T_obj_tcp @ T.inverse()
    half = half_extent(obj)
    if half is not None:
        for what, q, margin in (
            ("TCP", T_obj_tcp.translation, TCP_MARGIN_M),
            ("tool frame", T_obj_tool.translation, PART_MARGIN_M),
        ):
            over = float(np.max(np.abs(q) - half))
            if over > margin:
                out.append(
                    f"{p}.T_tool_tcp: the {what} lies {over * 1000:.1f} mm outside the extent "
                    f"of the held part '{part_id}' (T_tool_tcp {_pose(T)})"
                )
    named = {a.id: a.pose for a in obj.affordances} | {g.id: g.pose for g in obj.grasps}
    if frame in named:
        d = named[frame].to_se3().inverse() @ T_obj_tool
        dp, da = float(np.linalg.norm(d.translation)), float(np.linalg.norm(d.log()[3:]))
        if dp > FRAME_TOL_M or da > FRAME_TOL_RAD:
            out.append(
                f"{p}.T_tool_tcp: puts tool frame '{s.tool}' {dp * 1000:.1f} mm / "
                f"{np.degrees(da):.1f} deg from where the scene has it"
            )


def _pose(T: SE3) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in T.translation) + "] m"


def _hand(plan: Plan, out: list[str]) -> None:
    ids = {o.id for o in plan.scene.objects}
    holding = plan.scene.robot.held_object
    opened_at: int | None = None
    for k, s in enumerate(plan.stages):
        p, cmd = f"stages[{k}]", s.gripper.command
        held = s.held_object.id if s.held_object is not None else None
        if held is not None and held not in ids:
            out.append(f"{p}.held_object.id = {short(held)}: no such object in the scene")
        if cmd == "close":
            opened_at = None
        elif cmd == "open":
            if held is not None:
                out.append(f"{p}.gripper: opens the hand while the stage holds '{held}'")
            opened_at = k
        elif held is not None and opened_at is not None:
            out.append(
                f"{p}.held_object: holds '{held}' but stages[{opened_at}] opened the hand and "
                "no stage has closed it since"
            )
        elif held is not None and holding is not None and held != holding:
            out.append(
                f"{p}.held_object: holds '{held}' while the hand holds '{holding}', with no "
                "grasp in between"
            )
        holding = held if cmd != "open" else None


def _guards(s: Stage, p: str, out: list[str]) -> None:
    if s.kind not in STAGE_KINDS:
        out.append(f"{p}.kind = {short(s.kind)}: valid choices: {', '.join(STAGE_KINDS)}")
    if s.relation not in RELATIONS:
        out.append(f"{p}.relation = {short(s.relation)}: valid choices: {', '.join(RELATIONS)}")
    if is_contact_stage(s) and "excess_force" not in s.guards.failure_types():
        out.append(
            f"{p}.guards.failure: stage '{short(s.name)}' ({short(s.kind)}, {short(s.relation)}) "
            "approaches or touches the world and needs an 'excess_force' guard"
        )


def _grounding(s: Stage, plan: Plan, p: str, out: list[str]) -> None:
    objs = {o.id: o for o in plan.scene.objects}
    T_W_I = s.anchor.to_se3()
    for i, t in enumerate(s.grounding.problem):
        tp = f"{p}.grounding.problem[{i}]"
        oid = t.target.object
        if oid is not None and oid not in objs:
            out.append(f"{tp}.target.object = {short(oid)}: no such object in the scene")
            continue
        T_W_T = t.target.T_obj_target.to_se3()
        T_W_T = objs[oid].pose.to_se3() @ T_W_T if oid is not None else T_W_T
        if t.type == "frame_align":
            d = T_W_T.inverse() @ T_W_I
            dp, da = float(np.linalg.norm(d.translation)), float(np.linalg.norm(d.log()[3:]))
        elif t.type == "point_align":
            dp = float(
                np.linalg.norm(T_W_I @ np.asarray(t.point_I) - T_W_T @ np.asarray(t.point_target))
            )
            da = 0.0
        else:
            continue
        if dp > FRAME_TOL_M or da > FRAME_TOL_RAD:
            out.append(
                f"{p}.anchor: {dp * 1000:.1f} mm / {np.degrees(da):.1f} deg from where its "
                f"grounding term problem[{i}] ({t.type} on {short(oid)}) puts it"
            )


def _continuity(plan: Plan, out: list[str]) -> None:
    prev = None
    for k, s in enumerate(plan.stages):
        T_W_I = s.anchor.to_se3()
        first = T_W_I @ np.asarray(s.motion.pos[0], float)
        if prev is not None:
            jump = float(np.linalg.norm(first - prev))
            if jump > CONTACT_TOL_M:
                out.append(
                    f"stages[{k}].motion: starts {jump * 1000:.1f} mm from where stages[{k - 1}] "
                    f"ends (at most {CONTACT_TOL_M * 1000:g} mm: a stage starts where the last "
                    "one left the hand)"
                )
        prev = T_W_I @ np.asarray(s.motion.pos[-1], float)


def content_problems(plan: Plan) -> list[str]:
    """Every problem of the plan's content (see the module docstring), one line each."""
    out = scene_problems(plan)
    if out:
        return out  # the geometry below needs a buildable scene
    _hand(plan, out)
    _continuity(plan, out)
    for k, s in enumerate(plan.stages):
        p = f"stages[{k}]"
        _guards(s, p, out)
        _grounding(s, plan, p, out)
        _tool(s, plan, p, out)
        _where(s, plan, p, out)
    return out
