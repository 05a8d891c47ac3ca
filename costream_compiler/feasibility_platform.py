"""Feasibility from the platform: what the arm and hand can carry, grip and reach past.

:mod:`costream_compiler.feasibility` checks a scene's geometry; these checks hold a task
against the robot it runs on (the calibration, ``profiles/platforms/<platform>.yaml``),
each problem located in the task or scene file (exit 2):

* a part the task lifts (a grasp stage's target, or the part held at the start) heavier
  than the calibration's payload (``hardware.payload_kg``: 3 kg for the Panda and FR3,
  Franka's data sheet);
* a grip that cannot hold the part: friction ``2 μ F`` of the two pads at the grasp's force
  (``hardware.grip_friction``) below the part's weight plus the largest force target of a
  stage that holds it;
* a grasp of a ``fixed: true`` part (a fixed part cannot be picked up);
* an object inside the robot's base (:data:`BASE_KEEP_OUT`: the Panda's link 0 and
  shoulder, a cylinder about the world z axis);
* a part in a holder's cavity that is wider than the cavity (an 8 mm bit in a 7.2 mm
  socket), a slot or socket larger than the face it is cut into, or as large as it both
  ways (nothing left of the board);
* a spring button the press stage cannot push to its switch point within its force
  limit, or whose travel is longer than its housing is deep.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from costream_compiler.errors import Diagnostic, SourceLocation
from costream_plan.se3 import SE3

G_MPS2 = 9.81
#: The robot's base keep-out, world frame: a cylinder about z from the table up (the
#: Panda's link 0 spans about 0.22 m across and its shoulder joint is 0.333 m up).
BASE_KEEP_OUT = {"radius": 0.11, "height": 0.33}
#: Pads' friction coefficient when the calibration states none (rubber on plastic).
DEFAULT_GRIP_FRICTION = 0.5
#: A guest part may be this much wider than its holder's cavity (contact, rounding), m.
FIT_TOL_M = 1e-4
#: The button cap's length past its travel, hidden in the housing (world_builder).
BUTTON_SKIRT_M = 0.008


@dataclass(frozen=True)
class _Geom:
    type: str
    radius: float = 0.0
    height: float = 0.0


@dataclass(frozen=True)
class _Pose:
    T: SE3

    def to_se3(self) -> SE3:
        return self.T


@dataclass(frozen=True)
class _Solid:
    id: str
    pose: _Pose
    geometry: _Geom


def _base() -> _Solid:
    h = BASE_KEEP_OUT["height"]
    return _Solid(
        "robot base",
        _Pose(SE3.from_translation([0.0, 0.0, h / 2])),
        _Geom("cylinder", BASE_KEEP_OUT["radius"], h),
    )


def _diag(msg: str, loc: SourceLocation, code: str = "infeasible") -> Diagnostic:
    return Diagnostic(msg, loc, code=code)


# --- scene --------------------------------------------------------------------------------


def scene_platform_diagnostics(scene: Any, loc: Any, cal: Any) -> list[Diagnostic]:
    """Scene-level problems against the platform (``loc(*path)`` locates a scene field)."""
    from costream_compiler.feasibility import penetration

    out: list[Diagnostic] = []
    base = _base()
    held = scene.robot.held_object
    for i, o in enumerate(scene.objects):
        pen = penetration(base, o)
        if pen is not None and pen > 1e-3:
            out.append(
                _diag(
                    f"object '{o.id}' reaches {pen * 1000:.0f} mm into the robot's base (a "
                    f"{BASE_KEEP_OUT['radius'] * 2:g} m wide, {BASE_KEEP_OUT['height']:g} m tall "
                    "keep-out about the world origin)",
                    loc("objects", i, "pose", "pos"),
                )
            )
        if o.id == held:
            out += _payload(o, cal, loc("objects", i, "mass"), "the robot holds at the start")
            if o.fixed:
                out.append(
                    _diag(
                        f"the robot holds '{o.id}' at the start, but it is fixed: true",
                        loc("robot", "held_object"),
                    )
                )
        out += _cavity_sizes(o, loc, i)
    out += _guests_fit(scene, loc)
    return out


def _payload(o: Any, cal: Any, at: SourceLocation, how: str) -> list[Diagnostic]:
    limit = getattr(cal.hardware, "payload_kg", None)
    if limit is None or o.mass <= limit:
        return []
    return [
        _diag(
            f"'{o.id}' weighs {o.mass:g} kg, which {how}; the {cal.platform}'s payload is "
            f"{limit:g} kg (profiles/platforms/{cal.platform}.yaml: hardware.payload_kg)",
            at,
        )
    ]


def _cavity_sizes(o: Any, loc: Any, i: int) -> list[Diagnostic]:
    if o.geometry.type != "box":
        return []
    out = []
    size = np.asarray(o.geometry.size, float)
    for j, a in enumerate(o.affordances):
        if a.type not in ("slot", "socket") or a.width is None or a.length is None:
            continue
        R = a.pose.to_se3().rotation
        face = np.abs(R.T) @ size  # the box's extent in the cavity frame
        c = a.chamfer or 0.0
        wide, long = a.width + 2 * c, a.length + 2 * c
        if wide > face[0] + 1e-6 or long > face[1] + 1e-6:
            out.append(
                _diag(
                    f"{a.type} '{a.id}' ({wide:g} m x {long:g} m with its chamfer) is larger than "
                    f"the face of '{o.id}' it is cut into ({face[0]:g} m x {face[1]:g} m)",
                    loc("objects", i, "affordances", j),
                )
            )
        elif wide >= face[0] - 1e-9 and long >= face[1] - 1e-9:
            out.append(
                _diag(
                    f"{a.type} '{a.id}' ({a.width:g} m x {a.length:g} m) is as large as the face "
                    f"of '{o.id}' it is cut into ({face[0]:g} m x {face[1]:g} m): nothing is left "
                    "to hold a part",
                    loc("objects", i, "affordances", j),
                )
            )
    return out


def _guests_fit(scene: Any, loc: Any) -> list[Diagnostic]:
    """A part standing in another's cavity must fit it across the cavity's axis."""
    from costream_compiler.feasibility import _cavities, _peg_cross_section, support

    out = []
    for host in scene.objects:
        if host.geometry.type != "box":
            continue
        T_W_H = host.pose.to_se3()
        for _, a in _cavities(host):
            T_W_A = T_W_H @ a.pose.to_se3()
            for j, guest in enumerate(scene.objects):
                if guest is host or guest.geometry.type in ("mesh", "cloth"):
                    continue
                T_A_G = T_W_A.inverse() @ guest.pose.to_se3()
                p = T_A_G.translation
                half_w = (a.diameter or 0) / 2 if a.type == "bore" else (a.width or 0) / 2
                half_l = (a.diameter or 0) / 2 if a.type == "bore" else (a.length or 0) / 2
                c = a.chamfer or 0.0
                reach = support(guest.geometry, guest.pose.to_se3().rotation, T_W_A.rotation[:, 2])
                inside = reach is not None and p[2] + reach > 1e-3  # it reaches past the mouth
                if abs(p[0]) > half_w + c or abs(p[1]) > half_l + c or not inside:
                    continue  # not standing in this cavity
                sec = _peg_cross_section(guest, T_A_G.inverse())
                if sec is None:
                    continue
                hx, hy, radius = sec
                if a.type == "bore":
                    too_big = radius > half_w + FIT_TOL_M
                    size = f"{2 * radius * 1000:.2f} mm across"
                    room = f"{2 * half_w * 1000:.2f} mm bore"
                else:
                    too_big = not (
                        (hx <= half_w + FIT_TOL_M and hy <= half_l + FIT_TOL_M)
                        or (hy <= half_w + FIT_TOL_M and hx <= half_l + FIT_TOL_M)
                    )
                    size = f"{2 * hx * 1000:.1f} x {2 * hy * 1000:.1f} mm"
                    room = f"{2 * half_w * 1000:.1f} x {2 * half_l * 1000:.1f} mm {a.type}"
                if too_big:
                    out.append(
                        _diag(
                            f"'{guest.id}' ({size}) stands in the {room} '{host.id}.{a.id}', "
                            "which is too small to hold it",
                            loc("objects", j, "pose", "pos"),
                        )
                    )
    return out


# --- stages -------------------------------------------------------------------------------


def stage_platform_diagnostics(
    stages: list[Any], packets: list[dict[str, Any]], res: Any, cal: Any, locate: Any
) -> list[Diagnostic]:
    """Stage-level problems against the platform (``locate(k, *path)``: stage k's field)."""
    out: list[Diagnostic] = []
    mu = getattr(cal.hardware, "grip_friction", None) or DEFAULT_GRIP_FRICTION
    for k, (st, packet) in enumerate(zip(stages, packets, strict=True)):
        if st.kind == "grasp" and st.target and "." in st.target:
            obj_id, _, grasp_id = st.target.partition(".")
            obj = res.objects.get(obj_id)
            grasp = next((g for g in obj.grasps if g.id == grasp_id), None) if obj else None
            if obj is None or grasp is None:
                continue
            if obj.fixed:
                out.append(
                    _diag(
                        f"stage '{st.name}' picks up '{obj_id}', which is fixed: true (a fixed "
                        "part cannot be lifted)",
                        locate(k, "target"),
                    )
                )
                continue
            out += _payload(obj, cal, locate(k, "target"), f"stage '{st.name}' picks up")
            force = grasp.force_n or float(cal.gripper["grasp_force_n"])
            push = _largest_push(packets, k, obj_id)
            need = obj.mass * G_MPS2 + push
            if 2 * mu * force < need:
                out.append(
                    _diag(
                        f"a {force:g} N grip holds at most {2 * mu * force:.3g} N by friction "
                        f"(2 pads, friction {mu:g}) but '{obj_id}' needs {need:.3g} N "
                        f"({obj.mass:g} kg x g" + (f" + {push:g} N pushed" if push else "") + ")",
                        locate(k, "target"),
                    )
                )
        if st.kind == "press" and st.target and "." in st.target:
            out += _button(st, packet, res, locate, k)
    return out


def _largest_push(packets: list[dict[str, Any]], k: int, obj_id: str) -> float:
    """The largest force target of the stages from ``k`` on that hold ``obj_id``."""
    best = 0.0
    for p in packets[k:]:
        held = p.get("held_object") or {}
        if held.get("id") != obj_id:
            if p["gripper"]["command"] == "open":
                break
            continue
        f = p["controller"]["force_target"]
        best = max(best, float(np.linalg.norm(f[:3])))
    return best


def _button(st: Any, packet: dict[str, Any], res: Any, locate: Any, k: int) -> list[Diagnostic]:
    obj_id, _, aff_id = st.target.partition(".")
    obj = res.objects.get(obj_id)
    a = next((x for x in obj.affordances if x.id == aff_id), None) if obj else None
    if a is None or a.type != "button" or a.travel is None or a.stiffness is None:
        return []
    out = []
    if obj.geometry.type == "box":
        T_O_A = a.pose.to_se3()  # the housing: from the cap's face to the box's far face
        R = T_O_A.rotation
        centre_A = R.T @ (-T_O_A.translation)
        depth = float(centre_A[2] + (np.abs(R.T) @ np.asarray(obj.geometry.size, float))[2] / 2)
        if a.travel + BUTTON_SKIRT_M > depth + 1e-9:
            out.append(
                _diag(
                    f"button '{st.target}' travels {a.travel:g} m, but its housing '{obj_id}' is "
                    f"{depth:g} m deep along the button's axis (with the cap's "
                    f"{BUTTON_SKIRT_M * 1000:g} mm skirt)",
                    locate(k, "target"),
                )
            )
    stroke = a.switch_at if a.switch_at is not None else a.travel
    need = a.stiffness * stroke
    limit = float(packet["bounds"]["force_n"])
    if need > limit:
        out.append(
            _diag(
                f"button '{st.target}' needs {need:.3g} N to reach its "
                f"{'switch point' if a.switch_at is not None else 'stop'} ({a.stiffness:g} N/m x "
                f"{stroke:g} m), more than stage '{st.name}' may push ({limit:g} N, its force "
                "limit)",
                locate(k, "guards"),
            )
        )
    return out
