"""Task success judged on the true simulated world, never from the plan or the controller.

Insertion-like stages (insert, place, press with a held part) are judged twice, on the
simulator's true object poses:

- **in place**: at the end of the stage, *before* the gripper opens (the moment the task says
  the part is in place): the tool part's depth along the target affordance's z within
  ``depth_m`` of the planned depth, its lateral offset within ``lateral_m``, its axis tilt
  within ``tilt_deg`` (or the target's own ``tilt_tolerance_deg``: a CPU socket asks for
  1 deg), and, for a target that is not a round bore, its yaw about the axis
  within ``yaw_deg`` of the planned one;
- **after release** (when a later stage opened the hand and the run finished): it stayed
  seated (lateral and tilt still within tolerance, not pulled out by more than ``depth_m``),
  it did not fall further than the target lets it (a bore's stated ``depth`` below the
  planned depth, else ``depth_m``), and the hand let go (no finger touches it).

True contact forces between the robot (with its held part) and the world are recorded per
stage (:class:`~costream_runtime.sim.true_forces.TrueForceMeter`); a stage whose true force
exceeded its guard limit fails the task, whatever the guards saw. Only stages that ran are
checked. The tolerances are :class:`JudgeTolerances`, stated in the platform's evaluation
profile (``profiles/evaluation/<platform>.yaml``, ``judge:``).

A press stage whose target is a spring-loaded button (a cap on a slide joint in the world,
:mod:`costream_runtime.sim.world_builder`) is judged on the button itself: the cap must have
travelled to within :data:`BUTTON_TRAVEL_FRACTION` of its full travel, be back out (released)
at the end, and the true contact force on the cap must have stayed under the force limit of
every stage it occurred in. A button that states ``switch_at`` is a push-on / push-off switch
(a lamp's): the judge counts how often its cap went past that travel and back out
(re-armed below :data:`SWITCH_REARM_FRACTION` of it), and the press succeeds when the switch
was switched exactly once (on, from its off start) and the cap let go.

A wipe stage over a surface that states ``marking`` (marker ink on a whiteboard) is judged
on what the true world erased (:class:`WipeRecord`): the cells of the marked rectangle
the held tool's face passed over while the true normal force between them lay inside the
marking's force band; it succeeds when at least the marking's ``min_erased`` fraction is.

A judged stage followed, before the hand lets go, by another judged stage on the same target
with the same part (a DIMM seated, then pressed until its slot latches) is reported but not
counted (``superseded_by``): the later stage's end is the moment the task says the part is
in place, and its own check decides.

A press stage whose target is a latching slot (a slot with ``latch``: a spring seat and
two latches, :mod:`costream_runtime.sim.world_builder`) is judged on the slot at the end
of the run: the detent caught the seat (it was pushed down past its seating force), both
latches are shut within :data:`LATCH_SHUT_DEG`, the part sits at the slot's depth, and the
hand let go of it.

A place (or insert) stage that carries a deformable part (a cloth) into a cavity (an open
box's ``socket``, a ``slot`` or a ``bore``) is judged on its vertices (:func:`inside_fraction`):
the share of them within the cavity's walls and below its mouth, in the true world, once
the hand has let go and left; it must be at least the cavity's ``min_inside_fraction``
(:data:`DEFAULT_MIN_INSIDE_FRACTION` when unstated). The share at the end of the stage,
before release, is reported beside it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields, replace
from typing import Any

import mujoco
import numpy as np

from costream_plan.model import Plan, Stage
from costream_plan.se3 import SE3
from costream_plan.symmetry import turn_deg, yaw_symmetry_deg
from costream_runtime.sim.true_forces import TrueForceMeter

BUTTON_TRAVEL_FRACTION = 0.95  # pressed: the cap went at least this far of its full travel
BUTTON_RELEASED_FRACTION = 0.1  # released: at the end the cap is back within this fraction
LATCH_SHUT_DEG = 3.0  # a latch is shut within this angle of its closed stop
#: a push-on / push-off switch re-arms once its cap is back out past this fraction of its
#: ``switch_at`` travel (the hysteresis of a real switch's latch)
SWITCH_REARM_FRACTION = 0.5
#: the share of a deformable part's vertices a cavity must hold when it states none
DEFAULT_MIN_INSIDE_FRACTION = 0.9


@dataclass(frozen=True)
class JudgeTolerances:
    """How close to the plan the true world must be (defaults: the Franka evaluation
    profile's values; see ``profiles/evaluation/franka_panda.yaml`` for their reasons)."""

    depth_m: float = 0.0008
    lateral_m: float = 0.001
    tilt_deg: float = 3.0
    yaw_deg: float = 5.0
    force_window_s: float = 0.01

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> JudgeTolerances:
        """From an evaluation profile's ``judge:`` block (unknown keys are an error)."""
        d = dict(d or {})
        names = {f.name for f in fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise ValueError(f"judge: unknown {bad}; valid choices: {', '.join(sorted(names))}")
        return cls(**{k: float(v) for k, v in d.items()})


#: a marked surface is sampled every this many ticks while it is wiped (the tool moves
#: at most a few tenths of a millimetre in between), on cells of this side, m
WIPE_SAMPLE_EVERY = 5
WIPE_CELL_M = 0.002


class WipeRecord:
    """Ground truth of a wipe over a marked surface (``marking`` on a ``surface``): which
    cells of the marked rectangle the held tool's face passed over while the true normal
    force between it and the surface (its mean over the judge's force window) was inside
    the marking's force band, and how that force was distributed while they touched."""

    def __init__(self, record: WorldRecord, st: Stage) -> None:
        scene, backend = record.scene, record.backend
        self.backend, self.stage_index = backend, st.index
        self.tgt_obj, tgt = _part(scene, st.target)
        self.tool_obj, tool = _part(scene, st.tool)
        # the ink is a property of the true world (a trial's world may differ from the plan)
        world = getattr(backend, "scene", None) or scene
        _, true_tgt = _part(world, st.target)
        mk = (true_tgt or tgt)["marking"]
        self.lo, self.hi = (float(v) for v in mk["force_band_n"])
        self.min_erased = float(mk["min_erased"])
        self.T_O_S = SE3.from_dict(tgt["pose"])
        self.T_O_tool = SE3.from_dict(tool["pose"])
        lx, ly = (float(v) for v in mk["size"])
        nx, ny = max(1, round(lx / WIPE_CELL_M)), max(1, round(ly / WIPE_CELL_M))
        xs = (np.arange(nx) + 0.5) * lx / nx - lx / 2
        ys = (np.arange(ny) + 0.5) * ly / ny - ly / 2
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        self.cells_S = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
        self.erased = np.zeros(len(self.cells_S), dtype=bool)
        # the tool face's half extents in its own x and y (the part's box, seen from it)
        R_tool_O = self.T_O_tool.rotation.T
        geom = self.tool_obj.get("geometry")
        half = [_half_extent(geom, R_tool_O, u) for u in np.eye(3)[:2]]
        #: None: the tool's face cannot be measured (a mesh tool): the check says so
        self.half = None if None in half else (float(half[0]), float(half[1]))
        geoms = np.asarray(backend.info.object_geom_ids[self.tgt_obj["id"]], dtype=int)
        self.meter = TrueForceMeter(record.model, record.data, geoms)
        n = max(1, round(record.tol.force_window_s / record.model.opt.timestep))
        self._window: deque[float] = deque(maxlen=n)
        self._tick = 0
        self.touching_ticks = 0
        self.in_band_ticks = 0
        self.peak_normal_n = 0.0

    def sample(self) -> None:
        """One tick: the true normal force (its mean over the judge's force window, as the
        stages' force check takes it); every WIPE_SAMPLE_EVERY ticks, the cells under the
        tool's face erased when that force is in the band."""
        b = self.backend
        T_W_S = b.true_object_pose(self.tgt_obj["id"]) @ self.T_O_S
        self._window.append(float(self.meter.force_W() @ T_W_S.rotation[:, 2]))
        self._tick += 1
        if self._tick % WIPE_SAMPLE_EVERY:
            return
        f = sum(self._window) / len(self._window)
        if f <= 0.05:  # not pressing on it
            return
        self.touching_ticks += 1
        self.peak_normal_n = max(self.peak_normal_n, f)
        if not self.lo <= f <= self.hi:
            return
        self.in_band_ticks += 1
        if self.half is None:
            return
        T_W_tool = b.true_object_pose(self.tool_obj["id"]) @ self.T_O_tool
        T_tool_S = T_W_tool.inverse() @ T_W_S
        p = self.cells_S @ T_tool_S.rotation.T + T_tool_S.translation
        self.erased |= (np.abs(p[:, 0]) <= self.half[0]) & (np.abs(p[:, 1]) <= self.half[1])

    def check(self, st: Stage) -> dict[str, Any]:
        frac = float(self.erased.mean())
        reasons = []
        if self.half is None:
            reasons.append(
                f"{st.name}: the judge cannot measure the face of a "
                f"{self.tool_obj.get('geometry', {}).get('type')} tool (box and cylinder only), "
                "so nothing is counted as erased"
            )
        elif frac < self.min_erased:
            reasons.append(
                f"{st.name}: erased {frac:.0%} of the marking, less than its {self.min_erased:.0%}"
            )
        band = self.in_band_ticks / self.touching_ticks if self.touching_ticks else 0.0
        return {
            "stage": st.name,
            "target": st.target,
            "erased_fraction": round(frac, 4),
            "min_erased": self.min_erased,
            "force_band_n": [self.lo, self.hi],
            "contact_in_band_fraction": round(band, 4),
            "peak_normal_force_n": round(self.peak_normal_n, 3),
            "reasons": reasons,
            "ok": not reasons,
        }


class WorldRecord:
    """Ground truth from *during* a run, for the judge: per spring-loaded button that a press
    stage targets, the deepest travel of its cap and the peak true contact force on it per
    stage. :meth:`sample` is called by the simulation once per tick (sim only; the
    controller never sees any of it)."""

    def __init__(self, plan: Plan, backend: Any, tolerances: JudgeTolerances | None = None) -> None:
        self.model, self.data = backend.model, backend.data
        self.backend, self.plan = backend, plan
        #: the plan's Scene Summary (what the judge compares the true world with)
        self.scene = plan.scene.model_dump(mode="json")
        self.tol = tolerances or JudgeTolerances()
        m = self.model
        root = m.body_rootid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "panda_link0")]
        robot_geoms = np.flatnonzero(m.body_rootid[m.geom_bodyid] == root)
        self.forces = TrueForceMeter(m, self.data, robot_geoms, self.tol.force_window_s)
        geoms = dict(backend.info.object_geom_ids)
        bodies = {k: [b] for k, b in backend.info.object_body_id.items()}
        for k, c in getattr(backend.info, "cloths", {}).items():  # a flex, its vertex bodies
            geoms[k] = (self.forces.flex_side_id(c.flex_id),)
            bodies[k] = list(c.body_ids)
        self._held_geoms = [
            tuple(geoms.get(st.held_object.id, ())) if st.held_object else () for st in plan.stages
        ]
        g = float(np.linalg.norm(m.opt.gravity))
        #: the held part's true weight per stage (the world's support of it is not counted)
        self._held_weight_n = [
            float(m.body_mass[bodies[st.held_object.id]].sum()) * g
            if st.held_object and st.held_object.id in bodies
            else 0.0
            for st in plan.stages
        ]
        #: stage indices that ran, in order
        self.ran: list[int] = []
        #: stage index -> true poses at the end of the stage, before the next one started:
        #: {object id: T_W_obj} for the held part and the target object
        self.at_end: dict[int, dict[str, SE3]] = {}
        self._watch = {st.index: _watched(self.scene, st) for st in plan.stages}
        known = getattr(backend.info, "buttons", {})
        refs = {st.target for st in plan.stages if st.kind == "press"}
        #: latching slots that a press stage targets (the backend's detent says latched)
        self.latches = {
            ref: backend.info.latches[ref]
            for ref in sorted(refs)
            if ref in getattr(backend.info, "latches", {})
        }
        self.buttons = {ref: known[ref] for ref in sorted(refs) if ref in known}
        self.max_travel_m = dict.fromkeys(self.buttons, -math.inf)
        #: per button: stage index -> peak |contact force| on the cap, N
        self.peak_force_n: dict[str, dict[int, float]] = {ref: {} for ref in self.buttons}
        #: per button that is a push-on / push-off switch: its ``switch_at`` travel, m
        self.switch_at_m: dict[str, float] = {}
        world = getattr(backend, "scene", None) or self.scene  # the true world's switches
        for ref in self.buttons:
            _, aff = _part(world, ref)
            if aff is not None and aff.get("switch_at") is not None:
                self.switch_at_m[ref] = float(aff["switch_at"])
        #: per switch: how many times it was switched (pushed past switch_at, then out)
        self.switch_count: dict[str, int] = dict.fromkeys(self.switch_at_m, 0)
        self._switch_armed: dict[str, bool] = dict.fromkeys(self.switch_at_m, True)
        #: wipe stages over a marked surface: stage index -> what the true world erased
        self.wipes: dict[int, WipeRecord] = {}
        for st in plan.stages:
            if st.kind == "wipe" and st.target and st.tool != "tcp":
                _, aff = _part(self.scene, st.target)
                if aff is not None and aff.get("marking"):
                    self.wipes[st.index] = WipeRecord(self, st)
        #: stages that put a cloth into a cavity: stage index -> its share inside at the end
        self.cloths = set(getattr(backend.info, "cloths", {}))
        self.inside_at_end: dict[int, float] = {}
        #: the environment's contact force on each cap (the same meter as the robot's)
        self._caps = {
            ref: TrueForceMeter(m, self.data, np.asarray(b.geom_ids, dtype=int))
            for ref, b in self.buttons.items()
        }

    def snapshot(self, stage_index: int) -> None:
        """Keep the true poses a stage is judged on, as they are now (its end)."""
        ids = self._watch.get(stage_index, ())
        self.at_end[stage_index] = {i: self.backend.true_object_pose(i) for i in ids}
        st = self.plan.stages[stage_index]
        if _containment(self, st):
            self.inside_at_end[stage_index] = inside_fraction(self, st)[0]

    def finish(self) -> None:
        """The run ended: the last stage that ran ends now."""
        if self.ran:
            self.snapshot(self.ran[-1])

    def travel_m(self, ref: str) -> float:
        """The cap's travel now (0 at rest, the button's ``travel`` at its stop)."""
        return float(self.data.qpos[self.buttons[ref].qposadr])

    def contact_force_n(self, ref: str) -> float:
        """Magnitude of the total contact force on the cap now (MuJoCo's contact forces)."""
        return self._caps[ref].force_n()

    def sample(self, stage_index: int) -> None:
        if not self.ran or self.ran[-1] != stage_index:
            if self.ran:
                self.snapshot(self.ran[-1])  # the previous stage's end: nothing moved since
            self.ran.append(stage_index)
        self.forces.sample(
            stage_index, self._held_geoms[stage_index], self._held_weight_n[stage_index]
        )
        wipe = self.wipes.get(stage_index)
        if wipe is not None:
            wipe.sample()
        for ref, at in self.switch_at_m.items():
            x = self.travel_m(ref)
            if self._switch_armed[ref] and x >= at:
                self.switch_count[ref] += 1
                self._switch_armed[ref] = False
            elif x <= SWITCH_REARM_FRACTION * at:
                self._switch_armed[ref] = True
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


