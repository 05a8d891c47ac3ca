"""``costream run plan.json --sim``: build the world from the plan, execute, judge, record."""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from costream_plan.model import AXES, Plan, Stage
from costream_plan.se3 import so3_log
from costream_runtime.executor import Executor, Hooks, uses_tactile
from costream_runtime.supervisor import Event

_PERTURB = re.compile(r"^rotate:(?P<deg>[0-9.]+)deg@(?P<stage>[A-Za-z_][\w\-]*)\+(?P<t>[0-9.]+)s$")


def _scene_dict(plan: Plan) -> dict[str, Any]:
    """The plan's Scene Summary as the world builder's description (a fresh copy)."""
    return plan.scene.model_dump(mode="json")


#: the in-hand turn's rate: the requested angle is reached along a ramp (10 deg in 0.5 s)
PERTURB_RATE_DEG_S = 20.0
#: the turn waits while the part touches anything but the fingers, at most this long
PERTURB_MAX_PAUSE_S = 2.0
#: a perturbation counts as reached within this of the requested in-hand angle (either way)
PERTURB_TOLERANCE_DEG = 1.0


def turnable_stages(plan: Plan) -> list[str]:
    """The stages a ``--perturb`` may name: those that hold a rigid part (a cloth has no
    rigid pose to turn in the grasp)."""
    cloths = {o.id for o in plan.scene.objects if (o.geometry or {}).get("type") == "cloth"}
    return [st.name for st in plan.stages if st.held_object and st.held_object.id not in cloths]


def check_perturbation(plan: Plan, opts: RunOptions) -> None:
    """Refuse a ``--perturb`` whose stage the plan does not have, or holds nothing in."""
    p = opts.perturbation
    if p is None:
        return
    held = {st.name: st.held_object.id for st in plan.stages if st.held_object}
    holding = turnable_stages(plan)
    if p.stage not in holding:
        if p.stage not in [st.name for st in plan.stages]:
            what = f"the plan has no stage {p.stage!r}"
        elif p.stage in held:  # a cloth has no rigid pose to turn in the grasp
            what = f"stage {p.stage!r} holds the cloth {held[p.stage]!r}, which cannot be turned"
        else:
            what = f"the plan holds nothing in stage {p.stage!r}"
        raise ValueError(
            f"--perturb: {what}; valid choices (stages that hold a rigid part): "
            f"{', '.join(holding) or 'none'}"
        )


@dataclass(frozen=True)
class Perturbation:
    """Rotate the held object in the grasp by ``angle_rad`` at ``t_s`` into ``stage``."""

    angle_rad: float
    stage: str
    t_s: float

    @classmethod
    def parse(cls, text: str) -> Perturbation:
        m = _PERTURB.match(text.strip())
        if not m:
            raise ValueError(f"bad --perturb {text!r}; expected e.g. rotate:10deg@insert+0.5s")
        return cls(math.radians(float(m["deg"])), m["stage"], float(m["t"]))


@dataclass
class RunOptions:
    seed: int = 0
    out_dir: Path | None = None
    viewer: bool = False
    perturb: str | None = None
    ablate: str | None = None
    verbose: bool = True
    torque_noise_std_Nm: float = 0.05
    displace: str | None = None  # sim what-if, e.g. "fixture:0.003,0,0" (metres, world axes)
    tick: str | None = None  # "compiled" | "python" | None (compiled when built)
    #: an evaluation trial's true world (a scene in plan form) when it differs from the plan's
    world: dict[str, Any] | None = None
    #: an evaluation trial's physics and model mismatch (evaluation.variation.draw_physics)
    variation: dict[str, Any] | None = None
    #: re-observation for the ``reground`` recovery (off: one perceived snapshot only)
    reobserve: bool = True
    #: how close to the plan the true world must be (the evaluation profile's ``judge:``
    #: block, given by the caller; None: the defaults of JudgeTolerances)
    judge: Any | None = None
    #: an MP4 of the run (``--video``; runtime/video.py), at ``video_fps`` frames per
    #: simulated second, ``video_tile`` pixels per camera
    video: Path | None = None
    video_fps: float = 25.0
    video_tile: tuple[int, int] = (640, 360)

    def __post_init__(self) -> None:
        if self.ablate not in (None, "reactive"):
            raise ValueError(f"unknown --ablate {self.ablate!r}; valid choices: reactive")
        from costream_runtime.tick import TICK_KINDS, compiled_available

        if self.tick not in (None, *TICK_KINDS):
            raise ValueError(
                f"unknown --tick {self.tick!r}; valid choices: {', '.join(TICK_KINDS)}"
            )
        if self.tick == "compiled" and not compiled_available():
            raise ValueError(
                "--tick compiled: the compiled tick is not built (reinstall with a C "
                "compiler); valid choices here: python"
            )
        self.perturbation = Perturbation.parse(self.perturb) if self.perturb else None
        self.displacement = _parse_displace(self.displace) if self.displace else None

    def video_options(self) -> Any | None:
        """The ``--video`` request as :class:`~costream_runtime.video.VideoOptions` (or None)."""
        if self.video is None:
            return None
        from costream_runtime.video import VideoOptions

        out = Path(self.out_dir) if self.out_dir is not None else None
        return VideoOptions(Path(self.video), float(self.video_fps), tile=self.video_tile,
                            run_dir=out)  # fmt: skip


