"""A grasp about a part's symmetry axis is taken at the turn nearest the hand's own.

A Scene Summary states each grasp once, in the part's frame. When the part's geometry maps
onto itself under a turn about its own z (a cylinder: any turn; a box with a square
section: quarter turns; any other box: half turns) and the grasp's approach axis is that
axis, the grasp turned by such an angle holds the part in the same way: the fingers close
on equal faces at the same height. A part perceived turned by 170 deg about its axis (a
drill bit lying in its holder any way round) would otherwise have the wrist turn 170 deg
to reach the stated grasp, into the Panda's last joint's limit.

:func:`turn_grasps` therefore replaces each such grasp by its symmetric turn nearest the
TCP orientation the robot starts from, and says so with a note. Everything after the grasp
(the held part's in-hand pose, the tool frames, the tactile reference) follows from the
turned grasp, so the plan stays consistent. A grasp off the axis, or tilted from it, or on
a part of another shape (a mesh), is left as stated.
"""

from __future__ import annotations

import math

import numpy as np

from costream_compiler.schema.common import Pose
from costream_compiler.schema.scene import Scene
from costream_plan.se3 import SE3

#: the grasp's approach axis must be this close to the part's z, deg
MAX_AXIS_DEG = 1.0
#: and its position this close to the axis, m
MAX_OFF_AXIS_M = 1e-4
#: a turn smaller than this is not made, deg
MIN_TURN_DEG = 0.5


def part_turn_symmetry_deg(geometry: dict) -> float | None:
    """The turn about a part's own z that maps its geometry onto itself: 0 for a cylinder
    (any turn), 90 for a box with a square section, 180 for another box; None otherwise."""
    kind = geometry.get("type")
    if kind == "cylinder":
        return 0.0
    if kind == "box":
        sx, sy = (float(v) for v in geometry["size"][:2])
        return 90.0 if math.isclose(sx, sy, rel_tol=1e-6) else 180.0
    return None


def _rz(deg: float) -> SE3:
    return SE3.from_rpy_deg([0.0, 0.0, 0.0], [0.0, 0.0, deg])


def _angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    c = (float(np.trace(R_a.T @ R_b)) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def nearest_turn_deg(T_W_obj: SE3, T_obj_grasp: SE3, R_W_tcp: np.ndarray, sym: float) -> float:
    """The symmetric turn ``θ`` about the part's z whose grasp ``Rz(θ) T_obj_grasp`` puts
    the TCP nearest ``R_W_tcp`` in orientation (``sym`` 0: any turn, on a 0.5 deg grid)."""
    step = sym if sym > 0 else 0.5
    n = round(360.0 / step)
    best, best_err = 0.0, math.inf
    for k in range(n):
        th = k * step if k * step <= 180.0 else k * step - 360.0
        R = (T_W_obj @ _rz(th) @ T_obj_grasp).rotation
        err = _angle_deg(R, R_W_tcp)
        if err < best_err - 1e-9 or (abs(err - best_err) <= 1e-9 and abs(th) < abs(best)):
            best, best_err = th, err
    return best


def turn_grasps(scene: Scene, T_W_tcp: SE3) -> tuple[Scene, list[str]]:
    """The scene with each grasp about a symmetric part's axis at the turn nearest the
    TCP pose ``T_W_tcp`` the robot starts from, and a note per turned grasp."""
    notes: list[str] = []
    objects = []
    changed = False
    for o in scene.objects:
        sym = part_turn_symmetry_deg(o.geometry.model_dump() if o.geometry else {})
        if sym is None or not o.grasps:
            objects.append(o)
            continue
        grasps = []
        for g in o.grasps:
            T_og = g.pose.to_se3()
            axis_deg = math.degrees(math.acos(min(1.0, abs(float(T_og.rotation[2, 2])))))
            off_axis = float(np.hypot(*T_og.translation[:2]))
            if axis_deg > MAX_AXIS_DEG or off_axis > MAX_OFF_AXIS_M:
                grasps.append(g)
                continue
            th = nearest_turn_deg(o.pose.to_se3(), T_og, T_W_tcp.rotation, sym)
            if abs(th) < MIN_TURN_DEG:
                grasps.append(g)
                continue
            T = _rz(th) @ T_og
            grasps.append(
                g.model_copy(
                    update={
                        "pose": Pose(pos=T.translation.tolist(), quat_wxyz=T.quat_wxyz.tolist())
                    }
                )
            )
            what = "round section" if sym == 0 else f"{sym:g} deg turn symmetry"
            notes.append(
                f"grasp '{o.id}.{g.id}' taken turned {th:+.1f} deg about the part's axis (its "
                f"{what} holds it the same way): nearer the hand's turn at the start"
            )
            changed = True
        objects.append(o.model_copy(update={"grasps": grasps}))
    if not changed:
        return scene, notes
    return scene.model_copy(update={"objects": objects}), notes