def _judged(record: WorldRecord, st: Stage) -> bool:
    """Does the judge check ``st`` itself (a button, a latching slot, a wipe, a cloth put
    into a cavity, a placed part)?"""
    if st.kind == "press" and (st.target in record.buttons or st.target in record.latches):
        return True
    return st.index in record.wipes or _containment(record, st) or bool(_watched(record.scene, st))


def _finished_by(record: WorldRecord, st: Stage) -> Stage | None:
    """The later stage that ran, goes on acting on ``st``'s target with the same held part
    before the hand lets go of it (a DIMM's seat, then its latch press) and is judged
    itself: the moment the task says the part is in place is that stage's end, not
    ``st``'s. None if none."""
    if st.held_object is None or not st.target:
        return None
    for s2 in record.plan.stages[st.index + 1 :]:
        if s2.gripper.command == "open" or s2.held_object is None:
            return None
        if s2.held_object.id != st.held_object.id:
            return None
        if s2.target == st.target and s2.index in record.ran and _judged(record, s2):
            return s2
    return None


def _containment(record: WorldRecord, st: Stage) -> bool:
    """Does ``st`` put a deformable part (a cloth) into a cavity?"""
    if st.kind not in JUDGED_KINDS or not st.target or "." not in st.target:
        return False
    if st.held_object is None or st.held_object.id not in record.cloths:
        return False
    _, aff = _part(record.scene, st.target)
    return aff is not None and aff.get("type") in ("bore", "slot", "socket")


