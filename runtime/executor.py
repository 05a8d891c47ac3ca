"""The stage executor: one control tick at 1 kHz, stage after stage, on any backend.

Per tick: read state → robot model → wrench estimate ``F_ext = (J^T)^+ tau_ext`` →
reactive behavior (tactile residual at 25 Hz) → composer (``T_W_I · T_I_traj(t) · ΔT``) →
admittance correction → Cartesian impedance → torque safety → guards → command.

The arithmetic from the wrench estimate to the safe torque is one :class:`StageTick`
(``tick.py``: compiled C, or the Python reference); this module keeps what is decided per
tick — the residual stream's freshness, gripper commands, guards, recovery, events, log.
Every stage's tick is built before the run, so a stage change costs no control tick.
"""

from __future__ import annotations

import gc
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from costream_plan.model import Plan, Stage
from costream_plan.se3 import SE3
from costream_runtime.backend import Backend, Command
from costream_runtime.composer import Composer, Stamped
from costream_runtime.controllers import CartesianImpedance, TorqueSafety
from costream_runtime.envelope import enforce, load_envelope
from costream_runtime.gripper import (
    CLOSING_AXIS_TCP,
    MAX_WIDTH_M,
    GripperGoal,
    grasp_goal_for,
    move,
)
from costream_runtime.guards import Observation
from costream_runtime.recorder import Recorder
from costream_runtime.robot_model import RobotModel
from costream_runtime.supervisor import Event, Supervisor
from costream_runtime.tick import LOG_COLUMNS, OUT_INDEX, StageTick, make_tick

GRIPPER_SETTLE_S = 0.15
SAFE_STOP_HOLD_S = 0.5
#: consecutive broken (non-finite) joint-torque samples after which the wrench stream
#: counts as lost: the stage stops safely (single broken samples are dropped)
WRENCH_LOST_TICKS = 20
#: failure conditions that persist rather than happen (held off during their own recovery)
STATE_GUARDS = frozenset({"slip", "lost_track"})


@dataclass
class StageResult:
    name: str
    outcome: str  # "done" | "safe_stop"
    t_start_s: float
    t_end_s: float
    retries: int = 0
    peak_force_n: float = 0.0

    def summary(self) -> dict[str, Any]:
        """The stage's line in a run's ``summary.json``."""
        return {
            "name": self.name,
            "outcome": self.outcome,
            "t_start_s": round(self.t_start_s, 4),
            "t_end_s": round(self.t_end_s, 4),
            "retries": self.retries,
            "peak_force_n": round(self.peak_force_n, 3),
        }


