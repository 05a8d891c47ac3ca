"""A part seated in a cavity is located by the cavity (a geometric residual of grounding).

A Scene Summary's ``in`` predicate says a movable part rests in another object. When that
object has a cavity (a ``bore``, ``slot`` or ``socket`` with a ``depth``) and its pose is
known better than the part's own (a calibrated holder under an estimated part), the seat
says more about the part than perception does along three of its coordinates: the part's
axis is the cavity's axis, and its end rests on the cavity's floor. :func:`seat_parts`
replaces the part's perceived pose by the seated one there, and keeps perception for the
rest (its turn about the axis, which only the part's own view shows).

Why it matters: grasp heights follow the part's pose, so a part perceived 1 mm too high is
grasped 1 mm lower down its length; after a grasp nothing measures that offset along the
part's axis (a helix's flutes and a peg's straight edges leave it unobservable to the
tactile sensor), and an insertion's depth is then off by as much. A calibrated holder's
seat is known to its calibration tolerance instead (randomised trials: the drill bit's
in-hand offset along its axis went from 1.2-1.9 mm to what the holder's calibration
allows).

Conditions, each checked and otherwise the part is left as perceived (with a note):
the part's geometry is a box or cylinder whose own z is its long axis; that axis
is within :data:`MAX_TILT_DEG` of the cavity's; the container's ``geometry_source`` states
no larger pose sigma than the part's; and the perceived part lies within 3 of its own
sigmas (plus the cavity's clearance) of the seated pose, so a predicate that perception
contradicts is not believed over it.
"""

from __future__ import annotations

import math

import numpy as np

from costream_compiler.feasibility import support
from costream_compiler.schema.common import Pose
from costream_compiler.schema.scene import Scene, SceneObject
from costream_plan.se3 import SE3

#: the part's axis may lean this far from the cavity's and still be taken as seated
MAX_TILT_DEG = 20.0
#: how many of the part's own sigmas the seated pose may lie from the perceived one
SIGMA_GATE = 3.0
_EYE3 = np.eye(3)
_X, _Z = _EYE3[0], _EYE3[2]


def _clearance(o: SceneObject, cavity: object) -> float:
    """Lateral play of the part in the cavity (0 when the part does not fit)."""
    width = 2.0 * (support(o.geometry, _EYE3, _X) or 0.0)
    inner = float(getattr(cavity, "diameter", None) or getattr(cavity, "width", 0.0) or 0.0)
    return max(0.0, 0.5 * (inner - width))


def seat_parts(scene: Scene) -> tuple[Scene, list[str]]:
    """The scene with every seated part located by its seat; and one note per part."""
    objs = {o.id: o for o in scene.objects}
    notes: list[str] = []
    out: dict[str, SceneObject] = {}
    for p in scene.predicates:
        if p.relation != "in" or len(p.args) != 2:
            continue
        part, holder = objs.get(p.args[0]), objs.get(p.args[1])
        if part is None or holder is None or part.fixed:
            continue
        new, note = _seated(part, holder)
        notes.append(note)
        if new is not None:
            out[part.id] = new
    if not out:
        return scene, notes
    objects = [out.get(o.id, o) for o in scene.objects]
    return scene.model_copy(update={"objects": objects}), notes


def _seated(part: SceneObject, holder: SceneObject) -> tuple[SceneObject | None, str]:
    name = f"'{part.id}' in '{holder.id}'"
    cavities = [a for a in holder.affordances if a.type in ("bore", "slot", "socket") and a.depth]
    half = support(part.geometry, _EYE3, _Z)  # along the part's own z (None for a mesh)
    if not cavities or half is None:
        return None, f"{name}: left as perceived (no cavity with a depth, or a mesh part)"
    ps, hs = part.geometry_source, holder.geometry_source
    if hs.pose_sigma_m > ps.pose_sigma_m or hs.pose_sigma_deg > ps.pose_sigma_deg:
        return None, f"{name}: left as perceived (the holder is known no better than the part)"
    T_W_part = part.pose.to_se3()
    T_W_holder = holder.pose.to_se3()

    def seat_of(a: object) -> SE3:
        return T_W_holder @ a.pose.to_se3()  # type: ignore[attr-defined]

    cav = min(
        cavities, key=lambda a: float(np.linalg.norm(seat_of(a).translation - T_W_part.translation))
    )
    T_W_S = seat_of(cav)
    z_S = T_W_S.rotation[:, 2]  # into the cavity
    z_P = T_W_part.rotation[:, 2]
    cos = float(np.clip(abs(z_P @ z_S), -1.0, 1.0))
    if math.degrees(math.acos(cos)) > MAX_TILT_DEG:
        return None, f"{name}: left as perceived (its axis is not the cavity's)"
    # the seated pose: the part's axis on the cavity's, its end on the cavity's floor, its
    # turn about the axis as perceived (the smallest rotation that aligns the axes)
    axis = z_S if z_P @ z_S > 0 else -z_S
    R = _rotation_between(z_P, axis) @ T_W_part.rotation
    centre = T_W_S.translation + z_S * (float(cav.depth) - half)
    d = centre - T_W_part.translation
    gate = SIGMA_GATE * ps.pose_sigma_m * math.sqrt(3.0) + _clearance(part, cav)
    if float(np.linalg.norm(d)) > max(gate, 1e-4):
        return None, (
            f"{name}: left as perceived (perceived {np.linalg.norm(d) * 1e3:.1f} mm from the "
            f"seat '{holder.id}.{cav.id}', more than its {gate * 1e3:.1f} mm uncertainty)"
        )
    T = SE3(R, centre)
    pose = Pose(pos=T.translation.tolist(), quat_wxyz=T.quat_wxyz.tolist())
    return part.model_copy(update={"pose": pose}), (
        f"{name}: located by its seat '{holder.id}.{cav.id}' (axis and floor; moved "
        f"{np.linalg.norm(d) * 1e3:.2f} mm from the perceived pose)"
    )