def inside_fraction(record: WorldRecord, st: Stage) -> tuple[float, int]:
    """``(share, n)``: the share of the held cloth's ``n`` vertices now inside the target
    cavity (true world): within its walls (a bore's diameter; a slot's or socket's width
    along x, length along y) and between its mouth and its floor (0 <= z <= depth)."""
    assert st.held_object is not None and st.target
    tgt_obj, aff = _part(record.scene, st.target)
    assert aff is not None
    T_W_A = record.backend.true_object_pose(tgt_obj["id"]) @ SE3.from_dict(aff["pose"])
    p = T_W_A.inverse() @ record.backend.cloth_vertices_W(st.held_object.id)
    depth = float(aff["depth"])
    inside = (p[:, 2] >= 0.0) & (p[:, 2] <= depth)
    if aff["type"] == "bore":
        inside &= np.hypot(p[:, 0], p[:, 1]) <= float(aff["diameter"]) / 2
    else:
        inside &= np.abs(p[:, 0]) <= float(aff["width"]) / 2
        inside &= np.abs(p[:, 1]) <= float(aff["length"]) / 2
    return float(inside.mean()), len(p)


def _containment_check(st: Stage, record: WorldRecord, released: bool) -> dict[str, Any]:
    assert st.held_object is not None and st.target
    cloth = st.held_object.id
    _, aff = _part(record.scene, st.target)
    assert aff is not None
    need = float(aff.get("min_inside_fraction") or DEFAULT_MIN_INSIDE_FRACTION)
    check: dict[str, Any] = {
        "stage": st.name,
        "object": cloth,
        "target": st.target,
        "min_inside_fraction": need,
        "inside_fraction_before_release": record.inside_at_end.get(st.index),
    }
    reasons = []
    if not released:
        reasons.append("the run ended before the hand let go of it")
    else:
        share, n = inside_fraction(record, st)
        let_go = not any(record.backend.fingers_in_contact(cloth))
        check["after_release"] = {"inside_fraction": round(share, 4), "vertices": n,
                                  "let_go": let_go}  # fmt: skip
        if share < need:
            reasons.append(
                f"{share:.0%} of {cloth}'s {n} vertices inside {st.target} after release, "
                f"needs {need:.0%}"
            )
        if not let_go:
            reasons.append("the hand did not let go")
    check["reasons"] = [f"{st.name}: {r}" for r in reasons]
    check["ok"] = not reasons
    return check


