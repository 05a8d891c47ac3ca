"""Task success judged in the simulated world, never from the plan or the controller.

For every insertion-like stage (insert, place, press) the held object's tool part is
located in the world from the simulator's true object pose, and compared with the target
affordance: depth along the affordance's z, lateral offset and axis misalignment. The
gripper must have released when the plan releases.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from costream_compiler.se3 import SE3

INSERT_DEPTH_FRACTION = 0.75  # at least 75% of the planned depth
MAX_AXIS_ANGLE_DEG = 5.0


def _part(scene: dict[str, Any], ref: str) -> tuple[dict[str, Any], dict[str, Any] | None]:
    obj_id, _, part = ref.partition(".")
    obj = next(o for o in scene["objects"] if o["id"] == obj_id)
    parts = obj.get("affordances", []) + obj.get("grasps", [])
    return obj, next((p for p in parts if p["id"] == part), None)


def judge(plan: dict[str, Any], backend: Any) -> dict[str, Any]:
    scene, checks = plan["scene"], []
    for st in plan["stages"]:
        if st["kind"] not in ("insert", "place", "press") or st["tool"] == "tcp":
            continue
        obj, tool_part = _part(scene, st["tool"])
        tgt_obj, tgt = _part(scene, st["target"])
        T_W_obj = backend.true_object_pose(obj["id"])
        T_W_tool = T_W_obj @ SE3.from_dict(tool_part["pose"])
        T_W_tgt = backend.true_object_pose(tgt_obj["id"]) @ SE3.from_dict(tgt["pose"])
        rel = T_W_tgt.inverse() @ T_W_tool
        depth = float(rel.translation[2])
        lateral = float(np.linalg.norm(rel.translation[:2]))
        angle = math.degrees(math.acos(np.clip(rel.rotation[2, 2], -1.0, 1.0)))
        want = float(st["goal_tool_I"]["pos"][2])
        radius = 0.5 * tgt.get("diameter", tgt.get("width", 0.0) or 0.0)
        ok = (
            depth >= INSERT_DEPTH_FRACTION * want
            and angle <= MAX_AXIS_ANGLE_DEG
            and (radius == 0.0 or lateral <= radius)
        )
        checks.append(
            {
                "stage": st["name"],
                "object": obj["id"],
                "target": st["target"],
                "depth_m": round(depth, 6),
                "planned_depth_m": want,
                "lateral_m": round(lateral, 6),
                "axis_angle_deg": round(angle, 3),
                "ok": bool(ok),
            }
        )
    releases = [st for st in plan["stages"] if st["gripper"]["command"] == "open"]
    if releases:
        held = [st for st in plan["stages"] if st["gripper"]["command"] == "close"]
        obj_id = held[-1]["held_object"]["id"] if held and held[-1]["held_object"] else None
        if obj_id:
            in_hand = bool(backend.object_in_contact_with_fingers(obj_id))
            checks.append({"check": "released", "object": obj_id, "ok": not in_hand})
    return {"checks": checks, "ok": bool(checks) and all(c["ok"] for c in checks)}