def _parse_displace(text: str) -> tuple[str, list[float]]:
    obj, _, vec = text.partition(":")
    try:
        d = [float(v) for v in vec.split(",")]
    except ValueError:
        d = []
    if not obj or len(d) != 3:
        raise ValueError(f"bad --displace {text!r}; expected OBJECT:dx,dy,dz in metres")
    return obj, d


def world_scene(plan: Plan, opts: RunOptions) -> dict[str, Any]:
    """The scene the simulated world is built from: the plan's, unless ``--displace`` moves
    an object (so the world differs from what the plan believes, as after a perception
    error or a bumped fixture)."""
    if opts.world is not None:
        return opts.world
    scene = _scene_dict(plan)  # a fresh copy
    if opts.displacement is None:
        return scene
    obj_id, d = opts.displacement
    ids = [o["id"] for o in scene["objects"]]
    if obj_id not in ids:
        raise ValueError(f"--displace: no object {obj_id!r}; valid choices: {', '.join(ids)}")
    obj = scene["objects"][ids.index(obj_id)]
    obj["pose"]["pos"] = [p + dp for p, dp in zip(obj["pose"]["pos"], d, strict=True)]
    return scene


class _SimHooks(Hooks):
    """Perturbation (a torque pulse on the held object) and progress output."""

    def __init__(
        self, backend: Any, plan: Plan, opts: RunOptions, echo: Callable[[str], None]
    ) -> None:
        self.backend, self.opts, self.echo = backend, opts, echo
        self.p = opts.perturbation
        self.active = False
        self.done = False
        self.R0: np.ndarray | None = None
        self.obj: str | None = None
        self.applied_rad = 0.0  # the in-hand angle measured from the physics
        self.turned_rad = 0.0  # the turn imposed so far
        self.paused_s = 0.0  # time the turn waited while the part touched something else
        self.viewer: Any | None = None
        self._next_sync_s = 0.0
        #: the run's video (runtime/video.py): frames at its frame times only
        self.video: Any | None = None
        #: the world's ground truth the judge needs from during the run (sim only)
        self.record: Any | None = None

    def on_tick(self, stage: Stage, t_stage_s: float, now_s: float) -> None:
        if self.record:
            self.record.sample(stage.index)
        if self.viewer is not None and now_s >= self._next_sync_s:
            self._next_sync_s = now_s + 1.0 / 60.0  # refresh the viewer at 60 Hz sim time
            self.viewer.sync()
        if self.video is not None and self.video.due(now_s):
            self.video.capture(now_s)
        p = self.p
        if p is None or self.done or stage.name != p.stage:
            return
        if not self.active and t_stage_s >= p.t_s and stage.held_object:
            self.obj = stage.held_object.id
            self.R0 = self.backend.true_T_pad_object(self.obj).rotation
            self.active = True
        if self.active:
            # the in-hand rotation measured: the object's orientation relative to the pad
            T_pad_obj = self.backend.true_T_pad_object(self.obj)
            self.applied_rad = float(np.linalg.norm(so3_log(T_pad_obj.rotation @ self.R0.T)))
            if self.turned_rad >= p.angle_rad:  # measured one tick after the last turn
                self.active, self.done = False, True
                return
            # a disturbance, not a controller: the part is turned in the grasp about the pad
            # normal through the pad (the axis through both fingers) along a ramp. Its pose
            # is moved, not pushed by a torque: a torque that beats the grasp's static
            # friction turns a light part far faster than asked once it breaks away (the
            # square peg spun out of the pads at 2 rad/s within 5 ms and the integration
            # diverged), while a kinematic turn gives every part, light or heavy, the same
            # requested rotation; the grip, the contacts and the sensors react to it.
            if not self.backend.object_in_contact_with_fingers(self.obj):
                # a part not between both pads (never grasped, or already lost) is not
                # turned: about the pad's axis it would jump through the world instead
                self.active, self.done = False, True
                self._note(
                    now_s,
                    f"perturbation stopped at {self._deg()} deg: {self.obj!r} is not "
                    "between both pads",
                )
                return
            touching = self.backend.object_touches_besides_fingers(self.obj)
            if touching:
                # nor is one that touches anything else: turning it would drive it into
                # what it touches with no force limit; the ramp waits (at most 2 s)
                if not self.paused_s:
                    self._note(now_s, f"perturbation paused: {self.obj!r} touches {touching}")
                self.paused_s += self.backend.dt_s
                if self.paused_s > PERTURB_MAX_PAUSE_S:
                    self.active, self.done = False, True
                    self._note(now_s, f"perturbation stopped at {self._deg()} deg: still touching")
                return
            ramp_s = t_stage_s - p.t_s - self.paused_s
            target = min(p.angle_rad, math.radians(PERTURB_RATE_DEG_S) * ramp_s)
            step = target - self.turned_rad
            if step > 0.0:
                T_W_pad = self.backend.true_object_pose(self.obj) @ T_pad_obj.inverse()
                self.backend.turn_object_in_hand(
                    self.obj, T_W_pad.rotation[:, 2], T_W_pad.translation, step
                )
                self.turned_rad = target

    def _deg(self) -> str:
        return f"{math.degrees(self.turned_rad):.1f}"

    def _note(self, now_s: float, text: str) -> None:
        if self.opts.verbose:
            self.echo(f"  [{now_s:7.3f} s]   {text}")

    def on_event(self, event: Event) -> None:
        if self.video is not None:
            self.video.on_event(event)
        if not self.opts.verbose:
            return
        if event.kind == "stage_start":
            self.echo(f"  [{event.t_s:7.3f} s] stage {event.stage} ({event.detail})")
        elif not event.guard:  # a note (e.g. the tactile reference taken at the grasp)
            self.echo(f"  [{event.t_s:7.3f} s]   {event.kind}: {event.detail}")
        else:
            extra = f" — {event.detail}" if event.detail else ""
            self.echo(
                f"  [{event.t_s:7.3f} s]   {event.kind}: {event.guard} = {event.value:.4g}{extra}"
            )