def _button_check(plan: Plan, st: Stage, record: WorldRecord) -> dict:
    ref = st.target
    full = record.buttons[ref].travel_m
    travel, final = record.max_travel_m[ref], record.travel_m(ref)
    stages = plan.stages
    peaks = record.peak_force_n[ref]
    over = [i for i, f in peaks.items() if f > stages[i].bounds.force_n]
    at = max(peaks, key=peaks.get) if peaks else st.index
    released = final <= BUTTON_RELEASED_FRACTION * full
    out: dict[str, Any] = {
        "stage": st.name,
        "target": ref,
        "travel_m": round(max(travel, final), 6),
        "full_travel_m": full,
        "final_travel_m": round(final, 6),
        "peak_contact_force_n": round(peaks.get(at, 0.0), 3),
        "force_limit_n": stages[at].bounds.force_n,
        # for the reader (runtime/outcome_text.py): each stage's peak against its own limit
        "contact_force_by_stage": [
            {"stage": stages[i].name, "peak_n": round(f, 3), "limit_n": stages[i].bounds.force_n}
            for i, f in sorted(peaks.items())
        ],
        "travel_fraction": BUTTON_TRAVEL_FRACTION,
        "released_fraction": BUTTON_RELEASED_FRACTION,
    }
    why = [
        f"{stages[i].name}: contact force on {ref} {peaks[i]:.1f} N > "
        f"{stages[i].bounds.force_n:g} N"
        for i in over
    ]
    if not released:
        why.append(
            f"{st.name}: {ref} not released ({final * 1e3:.2f} mm in at the end, "
            f"> {BUTTON_RELEASED_FRACTION * full * 1e3:.2f} mm)"
        )
    if ref in record.switch_at_m:
        # a switch: what counts is that it was switched on, once, and let go
        n = record.switch_count[ref]
        out |= {"switch_at_m": record.switch_at_m[ref], "switched": n, "on": n % 2 == 1}
        out["ok"] = bool(n == 1 and released and not over)
        if n != 1:
            state = "on" if n % 2 == 1 else "off"
            why.insert(0, f"{st.name}: switch switched {n} times ({state})")
        out["reasons"] = why
        return out
    ok = travel >= BUTTON_TRAVEL_FRACTION * full and released
    if travel < BUTTON_TRAVEL_FRACTION * full:
        why.insert(
            0,
            f"{st.name}: {ref} pressed {travel * 1e3:.2f} mm of {full * 1e3:.2f} mm "
            f"(needs {BUTTON_TRAVEL_FRACTION:.0%})",
        )
    out["ok"] = bool(ok and not over)
    out["reasons"] = why
    return out


