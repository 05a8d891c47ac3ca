"""Task success judged in the simulated world, never from the plan or the controller.

For every insertion-like stage (insert, place, press) the held object's tool part is
located in the world from the simulator's true object pose, and compared with the target
affordance: depth along the affordance's z, lateral offset and axis misalignment. The
gripper must have released when the plan releases.

A press stage whose target is a spring-loaded button (a cap on a slide joint in the world,
:mod:`costream_runtime.sim.world_builder`) is judged on the button itself, from a
:class:`WorldRecord` the simulation samples every tick: the cap must have travelled to
within :data:`BUTTON_TRAVEL_FRACTION` of its full travel, be back out (released) at the end,
and the true contact force on the cap (MuJoCo's contact forces — the world's truth, which no
controller ever reads) must have stayed under the force limit of every stage it occurred in.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from costream_plan.model import Plan, Stage
from costream_plan.se3 import SE3

INSERT_DEPTH_FRACTION = 0.75  # at least 75% of the planned depth
MAX_AXIS_ANGLE_DEG = 5.0
BUTTON_TRAVEL_FRACTION = 0.95  # pressed: the cap went at least this far of its full travel
BUTTON_RELEASED_FRACTION = 0.1  # released: at the end the cap is back within this fraction


class WorldRecord:
    """Ground truth from *during* a run, for the judge: per spring-loaded button that a press
    stage targets, the deepest travel of its cap and the peak true contact force on it per
    stage. :meth:`sample` is called by the simulation once per tick (sim only; the
    controller never sees any of it)."""

    def __init__(self, plan: Plan, backend: Any) -> None:
        self.model, self.data = backend.model, backend.data
        known = getattr(backend.info, "buttons", {})
        refs = {st.target for st in plan.stages if st.kind == "press"}
        self.buttons = {ref: known[ref] for ref in sorted(refs) if ref in known}
        self.max_travel_m = dict.fromkeys(self.buttons, -math.inf)
        #: per button: stage index -> peak |contact force| on the cap, N
        self.peak_force_n: dict[str, dict[int, float]] = {ref: {} for ref in self.buttons}
        self._f6 = np.zeros(6)

    def __bool__(self) -> bool:
        return bool(self.buttons)

    def travel_m(self, ref: str) -> float:
        """The cap's travel now (0 at rest, the button's ``travel`` at its stop)."""
        return float(self.data.qpos[self.buttons[ref].qposadr])

    def contact_force_n(self, ref: str) -> float:
        """Magnitude of the total contact force on the cap now (MuJoCo's contact forces)."""
        m, d = self.model, self.data
        if d.ncon == 0:
            return 0.0
        geoms = self.buttons[ref].geom_ids
        pairs = d.contact.geom
        total = np.zeros(3)
        for i in np.flatnonzero(np.isin(pairs, geoms).any(axis=1)):
            mujoco.mj_contactForce(m, d, int(i), self._f6)
            f_W = d.contact.frame[i].reshape(3, 3).T @ self._f6[:3]  # on geom2, from geom1
            total += f_W if pairs[i, 1] in geoms else -f_W
        return float(np.linalg.norm(total))

    def sample(self, stage_index: int) -> None:
        for ref in self.buttons:
            self.max_travel_m[ref] = max(self.max_travel_m[ref], self.travel_m(ref))
            peaks = self.peak_force_n[ref]
            f = self.contact_force_n(ref)
            if f > peaks.get(stage_index, 0.0):
                peaks[stage_index] = f


def _part(scene: dict[str, Any], ref: str) -> tuple[dict[str, Any], dict[str, Any] | None]:
    obj_id, _, part = ref.partition(".")
    obj = next(o for o in scene["objects"] if o["id"] == obj_id)
    parts = obj.get("affordances", []) + obj.get("grasps", [])
    return obj, next((p for p in parts if p["id"] == part), None)


def _button_check(plan: Plan, st: Stage, record: WorldRecord) -> dict:
    ref = st.target
    full = record.buttons[ref].travel_m
    travel, final = record.max_travel_m[ref], record.travel_m(ref)
    stages = plan.stages
    peaks = record.peak_force_n[ref]
    over = [i for i, f in peaks.items() if f > stages[i].bounds.force_n]
    at = max(peaks, key=peaks.get) if peaks else st.index
    ok = travel >= BUTTON_TRAVEL_FRACTION * full and final <= BUTTON_RELEASED_FRACTION * full
    return {
        "stage": st.name,
        "target": ref,
        "travel_m": round(max(travel, final), 6),
        "full_travel_m": full,
        "final_travel_m": round(final, 6),
        "peak_contact_force_n": round(peaks.get(at, 0.0), 3),
        "force_limit_n": stages[at].bounds.force_n,
        "ok": bool(ok and not over),
    }


def judge(plan: Plan, backend: Any, record: WorldRecord | None = None) -> dict[str, Any]:
    """Judge the run from the simulated world. ``record``: what the simulation sampled during
    the run (without it, a spring-loaded button is judged from the final state alone, which
    cannot show a press)."""
    scene, checks = plan.scene.model_dump(mode="json"), []
    if record is None:
        record = WorldRecord(plan, backend)
        record.sample(len(plan.stages) - 1)
    for st in plan.stages:
        if st.kind == "press" and st.target in record.buttons:
            checks.append(_button_check(plan, st, record))
            continue
        if st.kind not in ("insert", "place", "press") or st.tool == "tcp" or st.target is None:
            continue
        obj, tool_part = _part(scene, st.tool)
        tgt_obj, tgt = _part(scene, st.target)
        T_W_obj = backend.true_object_pose(obj["id"])
        T_W_tool = T_W_obj @ SE3.from_dict(tool_part["pose"])
        T_W_tgt = backend.true_object_pose(tgt_obj["id"]) @ SE3.from_dict(tgt["pose"])
        rel = T_W_tgt.inverse() @ T_W_tool
        depth = float(rel.translation[2])
        lateral = float(np.linalg.norm(rel.translation[:2]))
        angle = math.degrees(math.acos(np.clip(rel.rotation[2, 2], -1.0, 1.0)))
        want = float(st.goal_tool_I.pos[2])
        radius = 0.5 * tgt.get("diameter", tgt.get("width", 0.0) or 0.0)
        ok = (
            depth >= INSERT_DEPTH_FRACTION * want
            and angle <= MAX_AXIS_ANGLE_DEG
            and (radius == 0.0 or lateral <= radius)
        )
        checks.append(
            {
                "stage": st.name,
                "object": obj["id"],
                "target": st.target,
                "depth_m": round(depth, 6),
                "planned_depth_m": want,
                "lateral_m": round(lateral, 6),
                "axis_angle_deg": round(angle, 3),
                "ok": bool(ok),
            }
        )
    releases = [st for st in plan.stages if st.gripper.command == "open"]
    if releases:
        held = [st for st in plan.stages if st.gripper.command == "close"]
        obj_id = held[-1].held_object.id if held and held[-1].held_object else None
        if obj_id:
            in_hand = bool(backend.object_in_contact_with_fingers(obj_id))
            checks.append({"check": "released", "object": obj_id, "ok": not in_hand})
    return {"checks": checks, "ok": bool(checks) and all(c["ok"] for c in checks)}