def _perturbation_report(opts: RunOptions, hooks: _SimHooks) -> dict[str, Any]:
    """Requested vs achieved in-hand angle (a perturbation that fell short is said so)."""
    p = opts.perturbation
    if p is None:
        return {"perturbation_requested_deg": None, "perturbation_reached": None}
    want = math.degrees(p.angle_rad)
    got = math.degrees(hooks.applied_rad)
    return {
        "perturbation_requested_deg": round(want, 3),
        "perturbation_reached": bool(abs(got - want) <= PERTURB_TOLERANCE_DEG),
    }


def stage_limits(st: Stage, ablated: bool = False) -> dict[str, Any]:
    """What a stage's force is held against, for the report: its guard limits and its
    force loop's target (composition-frame axes, zero off the force loop's axes; no force
    loop when the reactive behaviour is ablated)."""
    from costream_runtime.controllers import admittance_axes

    def limit(kind: str, attr: str) -> float | None:
        g = next((g for g in st.guards.failure if g.type == kind), None)
        return None if g is None else float(getattr(g, attr))

    axes = admittance_axes(st.controller, st.composition.owned) & (not ablated)
    return {
        "kind": st.kind,
        "frame": st.composition.frame,
        "excess_force_n": limit("excess_force", "force_n"),
        "excess_torque_nm": limit("excess_torque", "torque_nm"),
        "force_axes": [a for a, on in zip(AXES, axes, strict=True) if on],
        "force_target": [
            float(f) if on else 0.0 for f, on in zip(st.controller.force_target, axes, strict=True)
        ],
    }


def in_hand_report(plan: Plan, in_hand: dict[str, Any]) -> dict[str, Any]:
    """Per part held: its in-hand pose as estimated when the grasp closed, and how far that
    is from the plan's grasp (mm, deg)."""
    out: dict[str, Any] = {}
    for oid, est in in_hand.items():
        st = next(st for st in plan.stages if st.held_object and st.held_object.id == oid)
        planned = st.held_object.T_obj_tcp.to_se3().inverse()
        d_m, d_rad = planned.distance(est)
        out[oid] = {
            "pos": [round(float(v), 6) for v in est.translation],
            "quat_wxyz": [round(float(v), 6) for v in est.quat_wxyz],
            "offset_mm": round(d_m * 1000.0, 3),
            "offset_deg": round(math.degrees(d_rad), 3),
        }
    return out