def _latch_check(plan: Plan, st: Stage, record: WorldRecord, released: bool) -> dict[str, Any]:
    """A press into a latching slot: the seat went down and the detent caught it, both
    latches are shut, the part sits at the slot's depth, and (once the hand opened) the
    hand let go of it and it is still held there."""
    ref, lt = st.target, record.latches[st.target]
    backend, tol = record.backend, record.tol
    latched = bool(backend.latched.get(ref, False))
    q = record.data.qpos
    shut = [
        math.degrees(abs(float(q[a]) - c)) <= LATCH_SHUT_DEG
        for a, c in zip(lt.hinge_qposadr, lt.closed_rad, strict=True)
    ]
    obj, tool_part = _part(record.scene, st.tool)
    tgt_obj, tgt = _part(record.scene, st.target)
    T_W_tool = backend.true_object_pose(obj["id"]) @ SE3.from_dict(tool_part["pose"])
    T_W_tgt = backend.true_object_pose(tgt_obj["id"]) @ SE3.from_dict(tgt["pose"])
    depth = float((T_W_tgt.inverse() @ T_W_tool).translation[2])
    want = float(tgt["depth"])
    reasons = []
    if not latched:
        reasons.append("not latched (the seat was not pushed down past its seating force)")
    if not all(shut):
        reasons.append(f"latches not shut ({sum(shut)} of 2)")
    if abs(depth - want) > tol.depth_m:
        reasons.append(
            f"part at {depth * 1e3:.2f} mm, the slot's depth {want * 1e3:.2f} ± "
            f"{tol.depth_m * 1e3:.2f} mm"
        )
    let_go = not any(backend.fingers_in_contact(obj["id"])) if released else None
    if released and not let_go:
        reasons.append("the hand did not let go")
    return {
        "stage": st.name,
        "target": ref,
        "object": obj["id"],
        "latched": latched,
        "latches_shut": sum(shut),
        "depth_m": round(depth, 6),
        "slot_depth_m": want,
        "depth_tolerance_m": tol.depth_m,
        "let_go": let_go,
        "reasons": [f"{st.name}: {r}" for r in reasons],
        "ok": not reasons,
    }