@dataclass
class ExecutionResult:
    stages: list[StageResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    completed: bool = False
    safe_stopped: bool = False


def uses_tactile(stage: Stage) -> bool:
    """Does ``stage`` read the tactile estimate (a residual it composes, or a slip or
    lost-track guard)?"""
    return bool(stage.composition.owned.residual) or bool(
        stage.guards.failure_types() & {"slip", "lost_track"}
    )


def _motion_start(stage: Stage) -> SE3:
    """The first sample of a stage's nominal motion: ``T_I_tcp(0)``."""
    return SE3.from_pos_quat(stage.motion.pos[0], stage.motion.quat_wxyz[0])


def _dist(a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    return math.sqrt(float(d @ d))


class Hooks:
    """Optional per-tick callbacks (perturbations in sim, progress display)."""

    def on_tick(self, stage: Stage, t_stage_s: float, now_s: float) -> None: ...

    def on_event(self, event: Event) -> None: ...


class Executor:
    """Executes a verified plan's stages on a backend."""

    def __init__(
        self,
        plan: Plan,
        backend: Backend,
        model: RobotModel,
        recorder: Recorder,
        reactive: Any | None = None,
        ablate_reactive: bool = False,
        reactives: dict[str, Any] | None = None,
        hooks: Hooks | None = None,
        perception: Any | None = None,
        tick: str | None = None,
    ) -> None:
        self.plan, self.backend, self.model, self.rec = plan, backend, model, recorder
        self.dt = backend.dt_s
        self.reactive = reactive
        #: one tactile estimator per held object (id -> estimator): each stage uses the one
        #: of the part it holds (or grasps); None: ``reactive`` serves every stage
        self.reactives = reactives
        self.ablate = ablate_reactive
        self.hooks = hooks or Hooks()
        self.perception = perception  # re-observation for the `reground` recovery
        #: torque and torque-rate limits from the runtime's safety envelope, never the plan;
        #: every plan is checked against it here, whichever way it arrived
        self.envelope = load_envelope(plan.platform.id)
        enforce(plan)
        self.safety = TorqueSafety(self.envelope.torque_limits(), self.dt)
        self.F_filt = np.zeros(6)
        #: the tracking integral's wrench (world axes), carried from stage to stage
        self.integral_W = np.zeros(6)
        g = plan.platform.gripper
        w0 = float(plan.scene.robot.gripper_width)
        self.gripper = {"command": "keep", "width_m": w0, "force_n": g.release_force_n}
        self.gripper_speed_mps = float(g.speed_mps)
        #: the hand's goal, as the real hand is commanded (franka::Gripper move / grasp);
        #: a task that starts with a part in the hand keeps gripping it (a move to its width
        #: would leave the pads touching it with no squeeze, and it would slide out)
        self.gripper_goal: GripperGoal = self._start_goal(w0)
        self._width_hist: list[float] = []
        #: the grasp goal that follows a preshape move (None: none pending)
        self._pending_grasp: GripperGoal | None = None
        self._preshape_from_m = 0.0
        self._gripper_moving = False
        self.result = ExecutionResult()
        self.peak_force = 0.0
        # the tighter of the robot model's and the envelope's joint ranges
        self._q_min = np.maximum(model.q_min, self.envelope.q_min)
        self._q_max = np.minimum(model.q_max, self.envelope.q_max)
        #: joint speeds beyond which a stage stops safely, whatever its plan says
        self._dq_max = np.asarray(self.envelope.hardware["joint_velocity_radps"], dtype=float)
        self._tick = 0
        self._t_tick_ns = 0
        #: set to a list to record each tick's control time (ns, state in -> command out)
        self.tick_ns: list[int] | None = None
        self.tick_tactile: list[bool] = []  # per timed tick: did a tactile frame arrive
        #: "compiled" (C, when built) or "python" (the reference); None = the default
        self.tick_kind = tick
        self.tick_used: str | None = None  # which one ran
        #: per held part: its in-hand pose ``T_tcp_obj`` as estimated when the grasp closed
        #: (the measured TCP and the believed part pose; see :meth:`_in_hand_estimate`)
        self.in_hand: dict[str, SE3] = {}

    # ---- helpers ------------------------------------------------------------------------
    def _event(self, ev: Event) -> None:
        self.result.events.append(ev)
        self.hooks.on_event(ev)

    def _read(self) -> Any:
        """Read the backend's state and update the robot model (the tick's timer starts here)."""
        s = self.backend.read()
        self._t_tick_ns = time.perf_counter_ns()  # control work starts once the state is in
        self.model.update(s.q, s.dq)
        self._width_hist.append(s.gripper_width_m)
        if len(self._width_hist) > 200:
            del self._width_hist[:100]
        self._gripper_moving = s.gripper_moving
        return s

    def _gripper_settled(self) -> bool:
        if self._gripper_moving:  # a hardware hand still executing its goal
            return False
        n = int(GRIPPER_SETTLE_S / self.dt)
        h = self._width_hist[-n:]
        return len(h) >= n and (max(h) - min(h)) < 2e-4

    # ---- the run --------------------------------------------------------------------------
    def run(self) -> ExecutionResult:
        # Everything allocated so far (models, plan, world) lives for the whole run: move it
        # out of the garbage collector's reach so collections during the 1 kHz loop stay short.
        # Every stage's tick is built now, so that a stage change costs no control tick.
        ticks = [self.stage_tick(stage) for stage in self.plan.stages]
        gc.collect()
        gc.freeze()
        for stage, tick in zip(self.plan.stages, ticks, strict=True):
            res = self.run_stage(stage, tick)
            self.result.stages.append(res)
            if res.outcome != "done":
                self.result.safe_stopped = True
                self.hold_safe(SAFE_STOP_HOLD_S)
                return self.result
        self.result.completed = True
        return self.result

    def stage_tick(self, stage: Stage) -> StageTick:
        """The control tick of one stage (compiled or the Python reference)."""
        return make_tick(
            stage,
            self.safety,
            self.F_filt,
            self.dt,
            self.ablate,
            q_limits=(self._q_min, self._q_max),
            kind=self.tick_kind,
            integral_W=self.integral_W,
        )

    def run_stage(self, stage: Stage, tick: StageTick | None = None) -> StageResult:
        tick = tick or self.stage_tick(stage)
        self._retarget_tool(stage, tick)
        T_W_I = tick.T_W_I
        frame = tick.frame
        s = self._read()
        if stage.grounding.source == "current_pose":
            # anchored at the TCP pose the stage starts from: where the arm is, not where the
            # plan expected it (a guarded descent that met contact early, a press that
            # stopped on its part); the motion's first sample is the nominal start
            T_W_I = self.model.T_W_tcp @ _motion_start(stage).inverse()
            tick.set_anchor(T_W_I, T_W_I.rotation if frame == "task" else tick.R_W_F)
        tick.begin(self.model.raw_terms()[0])
        R_W_F = tick.R_W_F
        self.tick_used = tick.kind
        comp = tick.composer
        broken = 0 if tick.sense(self.model.raw_terms()[2], s.tau_ext) else 1
        tick.tare()  # the wrench estimate reads zero at stage start (payload, model error)
        sup = Supervisor(stage)
        t0 = t_begin = s.t_s  # t0 restarts with each recovery attempt, t_begin does not
        needs_gripper = any(
            g.type in ("object_in_gripper", "released") for g in stage.guards.success
        )
        T_tcp_tool = tick.T_tcp_tool
        anchor = Stamped(T_W_I, t0)
        grip = stage.gripper
        if grip.command == "open":
            self.gripper = grip.model_dump()
            self.gripper_goal = move(float(grip.width_m), self.gripper_speed_mps)
        holding = stage.held_object is not None and grip.command != "close"
        if self.reactives is not None:
            held = stage.held_object.id if stage.held_object else None
            self.reactive = self.reactives.get(held)
        use_tactile = (
            self.reactive is not None
            and not self.ablate
            and holding
            and self.reactive.T_tcp_s is not None
            and uses_tactile(stage)
        )
        if use_tactile:
            self.reactive.next_t_s = t0
        self._event(Event(t0, stage.name, "stage_start", "", 0.0, stage.kind))
        t_motion, backing_to = 0.0, None
        replay_to = -math.inf
        has_no_progress = "no_progress" in stage.guards.failure_types()
        min_lag_m = next(
            (float(g.min_advance_m) for g in stage.guards.failure if g.type == "no_progress"),
            0.0,
        )
        residual: Stamped | None = None
        search_base: SE3 | None = None  # the anchor a search_retry steps about
        min_hold_w = float(self.plan.platform.gripper.holding_min_width_m)
        retries = 0
        peak = 0.0
        duration = comp.duration_s
        obs = Observation(
            t_stage_s=0.0,
            t_motion_s=0.0,
            motion_duration_s=duration,
            F_ext_F=tick.F_F,  # a view: the tick writes it in place
            progress_m=0.0,
            pose_error_m=0.0,
            q=s.q,
            q_min=self._q_min,
            q_max=self._q_max,
            gripper_width_m=s.gripper_width_m,
            gripper_commanded=self.gripper.get("command", "keep"),
            gripper_settled=False,
            holding=holding,
        )
        out = tick.out
        i_prog, i_lag = OUT_INDEX["progress"][0], OUT_INDEX["lag"][0]
        i_perr, i_fmag = OUT_INDEX["pose_err"][0], OUT_INDEX["fmag"][0]
        i_margin = OUT_INDEX["joint_margin"][0]
        i_pnom, i_pmeas = OUT_INDEX["p_nom"][0], OUT_INDEX["p_meas"][0]
        # axes (composition frame) whose position the force loop, not the motion, decides
        force_xyz = np.asarray(stage.composition.owned.mask("force")[:3], dtype=float)
        free_F = 1.0 - force_xyz if force_xyz.any() else None
        obs.force_owned = free_F is not None and not self.ablate
        rec_row = out[:LOG_COLUMNS]
        pose_cmd = (tick.p_cmd, tick.R_cmd)  # views: the tick writes them in place
        stage_index = stage.index
        dq_max = self._dq_max.tolist()
        dq_limit_min = min(dq_max)
        model, hooks, rec = self.model, self.hooks, self.rec
        while True:
            now = s.t_s
            t_stage = now - t0
            hooks.on_tick(stage, t_stage, now)
            # reactive behavior (25 Hz)
            tactile_now = use_tactile and self.reactive.due(now)
            if tactile_now:
                est = self.reactive.update(now)
                # stamped with the frame's capture time: the staleness rule sees its age
                residual = Stamped(est.residual_tcp if est.ok else None, est.t_s)
                if est.ok:  # progress on the part where the tactile estimate puts it now
                    T_now = est.residual_tcp.inverse() @ T_tcp_tool
                    tick.set_measured_tool(T_now.translation)
                obs.slip_m, obs.slip_rad, obs.tactile_lost = (
                    est.slip_m,
                    est.slip_rad,
                    est.lost_track,
                )
                rec.tactile(now, est)
            # compose, admittance, impedance, torque safety (velocity feed-forward: the
            # anchored nominal motion's own twist, reversed while backing off)
            tick.step(model, s.q, s.dq, t_motion, now, anchor, residual, backing_to is not None)
            # gripper: the grasp is commanded once, when the approach motion has ended
            if (
                grip.command == "close"
                and t_motion >= duration
                and self.gripper.get("command") != "close"
            ):
                self._width_hist.clear()
                self._preshape_from_m = s.gripper_width_m
                self.gripper_goal, self._pending_grasp = self._grasp_goals(stage, s.gripper_width_m)
                self.gripper = grip.model_dump()
                tick.hold_integral()  # the arm stands still while the fingers close
            elif (
                self._pending_grasp is not None
                and self._gripper_settled()
                # at the preshape width, or stopped short of it on the part (not: not yet
                # started moving)
                and (
                    abs(s.gripper_width_m - self.gripper_goal.width_m) < 1e-3
                    or s.gripper_width_m < self._preshape_from_m - 1e-3
                )
            ):
                # preshaped: the fingers are near the part; close on it slowly
                self._width_hist.clear()
                self.gripper_goal, self._pending_grasp = self._pending_grasp, None
            # guards; progress: the tool's position along the task frame's z (measured)
            progress = float(out[i_prog])
            peak = max(peak, float(out[i_fmag]))
            obs.t_stage_s, obs.t_motion_s, obs.progress_m = t_stage, t_motion, progress
            if free_F is None:
                obs.pose_error_m = float(out[i_perr])
            else:  # tracking error on the motion's own axes (not those the force loop owns)
                d_F = (out[i_pnom : i_pnom + 3] - out[i_pmeas : i_pmeas + 3]) @ R_W_F
                obs.pose_error_m = float(np.linalg.norm(d_F * free_F))
            obs.joint_margin_rad = float(out[i_margin])
            obs.q, obs.gripper_width_m = s.q, s.gripper_width_m
            obs.part_in_hand = not holding or s.gripper_width_m >= min_hold_w
            obs.gripper_commanded = self.gripper.get("command", "keep")
            obs.gripper_settled = (
                needs_gripper and self._pending_grasp is None and self._gripper_settled()
            )
            # no_progress measures a stall only while the part lags its own nominal motion:
            # not while backing off, replaying, or following a slow nominal; a replay
            # counts again once it is back within min_advance of where it failed (one that
            # stalls just short of that point is stalled, not recovering)
            recovering = backing_to is not None or progress < replay_to - min_lag_m
            if sup.suppressed and not recovering:
                sup.suppressed.clear()  # the replay is back where the failure happened
            if has_no_progress and (recovering or float(out[i_lag]) < min_lag_m):
                sup.state.best_progress_m, sup.state.t_best_s = progress, t_stage
            decision = sup.evaluate(obs, now)
            if decision.action == "continue":
                if tick.safe_stop:
                    decision = sup.fallback_stop("anchor", now)
                elif broken > WRENCH_LOST_TICKS:
                    decision = sup.fallback_stop("wrench", now)
                elif (fault := getattr(self.backend, "fault", None)) is not None:
                    decision = self._robot_fault(sup, fault, now)
                elif (
                    max(map(abs, s.dq.tolist())) > dq_limit_min
                    and (v := max(abs(a) / b for a, b in zip(s.dq.tolist(), dq_max, strict=True)))
                    > 1.0
                ):  # the envelope's joint speeds (cheap pre-check against the lowest)
                    decision = sup.envelope_stop("joint_velocity", v, now)
            if self.tick_ns is not None:
                self.tick_ns.append(time.perf_counter_ns() - self._t_tick_ns)
                self.tick_tactile.append(tactile_now)
            rec.tick_row(now, stage_index, rec_row, s.gripper_width_m, progress, tick.F_F)
            self.backend.apply(
                Command(
                    tick.tau,
                    float(self.gripper["width_m"]),
                    float(self.gripper["force_n"]),
                    self.gripper_goal,
                    pose_cmd,
                )
            )
            for ev in decision.events:
                self._event(ev)
            if decision.action == "advance":
                if grip.command == "close":
                    self._grasp_closed(stage, T_W_I, now)
                break
            if decision.action == "safe_stop":
                tick.finish()
                return StageResult(stage.name, "safe_stop", t_begin, now, retries, peak)
            if decision.action == "recover":
                retries += 1
                rule = decision.rule  # a recovery always carries its rule
                back = float(rule.back_off_m)
                t_motion = min(t_motion, duration)  # rewind at once, no dead time
                backing_to = self._rewind_time(comp, t_motion, progress - back, T_tcp_tool)
                replay_to = progress  # no_progress waits until the replay gets back here
                if rule.on in STATE_GUARDS:
                    sup.suppressed.add(rule.on)
                t0 = now  # each attempt gets the stage's full timeout
                sup.restart(0.0)
                tick.reset_admittance()
                if rule.action == "reground":
                    new = self._reground(stage, T_W_I)
                    if new is not None:
                        moved_m, moved_rad = T_W_I.distance(new)
                        self._event(
                            Event(
                                now,
                                stage.name,
                                "reground",
                                decision.rule.on,
                                moved_m,
                                f"anchor moved {moved_m * 1000:.2f} mm, "
                                f"{math.degrees(moved_rad):.2f} deg",
                            )
                        )
                        T_W_I = new
                        search_base = None  # a search goes on about the re-observed anchor
                        tick.set_anchor(T_W_I, T_W_I.rotation if frame == "task" else R_W_F)
                    anchor = Stamped(T_W_I, now)  # re-latched (hold_last if no observation)
                elif rule.action == "search_retry":
                    if search_base is None:
                        search_base = T_W_I
                    T_W_I, note = self._search_point(rule, sup.retries_used[rule.on], search_base)
                    # elsewhere the part may stop sooner than where it failed: no_progress
                    # counts again once the back-off has ended (while the part lags)
                    replay_to = -math.inf
                    self._event(Event(now, stage.name, "search", rule.on, 0.0, note))
                    tick.set_anchor(T_W_I, T_W_I.rotation if frame == "task" else R_W_F)
                    anchor = Stamped(T_W_I, now)
            # advance nominal time (backwards while backing off)
            if backing_to is not None:
                t_motion -= self.dt
                if t_motion <= backing_to:
                    t_motion, backing_to = backing_to, None
            else:
                t_motion = min(t_motion + self.dt, duration + 10.0)
            s = self._read()
            broken = 0 if tick.sense(model.raw_terms()[2], s.tau_ext) else broken + 1
        tick.finish()
        self.peak_force = max(self.peak_force, peak)
        return StageResult(stage.name, "done", t_begin, s.t_s, retries, peak)

    def _robot_fault(self, sup: Supervisor, fault: str, now: float) -> Any:
        """A robot-side error (libfranka: a reflex, a communication or motion-generator
        violation) as a supervisor decision: a force reflex goes through the stage's
        ``excess_force`` rule (its recovery re-arms the robot); anything else stops safely."""
        force = bool(getattr(self.backend, "fault_is_force", lambda: False)())
        decision = sup.robot_error(fault, now, force)
        self.backend.clear_fault(recover=decision.action == "recover")
        return decision

    def _grasp_closed(self, stage: Stage, T_W_I: SE3, now: float) -> None:
        """The grasp has closed: estimate the part's in-hand pose, and take the tactile
        reference relative to it (so the residual measures the grasp's own offset too)."""
        nominal = None
        if stage.held_object is not None:
            nominal = self._in_hand_estimate(stage, T_W_I)
            self.in_hand[stage.held_object.id] = nominal
        if self.reactive is not None and self.reactive.set_reference(now, nominal):
            note = self.reactive.grasp_note
            # The reactive behavior's measurement of the grasp refines the in-hand
            # estimate (all six axes, through the later stages' tool), unless ablated.
            C = None if self.ablate or nominal is None else self.reactive.take_grasp_offset()
            if C is not None:
                assert stage.held_object is not None
                self.in_hand[stage.held_object.id] = C @ nominal
                note += "; the in-hand estimate takes it"
            self._event(Event(now, stage.name, "tactile_reference", "", 0.0, note))

    def _in_hand_estimate(self, stage: Stage, T_W_I: SE3) -> SE3:
        """Where the part is in the hand when the grasp has closed, from what the robot
        knows: its measured TCP and the part's believed pose (under the stage's current,
        possibly re-grounded anchor). A guarded descent that stopped short, or an arm that
        tracked its goal only to within its stiffness, holds the part elsewhere than the
        plan's ``T_obj_tcp`` says; along the closing axis the fingers centre the part as
        planned, so that coordinate stays the plan's."""
        assert stage.held_object is not None
        T_tcp_obj_plan = stage.held_object.T_obj_tcp.to_se3().inverse()
        goal_W = T_W_I @ stage.anchor.to_se3().inverse() @ stage.goal_tcp_W.to_se3()
        T_W_obj = goal_W @ T_tcp_obj_plan
        est = self.model.T_W_tcp.inverse() @ T_W_obj
        t = est.translation.copy()
        y = CLOSING_AXIS_TCP
        t += (float(T_tcp_obj_plan.translation @ y) - float(t @ y)) * y
        return SE3(est.rotation, t)

    def _retarget_tool(self, stage: Stage, tick: StageTick) -> None:
        """A stage whose tool is part of a held part whose in-hand pose was estimated at
        the grasp: re-target its nominal motion onto the estimated tool (before its first
        tick)."""
        ho = stage.held_object
        if ho is None or ho.id not in self.in_hand or stage.tool.partition(".")[0] != ho.id:
            return
        T_tcp_tool_plan = stage.T_tool_tcp.to_se3().inverse()
        T_obj_tool = ho.T_obj_tcp.to_se3() @ T_tcp_tool_plan
        est = self.in_hand[ho.id] @ T_obj_tool
        tick.set_tool_estimate(est, T_tcp_tool_plan @ est.inverse())

    def _start_goal(self, width_m: float) -> GripperGoal:
        """The hand's goal before the first stage: ``move`` to the start width, or the
        ``grasp`` of the part the scene says it already holds (as the first stage holds it)."""
        held = self.plan.stages[0].held_object if self.plan.stages else None
        if self.plan.scene.robot.held_object is None or held is None:
            return move(width_m, self.gripper_speed_mps)
        g = self.plan.platform.gripper
        obj, grasp = self.plan.scene.grasp_of(f"{held.id}.{held.grasp}")
        force = (grasp.force_n if grasp is not None else None) or g.grasp_force_n
        return self._closing_goal(obj, held.T_obj_tcp, force, g.grasp_speed_mps or g.speed_mps)

    def _closing_goal(
        self, obj: Any, T_obj_tcp: Any, force_n: float, speed_mps: float
    ) -> GripperGoal:
        """``grasp(width, speed, force, epsilon)`` on ``obj`` held at ``T_obj_tcp`` (plan
        models; either None: any width)."""
        return grasp_goal_for(
            None if obj is None else obj.model_dump(mode="json"),
            None if T_obj_tcp is None else T_obj_tcp.model_dump(mode="json"),
            speed_mps,
            float(force_n),
            float(self.plan.platform.gripper.grasp_epsilon_m),
        )

    def _grasp_goals(
        self, stage: Stage, width_now_m: float
    ) -> tuple[GripperGoal, GripperGoal | None]:
        """The hand's goals for closing on the stage's object: ``(first, then)``.

        With the calibration's ``preshape_clearance_m`` and a predictable width, a fast
        ``move`` to that clearance short of the part, then the ``grasp`` at
        ``grasp_speed_mps``; otherwise the grasp alone (``then`` None)."""
        g = self.plan.platform.gripper
        slow = g.grasp_speed_mps or g.speed_mps
        goal = self._grasp_goal(stage, slow)
        clearance = g.preshape_clearance_m
        predicted = goal.epsilon_outer_m < MAX_WIDTH_M  # the width is known
        if clearance is None or not predicted or width_now_m <= goal.width_m + clearance:
            return goal, None
        return move(goal.width_m + clearance, self.gripper_speed_mps), goal

    def _grasp_goal(self, stage: Stage, speed_mps: float | None = None) -> GripperGoal:
        """``grasp(width, speed, force, epsilon)`` for the object this stage closes on: the
        width the believed geometry predicts (any width when it cannot be predicted)."""
        obj, grasp = self.plan.scene.grasp_of(stage.target)
        force = stage.gripper.force_n or self.plan.platform.gripper.grasp_force_n
        pose = None if grasp is None else grasp.pose
        return self._closing_goal(obj, pose, force, speed_mps or self.gripper_speed_mps)

    def _reground(self, stage: Stage, T_W_I: SE3) -> SE3 | None:
        """Solve the stage's stored grounding problem again on freshly observed object poses
        (warm-started from the current anchor). None without a perception source."""
        problem = [t.model_dump(mode="json") for t in stage.grounding.problem]
        if self.perception is None or not problem:
            return None
        from costream_plan.grounding import solve
        from costream_plan.grounding.problem import build_terms

        seen: dict[str, SE3] = {}

        def observe(obj: str) -> SE3:
            if obj not in seen:
                seen[obj] = self.perception.observe(obj)
            return seen[obj]

        terms = build_terms(problem, observe)
        if len(terms) == 1 and terms[0].kind == "frame_align":
            return terms[0].T_W_target
        tol = float(stage.grounding.tolerance)
        return solve(terms, warm_start=T_W_I, tolerance=max(tol, 1e-6)).T_W_I

    @staticmethod
    def _search_point(rule: Any, attempt: int, base: SE3) -> tuple[SE3, str]:
        """The anchor of a ``search_retry``'s ``attempt``-th try (1-based): ``base`` shifted
        by ``step_m`` x (+1, -1, +2, -2, ...)[attempt - 1] along the search axis."""
        n = (attempt + 1) // 2 * (1 if attempt % 2 else -1)
        s = rule.search
        axis = np.asarray(s.axis_I, dtype=float)
        off_m = float(s.step_m) * n
        T = base @ SE3.from_translation(axis * off_m)
        note = (
            f"try {attempt}/{rule.max_retries}: anchor {off_m * 1e3:+.2f} mm along the task "
            f"frame's [{axis[0]:+.2f}, {axis[1]:+.2f}, {axis[2]:+.2f}]"
        )
        return T, note

    @staticmethod
    def _rewind_time(comp: Composer, t_motion: float, progress_m: float, T_tcp_tool: SE3) -> float:
        """The latest motion time before ``t_motion`` whose nominal tool progress
        is at most ``progress_m`` (the measured progress minus the back-off distance), so
        that backing off really lifts the part even when the command ran ahead of it."""
        t = min(t_motion, comp.duration_s)
        while t > 0.0:
            t = max(0.0, t - 0.01)
            if float((comp.nominal_I(t) @ T_tcp_tool).translation[2]) <= progress_m:
                break
        return t

    def hold_safe(self, duration_s: float) -> None:
        """Safe stop: hold the measured pose stiffly, zero residual, no admittance."""
        s = self._read()
        T_hold = self.model.T_W_tcp
        pose_hold = (T_hold.translation.copy(), T_hold.rotation.ravel().copy())
        ctrl = self.plan.stages[0].controller
        imp = CartesianImpedance(ctrl)
        imp.set_gain_frame(np.eye(3))
        n = int(duration_s / self.dt)
        for _ in range(n):
            tau = imp.torque(
                T_hold, self.model.T_W_tcp, self.model.J_tcp, s.q, s.dq, self.model.nle
            )
            g = self.model.gravity
            self.backend.apply(
                Command(
                    self.safety(tau - g, g),
                    float(self.gripper["width_m"]),
                    float(self.gripper["force_n"]),
                    self.gripper_goal,
                    pose_hold,
                )
            )
            s = self._read()