def task_focus_W(plan: Plan) -> list[float]:
    """Where the task happens, for the close-up camera: the task-frame origin of the last
    stage that acts on a target (the insertion, the press), else of the last stage."""
    stages = [st for st in plan.stages if st.target] or list(plan.stages)
    if not stages:
        return [0.5, 0.0, 0.05]
    return [float(v) for v in stages[-1].anchor.to_se3().translation]


def recoveries_of(events: list[Event]) -> list[dict[str, Any]]:
    """The recoveries a run made, in order: stage, the guard that failed, the action taken
    (``back_off_retry``, ``reground``, ``search_retry``, ...), and the simulated time."""
    return [
        {"t_s": round(e.t_s, 3), "stage": e.stage, "guard": e.guard, "action": e.detail.split()[0]}
        for e in events
        if e.kind == "recovery" and e.detail
    ]


def failure_of(result: Any, world: dict[str, Any]) -> dict[str, Any]:
    """The failing stage and why: the stage that stopped safely (and the guard event that
    stopped it), else the first world-judge reason (None, None on success)."""
    stopped = next((s for s in result.stages if s.outcome != "done"), None)
    if stopped is not None:
        ev = next(
            (
                e
                for e in reversed(result.events)
                if e.stage == stopped.name and e.kind in ("safe_stop", "failure")
            ),
            None,
        )
        why = f"{ev.kind}: {ev.guard} = {ev.value:.4g}" if ev else "safe stop"
        return {"failed_stage": stopped.name, "failure_reason": why}
    if world["reasons"]:
        return {"failed_stage": world["failed_stage"], "failure_reason": world["reasons"][0]}
    return {"failed_stage": None, "failure_reason": None}