def _watched(scene: dict[str, Any], st: Stage) -> tuple[str, ...]:
    """Objects whose true pose a stage is judged on: its held part and target object."""
    if st.kind not in JUDGED_KINDS or st.tool == "tcp" or not st.target:
        return ()
    ids = {o["id"] for o in scene["objects"]}
    out = [st.tool.partition(".")[0], st.target.partition(".")[0]]
    return tuple(i for i in out if i in ids)


#: stage kinds whose end is "the part is in place"
JUDGED_KINDS = ("insert", "place", "press")


def _wrap_deg(a: float, period: float) -> float:
    """``a`` reduced to the nearest equivalent turn in ``[-period/2, period/2)``."""
    return (a + period / 2.0) % period - period / 2.0


def _half_extent(geometry: dict[str, Any] | None, R: np.ndarray, u: np.ndarray) -> float | None:
    """Half the extent along ``u`` of a part's box or cylinder turned by ``R`` (None for
    other shapes)."""
    g = geometry or {}
    if g.get("type") == "box":
        return float(np.abs(R.T @ u) @ (0.5 * np.asarray(g["size"], dtype=float)))
    if g.get("type") == "cylinder":
        a = float(R[:, 2] @ u)
        return float(g["radius"]) * math.sqrt(max(0.0, 1.0 - a * a)) + 0.5 * float(
            g["height"]
        ) * abs(a)
    return None


def cavity_play_m(
    geometry: dict[str, Any] | None, R_tgt_obj: np.ndarray, target: dict[str, Any] | None
) -> tuple[float, float]:
    """How far a part's centre can sit off a cavity's axis along the cavity's x and y once
    it is in: half the cavity's width (length; a bore's diameter) less the part's half
    extent there. Zero where either is not stated (a mesh part, a target with no cavity)."""
    if not target or geometry is None:
        return 0.0, 0.0
    if target.get("diameter") is not None:
        spans = (float(target["diameter"]),) * 2
    elif target.get("width") is not None and target.get("length") is not None:
        spans = (float(target["width"]), float(target["length"]))
    else:
        return 0.0, 0.0
    play = []
    for span, u in zip(spans, np.eye(3)[:2], strict=True):
        e = _half_extent(geometry, np.asarray(R_tgt_obj), u)
        play.append(0.0 if e is None else max(0.0, span / 2.0 - e))
    return play[0], play[1]


