"""``costream run plan.json --robot HOST``: the plan's stages on a Franka arm (pylibfranka).

The same :class:`~costream_runtime.executor.Executor` as ``--sim`` — stages, guards,
recovery, events, the recorder's log — on :class:`~costream_runtime.franka.backend.
FrankaBackend`. What differs from simulation: there is no world to judge (success is the
stages' own guards), the plan's start configuration is reached first by a slow joint
motion, the robot's errors become supervisor events, and the measured loop period and the
robot's command success rate are logged in the summary's ``timing``.

On hardware without a perception source, the ``reground`` recovery degrades to
back-off-retry on the current anchor (the executor's behaviour when re-observation returns
nothing), with a warning.

With ``--tactile SOURCE --tactile-calibration FILE`` a GelSight Mini (or a recording of one)
is tracked in its own process (:mod:`costream_runtime.franka.tactile`), started before the
robot is connected; the stages that hold a part and ask for a tactile residual (or watch
slip / lost track) get it, with the reference taken when the grasp closes. Without it those
stages run without a residual and a warning says so.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from costream_plan.model import Plan
from costream_plan.se3 import SE3
from costream_runtime.franka.backend import INNER_LOOPS

REALTIME = ("enforce", "ignore")


class RobotRunError(ValueError):
    """Bad input for a robot run (exit code 2), said before the robot is touched."""


@dataclass
class RobotOptions:
    host: str
    inner_loop: str | None = None  # None: the envelope's franka.inner_loop
    realtime: str = "enforce"
    out_dir: Path | None = None
    verbose: bool = True
    gripper: bool = True
    tick: str | None = None
    #: a GelSight source (device index, /dev/videoN or a video file) and its calibration
    tactile: str | None = None
    tactile_calibration: Path | None = None
    #: entries that replace the envelope's ``franka:`` block's (tests, the benchmark)
    settings_override: dict[str, Any] | None = None


def robot_settings(plan: Plan) -> dict[str, Any]:
    """The envelope's ``franka:`` block for the plan's platform; refuses a platform this
    backend cannot drive (RobotRunError)."""
    from costream_runtime.envelope import available_envelopes, load_envelope

    drivable = [p for p in available_envelopes() if "franka" in _raw_envelope(p)]
    if plan.platform.id not in drivable:
        raise RobotRunError(
            f"--robot: the plan is for platform {plan.platform.id!r}, which this backend does "
            f"not drive (pylibfranka {_pylibfranka_version()} speaks the FR3's FCI protocol); "
            f"recompile the task for one of: {', '.join(drivable)}"
        )
    env = load_envelope(plan.platform.id)
    settings = dict(_raw_envelope(plan.platform.id)["franka"])
    settings["joint_torque_nm"] = list(env.hardware["joint_torque_nm"])
    return settings


def _raw_envelope(platform: str) -> dict[str, Any]:
    import yaml

    from costream_runtime.envelope import ENVELOPES_DIR

    return yaml.safe_load((ENVELOPES_DIR / f"{platform}.yaml").read_text(encoding="utf-8"))


def _pylibfranka_version() -> str:
    try:
        from importlib.metadata import version

        return version("pylibfranka")
    except Exception:
        return "(not installed)"


def check_robot_options(plan: Plan, opts: RobotOptions) -> dict[str, Any]:
    """Everything decidable before connecting: the platform, the inner loop, the options."""
    settings = robot_settings(plan)
    loop = opts.inner_loop or settings.get("inner_loop", "position")
    if loop not in INNER_LOOPS:
        raise RobotRunError(
            f"--inner-loop: unknown {loop!r}; valid choices: {', '.join(INNER_LOOPS)}"
        )
    if opts.realtime not in REALTIME:
        raise RobotRunError(
            f"--realtime: unknown {opts.realtime!r}; valid choices: {', '.join(REALTIME)}"
        )
    if not opts.host.strip():
        raise RobotRunError("--robot: empty host; give the robot's address, e.g. 172.16.0.2")
    try:
        import pylibfranka  # noqa: F401
    except ImportError:
        raise RobotRunError("--robot needs pylibfranka: pip install 'costream[franka]'") from None
    check_tactile_options(opts)
    opts.inner_loop = loop
    if opts.settings_override:
        settings |= opts.settings_override
    return settings


def check_tactile_options(opts: RobotOptions) -> None:
    """``--tactile`` / ``--tactile-calibration``: both or neither, an existing source, a
    calibration that loads, OpenCV installed (RobotRunError naming the option)."""
    if opts.tactile is None:
        if opts.tactile_calibration is not None:
            raise RobotRunError(
                "--tactile-calibration is given without --tactile SOURCE (a GelSight device "
                "index, /dev/videoN or a video file)"
            )
        return
    from costream_runtime.franka.tactile import check_tactile_source

    try:
        check_tactile_source(opts.tactile, opts.tactile_calibration)
    except ValueError as e:
        raise RobotRunError(str(e)) from None
    try:
        import cv2  # noqa: F401
    except ImportError:
        raise RobotRunError("--tactile needs OpenCV: pip install 'costream[gelsight]'") from None


def tactile_stages(plan: Plan) -> list[str]:
    """The stages that would use a tactile residual (the executor's rule: they hold a
    part and own residual axes or watch slip / lost track)."""
    return [
        st.name
        for st in plan.stages
        if st.held_object is not None
        and st.gripper.command != "close"
        and (
            bool(st.composition.owned.residual)
            or bool(st.guards.failure_types() & {"slip", "lost_track"})
        )
    ]


class _RobotHooks:
    """Progress output (the same lines as in simulation), the loop's on-tick counter, and
    each stage's Cartesian impedance given to the robot as the stage starts."""

    def __init__(self, echo: Callable[[str], None], verbose: bool, plan: Plan, backend: Any):
        self.echo, self.verbose = echo, verbose
        self.backend = backend
        self.stages = {st.name: st for st in plan.stages}

    def on_tick(self, stage: Any, t_stage_s: float, now_s: float) -> None:
        return None

    def on_event(self, event: Any) -> None:
        if event.kind == "stage_start":
            self._impedance(self.stages[event.stage])
        if not self.verbose:
            return
        if event.kind == "stage_start":
            self.echo(f"  [{event.t_s:7.3f} s] stage {event.stage} ({event.detail})")
        elif not event.guard:
            self.echo(f"  [{event.t_s:7.3f} s]   {event.kind}: {event.detail}")
        else:
            extra = f" — {event.detail}" if event.detail else ""
            self.echo(
                f"  [{event.t_s:7.3f} s]   {event.kind}: {event.guard} = {event.value:.4g}{extra}"
            )

    def _impedance(self, stage: Any) -> None:
        b = self.backend
        frame = stage.composition.frame
        if frame == "task":
            R_W_F = stage.anchor.to_se3().rotation
        elif frame == "tool":  # the TCP's axes now
            R_W_F = b.R_W_EE @ b.R_tcp_EE.T
        else:
            R_W_F = np.eye(3)
        b.stage_started(stage.name, stage.controller.stiffness, R_W_F)
        sw = b.stage_impedance[-1]
        if self.verbose and sw.get("switched"):
            K = sw["cartesian_impedance"]
            self.echo(
                f"  impedance for {stage.name}: {K[0]:g}/{K[1]:g}/{K[2]:g} N/m, "
                f"{K[3]:g}/{K[4]:g}/{K[5]:g} N m/rad (motion restarted: brake "
                f"{sw['brake_ms']:.0f} ms, set {sw['set_impedance_ms']:.0f} ms, restart "
                f"{sw['restart_ms']:.0f} ms)"
            )