def run_plan_sim(
    plan: Plan, opts: RunOptions, echo: Callable[[str], None] = print
) -> dict[str, Any]:
    from costream_runtime.async_estimator import AsyncTactileResidual
    from costream_runtime.reactive import SimTactileSource, TactileResidual, tactile_shape
    from costream_runtime.recorder import Recorder
    from costream_runtime.robot_model import RobotModel
    from costream_runtime.sim.mujoco_backend import MujocoBackend
    from costream_runtime.sim.perception import SimPerception
    from costream_runtime.success import JudgeTolerances, WorldRecord, judge

    check_perturbation(plan, opts)
    backend = MujocoBackend(
        world_scene(plan, opts),
        seed=opts.seed,
        torque_noise_std_Nm=opts.torque_noise_std_Nm,
        camera_focus_W=task_focus_W(plan),
    )
    model = RobotModel.load()
    if opts.variation is not None:
        from costream_runtime.sim.variation import apply_physics, mismatched_model

        apply_physics(backend, model, opts.variation)
        model = mismatched_model(opts.variation)
    belief = _scene_dict(plan)
    reactives: dict[str, Any] = {}
    held_ids = {s.held_object.id for s in plan.stages if s.held_object}
    #: parts held in a stage that composes a tactile residual or guards on slip
    tactile_ids = {s.held_object.id for s in plan.stages if s.held_object and uses_tactile(s)}
    if opts.ablate == "reactive":
        held_ids = set()  # the ablation: no tactile residual for any part
    for obj in (o for o in belief["objects"] if o["id"] in held_ids):
        try:
            shape = tactile_shape(backend, obj)
        except ValueError as e:  # a geom or relief the simulated sensor cannot draw
            if obj["id"] in tactile_ids:  # else no stage would have used it
                echo(f"warning: no tactile residual for '{obj['id']}': {e}")
            continue
        inner = TactileResidual(SimTactileSource(backend, obj["id"], shape, opts.seed))
        reactives[obj["id"]] = AsyncTactileResidual(inner)  # own process, 60 ms latency
    rec = Recorder()
    hooks = _SimHooks(backend, plan, opts, echo)
    hooks.record = WorldRecord(plan, backend, opts.judge or JudgeTolerances())
    viewer = backend.viewer() if opts.viewer else None
    if opts.viewer and viewer is None:
        echo("note: no display for the viewer; running headless")
    hooks.viewer = viewer
    vopts = opts.video_options()
    if vopts is not None:
        from costream_runtime.video import VideoRecorder

        title = f"costream plan {plan.plan_sha256[:12]} seed {opts.seed}"
        hooks.video = VideoRecorder(backend, vopts, len(plan.stages), title)
    ex = Executor(
        plan,
        backend,
        model,
        rec,
        reactives=reactives,
        ablate_reactive=opts.ablate == "reactive",
        hooks=hooks,
        perception=SimPerception(backend, belief, opts.seed) if opts.reobserve else None,
        tick=opts.tick,
    )
    if opts.verbose:
        echo(
            f"running {len(plan.stages)} stages in simulation (seed {opts.seed}"
            f"{', reactive ablated' if opts.ablate else ''}"
            f"{', perturb ' + opts.perturb if opts.perturb else ''})"
        )
    wall0 = time.perf_counter()
    try:
        result = ex.run()
    except BaseException:
        if hooks.video is not None:
            hooks.video.abort()
        raise
    finally:
        for r in reactives.values():
            r.close()
    wall = time.perf_counter() - wall0
    for oid, r in reactives.items():
        if r.unavailable:
            echo(f"note: tactile residual off for '{oid}': {r.unavailable}")
        if r.broken:  # the stages fell back to their residual fallback from then on
            echo(f"warning: tactile estimates for '{oid}' stopped mid-run: {r.broken}")
    world = judge(plan, backend, hooks.record, completed=result.completed)
    sim_s = float(backend.read().t_s)
    summary = {
        "plan_sha256": plan.plan_sha256,
        "instruction": plan.instruction,  # the report's title
        "seed": opts.seed,
        "ablate": opts.ablate,
        "perturb": opts.perturb,
        "perturbation_applied_deg": round(math.degrees(hooks.applied_rad), 3),
        **_perturbation_report(opts, hooks),
        "stages_done": sum(1 for s in result.stages if s.outcome == "done"),
        "stages_total": len(plan.stages),
        "stages": [
            s.summary() | stage_limits(plan.stages[i], ablated=opts.ablate == "reactive")
            for i, s in enumerate(result.stages)
        ],
        "in_hand": in_hand_report(plan, ex.in_hand),
        "recoveries": recoveries_of(result.events),
        "completed": result.completed,
        "world": world,
        "task_success": bool(result.completed and world["ok"]),
        "sim_unstable": backend.unstable(),
        **failure_of(result, world),
        "duration_s": round(sim_s, 4),
        "peak_force_n": round(max((s.peak_force_n for s in result.stages), default=0.0), 3),
    }
    timing = {
        "wall_s": round(wall, 3),
        "real_time_factor": round(sim_s / max(wall, 1e-9), 2),
        "control_tick": ex.tick_used,  # "compiled" (runtime/_tick.c) or "python"
    }
    if reactives:
        summary["tactile_unavailable"] = {i: r.unavailable for i, r in reactives.items()}
        summary["tactile_broken"] = {i: r.broken for i, r in reactives.items() if r.broken}
        timing["tactile_latency_s"] = next(iter(reactives.values())).latency_s
        timing["tactile_frames"] = sum(len(r.compute_s) for r in reactives.values())
        # frames the tick waited for the worker
        timing["tactile_late_frames"] = sum(r.late for r in reactives.values())
    video = None
    if hooks.video is not None:
        video = hooks.video.close(sim_s, ok=summary["task_success"])
        timing["video_frames"] = video["frames"]
        timing["video_render_s"] = video["render_wall_s"]
    if opts.out_dir is not None:
        rec.write(
            Path(opts.out_dir), [e.as_dict() for e in result.events], summary | {"timing": timing}
        )
    # the verdict is printed even with --quiet: the failure (stage and value) first, then
    # each world check item with its tolerance (runtime/outcome_text.py)
    from costream_runtime.outcome_text import outcome_lines

    rtf = f"; real-time factor {timing['real_time_factor']:.1f}x ({ex.tick_used} tick)"
    for line in outcome_lines(summary, rtf):
        echo(line)
    if summary["sim_unstable"]:
        echo("  warning: the simulation went unstable (MuJoCo reset it); this run is not evidence")
    if opts.perturbation is not None:
        reached = "reached" if summary["perturbation_reached"] else "NOT reached"
        echo(
            f"  perturbation: requested {summary['perturbation_requested_deg']:.1f} deg in hand, "
            f"achieved {summary['perturbation_applied_deg']:.1f} deg ({reached})"
        )
    if video is not None:
        echo(
            f"video: {video['path']} ({video['frames']} frames at {video['fps']:g} fps, "
            f"{', '.join(video['cameras'])}; {video['render_wall_s']:.1f} s rendering)"
        )
    if opts.out_dir is not None:
        echo(f"run folder: {opts.out_dir}")
    if viewer is not None:
        viewer.close()
    backend.close()
    return summary | {"timing": timing}