def _pose_check(
    T_W_tool: SE3,
    T_W_tgt: SE3,
    goal: SE3,
    symmetry_deg: float | None,
    tol: JudgeTolerances,
    play_m: tuple[float, float] = (0.0, 0.0),
) -> tuple[dict[str, float], list[str]]:
    """Depth, lateral offset, tilt and yaw of the tool in the target frame vs the plan.

    The lateral offset may exceed ``lateral_m`` by the cavity's play (``play_m`` along its
    x and y, :func:`cavity_play_m`): a card seated in a slot 2 mm longer than itself may
    rest 1 mm off centre. The yaw is the smallest turn from the planned one that the
    target cannot tell apart from it (``symmetry_deg``: a square slot takes the part back
    at 90 deg, a round bore at any angle, when the yaw is not checked)."""
    rel = T_W_tgt.inverse() @ T_W_tool
    R_err = goal.rotation.T @ rel.rotation
    yaw = turn_deg(np.eye(3), R_err)  # about the target's axis, tilt removed
    d = rel.translation[:2] - goal.translation[:2]
    m = {
        "depth_m": round(float(rel.translation[2]), 6),
        "lateral_m": round(float(np.linalg.norm(d)), 6),
        "tilt_deg": round(math.degrees(math.acos(np.clip(R_err[2, 2], -1.0, 1.0))), 3),
        "yaw_deg": round(yaw if symmetry_deg is None else _wrap_deg(yaw, symmetry_deg), 3),
    }
    round_target = symmetry_deg is None
    bad = []
    if round_target:  # a bore: the play is radial (the smaller, should the part be tilted)
        excess = float(np.linalg.norm(d)) - min(play_m)
    else:
        excess = float(np.linalg.norm(np.maximum(np.abs(d) - np.asarray(play_m), 0.0)))
    if any(play_m):
        m["play_m"] = [round(float(p), 6) for p in play_m]
    if excess > tol.lateral_m:
        allowed = f"{tol.lateral_m * 1e3:.2f} mm" + (
            f" + the target's play {play_m[0] * 1e3:.2f} / {play_m[1] * 1e3:.2f} mm"
            if any(play_m)
            else ""
        )
        bad.append(f"lateral offset {m['lateral_m'] * 1e3:.2f} mm > {allowed}")
    if m["tilt_deg"] > tol.tilt_deg:
        bad.append(f"tilt {m['tilt_deg']:.2f} deg > {tol.tilt_deg:.2f} deg")
    if not round_target and abs(m["yaw_deg"]) > tol.yaw_deg:
        bad.append(f"yaw {m['yaw_deg']:.2f} deg > {tol.yaw_deg:.2f} deg")
    return m, bad


def _placement_check(plan: Plan, st: Stage, record: WorldRecord, released: bool) -> dict[str, Any]:
    scene, tol, i = record.scene, record.tol, st.index
    obj, tool_part = _part(scene, st.tool)
    tgt_obj, tgt = _part(scene, st.target)
    if tgt and tgt.get("tilt_tolerance_deg") is not None:  # the target's own requirement
        tol = replace(tol, tilt_deg=float(tgt["tilt_tolerance_deg"]))
    goal = st.goal_tool_I.to_se3()
    want = float(goal.translation[2])
    symmetry = yaw_symmetry_deg(tgt)

    def poses(T: dict[str, SE3]) -> tuple[SE3, SE3]:
        return (
            T[obj["id"]] @ SE3.from_dict(tool_part["pose"]),
            T[tgt_obj["id"]] @ SE3.from_dict(tgt["pose"]),
        )

    at = record.at_end.get(i) or {
        k: record.backend.true_object_pose(k) for k in _watched(scene, st)
    }
    T_W_tool, T_W_tgt = poses(at)
    play = cavity_play_m(obj.get("geometry"), T_W_tgt.rotation.T @ at[obj["id"]].rotation, tgt)
    m, reasons = _pose_check(T_W_tool, T_W_tgt, goal, symmetry, tol, play)
    if abs(m["depth_m"] - want) > tol.depth_m:
        reasons.insert(
            0,
            f"depth {m['depth_m'] * 1e3:.2f} mm, planned {want * 1e3:.2f} ± "
            f"{tol.depth_m * 1e3:.2f} mm",
        )
    check: dict[str, Any] = {
        "stage": st.name,
        "object": obj["id"],
        "target": st.target,
        "planned_depth_m": want,
        "in_place": m | {"ok": not reasons},
        # what it was judged against (for the reader, runtime/outcome_text.py)
        "tolerance": {
            "depth_m": tol.depth_m,
            "lateral_m": tol.lateral_m,
            "tilt_deg": tol.tilt_deg,
            "yaw_deg": None if symmetry is None else tol.yaw_deg,
        },
    }
    reasons = [f"{st.name} in place: {r}" for r in reasons]
    if released:
        now = {k: record.backend.true_object_pose(k) for k in _watched(scene, st)}
        f, after = _pose_check(*poses(now), goal, symmetry, tol, play)
        # it may drop to a bore's stated floor (the part rests on it), never further
        floor_m = float(tgt.get("depth", want)) if tgt else want
        fall = f["depth_m"] - m["depth_m"]
        if fall < -tol.depth_m:
            after.insert(0, f"pulled out {-fall * 1e3:.2f} mm with the hand")
        elif f["depth_m"] > max(floor_m, want) + tol.depth_m:
            after.insert(0, f"fell {fall * 1e3:.2f} mm further, past the target's floor")
        let_go = not any(record.backend.fingers_in_contact(obj["id"]))
        if not let_go:
            after.append("the hand did not let go")
        check["after_release"] = (
            f | {"fell_m": round(fall, 6), "let_go": let_go} | {"ok": not after}
        )
        reasons += [f"{st.name} after release: {r}" for r in after]
    check["ok"] = not reasons
    check["reasons"] = reasons
    return check