class Perception(Protocol):
    """A source of fresh object poses for the ``reground`` recovery (a camera pipeline):
    the pose of object ``obj_id`` in the robot base frame, observed now."""

    def observe(self, obj_id: str) -> SE3: ...


def run_plan_robot(
    plan: Plan,
    opts: RobotOptions,
    echo: Callable[[str], None] = print,
    backend_hook: Callable[[Any], None] | None = None,
    perception: Perception | None = None,
) -> dict[str, Any]:
    """Run ``plan`` on the arm at ``opts.host``. ``backend_hook(backend)`` is called once the
    backend is connected (tests and the benchmark use it to reach the backend);
    ``perception`` serves ``reground`` (without one it backs off and retries in place)."""
    from costream_runtime.executor import Executor
    from costream_runtime.franka.backend import FrankaBackend, FrankaModel
    from costream_runtime.franka.stopping import interrupted_stage, safe_echo, stop_on_signals

    echo = safe_echo(echo)  # a hung-up terminal (SIGHUP) must not cut the stop short
    from costream_runtime.recorder import Recorder
    from costream_runtime.robot_model import RobotModel

    settings = check_robot_options(plan, opts)
    if perception is None and any(
        r.action == "reground" for st in plan.stages for r in st.recovery
    ):
        echo(
            "warning: no perception source on the robot: `reground` recoveries back off and "
            "retry on the current anchor"
        )
    wanting = tactile_stages(plan)
    tactile = None
    if opts.tactile is None and wanting:
        echo(
            f"warning: no --tactile source: {len(wanting)} stage(s) ask for a tactile "
            f"residual or slip / lost-track guards ({', '.join(wanting)}); they run without "
            "a residual, and those guards cannot fire"
        )
    hold: dict[str, Any] = {}
    if opts.tactile is not None:  # started before the robot is touched: a bad source exits 2
        from costream_runtime.franka.tactile import HardwareTactileResidual, TactileProcessError

        def width_now() -> float:  # the hand's measured opening (the command without one)
            b, e = hold.get("backend"), hold.get("executor")
            if b is not None and b.hand is not None:
                return float(b.hand.width_m)
            return float(e.gripper["width_m"]) if e is not None else 0.0

        try:
            assert opts.tactile_calibration is not None
            tactile = HardwareTactileResidual(opts.tactile, opts.tactile_calibration, width_now)
        except TactileProcessError as e:
            raise RobotRunError(str(e)) from None
        if opts.verbose:
            echo(
                f"tactile: {opts.tactile} at {tactile.fps:g} fps, tracked in process "
                f"{tactile.pid} (background learned)"
            )
    with stop_on_signals() as signals:
        try:
            backend = FrankaBackend(
                opts.host, opts.inner_loop, settings, realtime=opts.realtime, gripper=opts.gripper
            )
        except BaseException:
            if tactile is not None:
                tactile.close()
            raise
        hold["backend"] = backend
        result = None
        ex = None
        wall = 0.0
        homed = None
        try:
            if backend_hook is not None:
                backend_hook(backend)
            base = RobotModel.load()
            model = FrankaModel(base, backend)
            base.update(np.asarray(plan.scene.robot.q, dtype=float), np.zeros(7))
            T_flange_tcp = (base.T_W_flange().inverse() @ base.T_W_tcp).matrix()
            backend.set_tcp(T_flange_tcp)
            backend.configure(plan.stages[0].controller.stiffness)
            if backend.hand is not None and _wants_homing(plan, settings):
                homed = backend.hand.home()
                echo(f"gripper homing: {'done' if homed else 'FAILED'}")
            backend.move_to(np.asarray(plan.scene.robot.q, dtype=float), echo=echo)
            dq = float(np.abs(backend.q_now() - np.asarray(plan.scene.robot.q)).max())
            if dq > float(settings.get("start_tolerance_rad", 2e-3)):
                raise RuntimeError(f"the arm did not reach the plan's start ({dq:.4f} rad away)")
            rec = Recorder()
            hooks = _RobotHooks(echo, opts.verbose, plan, backend)
            ex = Executor(
                plan,
                backend,
                model,
                rec,
                reactive=tactile,
                hooks=hooks,
                perception=perception,
                tick=opts.tick,
            )
            hold["executor"] = ex
            if opts.verbose:
                echo(
                    f"running {len(plan.stages)} stages on the robot at {opts.host} "
                    f"({opts.inner_loop} inner loop)"
                )
            wall0 = time.perf_counter()
            # the executor freezes what exists; on the robot no collection may run in the
            # loop at all (a late answer is a lost cycle): the run's garbage waits until
            # it ends
            gc.disable()
            try:
                result = ex.run()
            finally:
                wall = time.perf_counter() - wall0
        except KeyboardInterrupt as e:  # Ctrl-C, SIGTERM, SIGHUP (stopping.py)
            cause = signals.cause or getattr(e, "cause", None) or "SIGINT"
            signals.cause = cause
            echo(f"interrupted ({cause}): stopping the motion")
        finally:
            signals.stopping = True  # a signal from here on is noted, never raised
            gc.enable()
            gc.unfreeze()
            backend.close()  # brakes the motion to rest, ends the hand's process
            if tactile is not None:
                tactile.close()
    interrupted = signals.cause is not None
    stats = backend.loop_stats()
    if ex is not None and result is None and interrupted:
        result = ex.result
        cut = interrupted_stage(ex, backend._t, signals.cause)
        if cut is not None:
            result.stages.append(cut)
    stages = [] if result is None else result.stages
    completed = bool(result and result.completed)
    summary: dict[str, Any] = {
        "plan_sha256": plan.plan_sha256,
        "robot": opts.host,
        "inner_loop": opts.inner_loop,
        "interrupted": interrupted,
        "stop_cause": signals.cause,
        "stages_done": sum(1 for s in stages if s.outcome == "done"),
        "stages_total": len(plan.stages),
        "stages": [s.summary() for s in stages],
        "completed": completed,
        "task_success": completed and not interrupted,
        "robot_errors": list(backend.faults),
        "error_recoveries": backend.recoveries,
        "gripper_homing": homed,
        "gripper_calls": [
            {"action": g.action, "width_m": round(g.width_m, 4), "ok": ok, "s": round(t, 3)}
            for g, ok, t in (backend.hand.calls if backend.hand else [])
        ],
        "cartesian_impedance": backend.cartesian_impedance,
        "stage_impedance": backend.stage_impedance,
        "cutoff_frequency_hz": backend.cutoff_frequency,
        "tactile": None
        if tactile is None
        else {"source": opts.tactile, "unavailable": tactile.unavailable or None},
    }
    timing = {"wall_s": round(wall, 3), "control_tick": ex.tick_used if ex else None, **stats}
    if tactile is not None:
        timing |= tactile.stats()
    if opts.out_dir is not None:  # whatever ran, also after an interrupt
        events = [e.as_dict() for e in result.events] if result is not None else []
        (ex.rec if ex is not None else Recorder()).write(
            Path(opts.out_dir), events, summary | {"timing": timing}
        )
    ok = "SUCCESS" if summary["task_success"] else ("INTERRUPTED" if interrupted else "FAILED")
    echo(
        f"{ok}: {summary['stages_done']}/{summary['stages_total']} stages on the robot "
        f"({opts.inner_loop} loop, {ex.tick_used if ex else '-'} tick)"
    )
    if "period_median_ms" in stats:
        echo(
            f"  loop period: median {stats['period_median_ms']:.3f} ms, p99 "
            f"{stats['period_p99_ms']:.3f} ms, p99.9 {stats['period_p999_ms']:.3f} ms, "
            f"max {stats['period_max_ms']:.3f} ms over {stats['ticks']} ticks; command "
            f"success rate >= {stats.get('command_success_rate_min', float('nan')):.3f}; "
            f"{stats['overruns']} overruns (longest {stats['missed_cycles_max_run']} "
            "missed cycles)"
        )
    warn = backend.timer.warning()
    if warn:
        echo(warn)
    if tactile is not None:
        t = tactile.stats()
        age = (
            f", age when read median {t['tactile_age_median_ms']:.1f} ms, max "
            f"{t['tactile_age_max_ms']:.1f} ms"
            if "tactile_age_median_ms" in t
            else ""
        )
        echo(
            f"  tactile: {t['tactile_frames']} frames tracked, {t['tactile_estimates']} "
            f"estimates read by the loop{age}"
        )
        if tactile.unavailable:
            echo(f"  note: tactile residual off: {tactile.unavailable}")
    for f in backend.faults:
        echo(f"  robot error: {f}")
    if opts.out_dir is not None:
        echo(f"run folder: {opts.out_dir}")
    return summary | {"timing": timing}


def _wants_homing(plan: Plan, settings: dict[str, Any]) -> bool:
    """``franka.gripper_homing: true`` homes the hand once before the first stage, unless
    the plan starts with a part in it (homing closes and opens the fingers fully)."""
    return bool(settings.get("gripper_homing", False)) and plan.scene.robot.held_object is None