# --- a part resting on the table --------------------------------------------------------

#: the table's top is the world's z = 0 plane (the cell's calibrated frame)
_UP = _Z
#: a part perceived tilted this much beyond its own stated sigmas is not resting flat
TILT_FLOOR_DEG = 0.5


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit ``a`` onto unit ``b``."""
    v = np.cross(a, b)
    s, c = float(np.linalg.norm(v)), float(np.clip(a @ b, -1.0, 1.0))
    if s < 1e-12:
        return np.eye(3)
    k = v / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _level(part: SceneObject, R: np.ndarray) -> np.ndarray:
    """The part's rotation turned the least that puts it flat on the table: a box on the
    face nearest to facing down, a cylinder on an end (axis within 45 deg of vertical) or
    on its side (its axis made horizontal)."""
    if part.geometry.type == "cylinder":
        a = R[:, 2]
        if abs(float(a @ _UP)) >= math.cos(math.radians(45.0)):
            return _rotation_between(a if a @ _UP > 0 else -a, _UP) @ R
        flat = a - float(a @ _UP) * _UP
        return _rotation_between(a, flat / np.linalg.norm(flat)) @ R
    i = int(np.argmax(np.abs(R[2, :])))  # the body axis nearest to vertical
    a = R[:, i] if R[2, i] > 0 else -R[:, i]
    return _rotation_between(a, _UP) @ R


def rest_on_table(scene: Scene) -> tuple[Scene, list[str]]:
    """The scene with every movable part that perception puts on the table located by the
    table: its height and tilt are the table's (it rests on it under gravity), its place on
    the table and its turn about the vertical stay perceived. One note per part it moves.

    The table top is the world's z = 0 plane, known as well as the cell's frame; a part's
    perceived pose carries its ``geometry_source`` noise in all six coordinates, and the
    grasp height follows it: a card perceived 2.4 mm low is grasped 2.4 mm further down its
    edge than planned, and after the grasp only the tactile image (when the edge lies in
    the gel's window) could tell. Applies to box and cylinder parts that are not fixed, not
    held and not ``in`` a container, whose perceived lowest point lies within 3 of their
    own sigmas of the table and whose tilt from resting flat is within 3 sigmas (plus
    :data:`TILT_FLOOR_DEG`); meshes and cloths (a cloth need not lie flat) stay as
    perceived."""
    contained = {p.args[0] for p in scene.predicates if p.relation in ("in", "inside") and p.args}
    held = scene.robot.held_object
    notes: list[str] = []
    out: dict[str, SceneObject] = {}
    for o in scene.objects:
        if o.fixed or o.id == held or o.id in contained:
            continue
        if o.geometry.type not in ("box", "cylinder"):
            what = (
                "a cloth need not lie flat"
                if o.geometry.type == "cloth"
                else ("a mesh's resting face is not known")
            )
            notes.append(f"'{o.id}' on the table or not: left as perceived ({what})")
            continue
        T = o.pose.to_se3()
        R = T.rotation
        low = float(T.translation[2]) - float(support(o.geometry, R, _UP) or 0.0)
        src = o.geometry_source
        extent = max(float(support(o.geometry, R, e) or 0.0) for e in _EYE3)
        gate_m = SIGMA_GATE * (src.pose_sigma_m + math.radians(src.pose_sigma_deg) * extent)
        if abs(low) > max(gate_m, 1e-4):
            continue  # not on the table (on something else, or in the air)
        R_flat = _level(o, R)
        tilt = math.degrees(
            math.acos(float(np.clip((np.trace(R_flat @ R.T) - 1.0) / 2.0, -1.0, 1.0)))
        )
        tilt_gate = SIGMA_GATE * src.pose_sigma_deg + TILT_FLOOR_DEG
        if tilt > tilt_gate:
            notes.append(
                f"'{o.id}' on the table: left as perceived (tilted {tilt:.1f} deg from "
                f"resting flat, more than its {tilt_gate:.1f} deg uncertainty)"
            )
            continue
        z = float(support(o.geometry, R_flat, _UP) or 0.0)
        p = np.array([T.translation[0], T.translation[1], z])
        dz = z - float(T.translation[2])
        if abs(dz) >= 1e-9 or tilt >= 1e-7:  # (as written, the pose stays as it is)
            flat = SE3(R_flat, p)
            pose = Pose(pos=flat.translation.tolist(), quat_wxyz=flat.quat_wxyz.tolist())
            out[o.id] = o.model_copy(update={"pose": pose})
        notes.append(
            f"'{o.id}' rests on the table: height and tilt from the table's plane (moved "
            f"{dz * 1e3:+.2f} mm up, levelled by {tilt:.2f} deg)"
        )
    if not out:
        return scene, notes
    objects = [out.get(o.id, o) for o in scene.objects]
    return scene.model_copy(update={"objects": objects}), notes