def judge(
    plan: Plan,
    backend: Any,
    record: WorldRecord | None = None,
    completed: bool = True,
) -> dict[str, Any]:
    """Judge the run from the simulated world.

    Args:
        plan: the plan that ran.
        backend: the simulation, in its final state.
        record: what the simulation sampled during the run (without it, the final state is
            all there is: every stage is taken to have ran and ended now).
        completed: every stage ran to its end (else the after-release checks are skipped:
            the run stopped before it could release).

    Returns:
        ``{"checks": [...], "ok": bool, "reasons": [str], "stage_forces": [...],
        "true_peak_force_n": float}``.
    """
    stages = plan.stages
    if record is None:
        record = WorldRecord(plan, backend)
        for st in stages:
            record.sample(st.index)
    record.finish()
    ran = set(record.ran)
    checks: list[dict[str, Any]] = []
    reasons: list[str] = []
    failed_stage: str | None = None
    for st in stages:
        if st.index not in ran:
            continue
        if st.kind == "press" and st.target in record.buttons:
            c = _button_check(plan, st, record)
            checks.append(c)
            if not c["ok"]:
                failed_stage = failed_stage or st.name
                # what failed, stage by stage (the contact force of the stage over its own
                # limit, the travel, the release) rather than one line for all of them
                reasons += c["reasons"] or [
                    f"{st.name}: button not pressed and released within limits"
                ]
            continue
        opened_later = any(
            s.gripper.command == "open" and s.index in ran for s in stages[st.index + 1 :]
        )
        if st.index in record.wipes:
            c = record.wipes[st.index].check(st)
            checks.append(c)
            if c["reasons"]:
                failed_stage = failed_stage or st.name
            reasons += c["reasons"]
            continue
        if st.kind == "press" and st.target in record.latches:
            c = _latch_check(plan, st, record, released=completed and opened_later)
            checks.append(c)
            if c["reasons"]:
                failed_stage = failed_stage or st.name
            reasons += c["reasons"]
            continue
        if _containment(record, st):
            c = _containment_check(st, record, released=completed and opened_later)
        elif _watched(record.scene, st):
            c = _placement_check(plan, st, record, released=completed and opened_later)
        else:
            continue
        checks.append(c)
        later = _finished_by(record, st)
        if later is not None:  # reported, not counted: a later stage claims the part's place
            c["superseded_by"] = later.name
            continue
        if c["reasons"]:
            failed_stage = failed_stage or st.name
        reasons += c["reasons"]
    forces = []
    for i in record.ran:
        st = stages[i]
        limit = float(st.bounds.force_n)
        peak = record.forces.peak_n.get(i, 0.0)
        over = peak > limit
        forces.append(
            {
                "stage": st.name,
                "true_peak_force_n": round(peak, 3),
                "true_peak_raw_force_n": round(record.forces.peak_raw_n.get(i, 0.0), 3),
                "guard_limit_n": limit,
                "ok": not over,
            }
        )
        if over:
            failed_stage = failed_stage or st.name
            reasons.append(
                f"{st.name}: true contact force {peak:.1f} N above the guard limit {limit:.1f} N"
            )
    if not checks:
        reasons.append("no stage that places a part ran to be judged")
    return {
        "checks": checks,
        "stage_forces": forces,
        "true_peak_force_n": round(max((f["true_peak_force_n"] for f in forces), default=0.0), 3),
        "reasons": reasons,
        "failed_stage": failed_stage,
        "ok": not reasons,
    }
