"""The runtime's safety envelope: hardware limits no plan can widen.

The envelope of a platform lives in ``runtime/envelopes/<platform>.yaml``, shipped with the
runtime. :func:`check_plan` compares every number of a :class:`~costream_plan.model.Plan`
that reaches the arm — gains, force and torque thresholds, residual bounds and rates,
timeouts, gripper forces, the control rate, the nominal motion's speeds (measured from its
samples, not taken from the plan's own figures) and where it sends the TCP — with the
envelope, and checks that every stage carries the guards the runtime requires. A plan beyond
it is refused before any motion with one line per offending field. The control tick
saturates joint torques and torque rates to the envelope's hardware figures
(:meth:`Envelope.torque_limits`), whatever the plan says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from costream_plan.errors import PlanError
from costream_plan.model import AXES, Plan, Stage

ENVELOPES_DIR = Path(__file__).resolve().parent / "envelopes"
_ROT = (False, False, False, True, True, True)


@dataclass(frozen=True)
class Envelope:
    platform: str
    hardware: dict[str, Any]
    speed_margin: float
    workspace_radius_m: float
    plan_limits: dict[str, float]
    required_failure_guards: tuple[str, ...]
    required_contact_guards: tuple[str, ...]

    def torque_limits(self) -> dict[str, Any]:
        """What the tick's torque safety uses: per-joint limits (Nm) and the rate (Nm/s)."""
        return {
            "joint_torque_nm": list(self.hardware["joint_torque_nm"]),
            "joint_torque_rate_nmps": float(self.hardware["joint_torque_rate_nmps"]),
        }

    @property
    def q_min(self) -> np.ndarray:
        return np.asarray(self.hardware["joint_position_min_rad"], dtype=float)

    @property
    def q_max(self) -> np.ndarray:
        return np.asarray(self.hardware["joint_position_max_rad"], dtype=float)


def available_envelopes() -> list[str]:
    return sorted(p.stem for p in ENVELOPES_DIR.glob("*.yaml"))


@lru_cache(maxsize=8)
def load_envelope(platform: str) -> Envelope:
    """The envelope shipped for ``platform`` (PlanError when there is none)."""
    import yaml

    if platform not in available_envelopes():
        raise PlanError(
            "platform",
            f"no runtime safety envelope for platform {platform!r}; this runtime drives: "
            f"{', '.join(available_envelopes())}",
        )
    d = yaml.safe_load((ENVELOPES_DIR / f"{platform}.yaml").read_text(encoding="utf-8"))
    return Envelope(
        platform=d["platform"],
        hardware=d["hardware"],
        speed_margin=float(d["speed_margin"]),
        workspace_radius_m=float(d["workspace_radius_m"]),
        plan_limits={k: float(v) for k, v in d["plan_limits"].items()},
        required_failure_guards=tuple(d["required_failure_guards"]),
        required_contact_guards=tuple(d["required_contact_guards"]),
    )


class _Checker:
    def __init__(self, env: Envelope) -> None:
        self.env, self.lim, self.problems = env, env.plan_limits, []

    def most(self, path: str, value: float | None, limit: float, unit: str = "") -> None:
        if value is not None and not abs(value) <= limit:
            self.problems.append(
                f"{path} = {value:.6g}{unit} exceeds the envelope's {limit:g}{unit}"
            )

    def least(self, path: str, value: float, limit: float, unit: str = "") -> None:
        if not value >= limit:
            self.problems.append(
                f"{path} = {value:.6g}{unit} is below the envelope's {limit:g}{unit}"
            )

    def per_axis(self, path: str, values: Any, trans: str, rot: str, unit=("", "")) -> None:
        for i, v in enumerate(values):
            r = _ROT[i]
            self.most(f"{path}[{i}] ({AXES[i]})", v, self.lim[rot if r else trans], unit[r])

    def per_axis_min(self, path: str, values: Any, trans: str, rot: str) -> None:
        for i, v in enumerate(values):
            self.least(f"{path}[{i}] ({AXES[i]})", v, self.lim[rot if _ROT[i] else trans])


def _stage(c: _Checker, k: int, s: Stage) -> None:
    lim, p = c.lim, f"stages[{k}]"
    ct = s.controller
    c.per_axis(
        f"{p}.controller.stiffness",
        ct.stiffness,
        "stiffness_translation_npm",
        "stiffness_rotation_nmprad",
        (" N/m", " Nm/rad"),
    )
    c.per_axis(
        f"{p}.controller.damping",
        ct.damping,
        "damping_translation_nspm",
        "damping_rotation_nmsprad",
    )
    c.most(
        f"{p}.controller.nullspace_stiffness",
        ct.nullspace_stiffness,
        lim["nullspace_stiffness_nmprad"],
    )
    c.most(
        f"{p}.controller.error_clip.translation_m",
        ct.error_clip.translation_m,
        lim["error_clip_translation_m"],
        " m",
    )
    c.most(
        f"{p}.controller.error_clip.rotation_rad",
        ct.error_clip.rotation_rad,
        lim["error_clip_rotation_rad"],
        " rad",
    )
    ig = ct.integral
    c.most(f"{p}.controller.integral.rate_per_s", ig.rate_per_s, lim["integral_rate_per_s"], "/s")
    c.most(
        f"{p}.controller.integral.max_force_n", ig.max_force_n, lim["integral_max_force_n"], " N"
    )
    c.most(
        f"{p}.controller.integral.max_torque_nm",
        ig.max_torque_nm,
        lim["integral_max_torque_nm"],
        " Nm",
    )
    c.most(
        f"{p}.controller.integral.freeze_force_n",
        ig.freeze_force_n,
        lim["integral_freeze_force_n"],
        " N",
    )
    a = ct.admittance
    c.per_axis_min(
        f"{p}.controller.admittance.mass",
        a.mass,
        "admittance_mass_min_translation_kg",
        "admittance_mass_min_rotation_kgm2",
    )
    c.per_axis(
        f"{p}.controller.admittance.damping",
        a.damping,
        "admittance_damping_translation_nspm",
        "admittance_damping_rotation_nmsprad",
    )
    c.per_axis(
        f"{p}.controller.admittance.stiffness",
        a.stiffness,
        "admittance_stiffness_translation_npm",
        "admittance_stiffness_rotation_nmprad",
    )
    c.per_axis(
        f"{p}.controller.admittance.deadband",
        a.deadband,
        "admittance_deadband_force_n",
        "admittance_deadband_torque_nm",
    )
    c.per_axis(
        f"{p}.controller.admittance.max_correction",
        a.max_correction,
        "admittance_correction_translation_m",
        "admittance_correction_rotation_rad",
    )
    c.per_axis(
        f"{p}.controller.force_target",
        ct.force_target,
        "force_target_n",
        "force_target_torque_nm",
        (" N", " Nm"),
    )
    b = s.bounds
    c.most(f"{p}.bounds.force_n", b.force_n, lim["force_guard_n"], " N")
    c.most(f"{p}.bounds.torque_nm", b.torque_nm, lim["torque_guard_nm"], " Nm")
    c.most(
        f"{p}.bounds.residual_translation_m",
        b.residual_translation_m,
        lim["residual_translation_m"],
        " m",
    )
    c.most(
        f"{p}.bounds.residual_rotation_rad",
        b.residual_rotation_rad,
        lim["residual_rotation_rad"],
        " rad",
    )
    c.most(f"{p}.bounds.timeout_s", b.timeout_s, lim["stage_timeout_s"], " s")
    c.most(
        f"{p}.bounds.no_progress_timeout_s",
        b.no_progress_timeout_s,
        lim["no_progress_timeout_s"],
        " s",
    )
    cp = s.composition
    if cp.residual_rate is None:
        c.problems.append(f"{p}.composition.residual_rate: missing (a stepped residual)")
    else:
        c.most(
            f"{p}.composition.residual_rate.translation_mps",
            cp.residual_rate.translation_mps,
            lim["residual_rate_translation_mps"],
            " m/s",
        )
        c.most(
            f"{p}.composition.residual_rate.rotation_radps",
            cp.residual_rate.rotation_radps,
            lim["residual_rate_rotation_radps"],
            " rad/s",
        )
    c.most(
        f"{p}.composition.staleness_s.motion",
        cp.staleness_s.motion,
        lim["staleness_motion_s"],
        " s",
    )
    c.most(
        f"{p}.composition.staleness_s.residual",
        cp.staleness_s.residual,
        lim["staleness_residual_s"],
        " s",
    )
    for i, g in enumerate(s.guards.success):
        if g.type in ("contact_made", "force_reached"):
            c.most(f"{p}.guards.success[{i}].force_n", g.force_n, lim["force_guard_n"], " N")
    for i, g in enumerate(s.guards.failure):
        gp = f"{p}.guards.failure[{i}]"
        if g.type == "excess_force":
            c.most(f"{gp}.force_n", g.force_n, lim["force_guard_n"], " N")
        elif g.type == "excess_torque":
            c.most(f"{gp}.torque_nm", g.torque_nm, lim["torque_guard_nm"], " Nm")
        elif g.type == "timeout":
            c.most(f"{gp}.timeout_s", g.timeout_s, lim["stage_timeout_s"], " s")
        elif g.type == "no_progress":
            c.most(f"{gp}.timeout_s", g.timeout_s, lim["no_progress_timeout_s"], " s")
        elif g.type == "slip":
            c.most(f"{gp}.translation_m", g.translation_m, lim["slip_translation_m"], " m")
            c.most(f"{gp}.rotation_rad", g.rotation_rad, lim["slip_rotation_rad"], " rad")
        elif g.type == "joint_limit":
            c.least(f"{gp}.margin_rad", g.margin_rad, lim["joint_limit_margin_min_rad"], " rad")
    present = s.guards.failure_types()
    required = list(c.env.required_failure_guards)
    pushes = (
        ct.mode == "admittance" or any(ct.force_target) or bool(cp.owned.force)
    )  # the stage pushes on the world
    if pushes:
        required += list(c.env.required_contact_guards)
    for r in required:
        if r not in present:
            c.problems.append(f"{p}.guards.failure: the '{r}' guard is required and missing")
    for i, r in enumerate(s.recovery):
        if r.action != "safe_stop":
            c.most(f"{p}.recovery[{i}].back_off_m", r.back_off_m, lim["back_off_m"], " m")
            c.most(f"{p}.recovery[{i}].max_retries", r.max_retries, lim["max_retries"])
        if r.action == "search_retry":  # the farthest the search moves the anchor
            q = f"{p}.recovery[{i}].search"
            a = np.asarray(r.search.axis_I, dtype=float)
            if abs(float(np.linalg.norm(a)) - 1.0) > 1e-6 or abs(float(a[2])) > 1e-6:
                c.problems.append(f"{q}.axis_I: must be a unit vector across the task frame's z")
            reach = r.search.step_m * ((r.max_retries + 1) // 2)
            c.most(f"{q}.step_m x {(r.max_retries + 1) // 2}", reach, lim["search_offset_m"], " m")
    g = s.gripper
    hw = c.env.hardware
    c.most(f"{p}.gripper.force_n", g.force_n, hw["gripper_continuous_force_n"], " N")
    c.most(f"{p}.gripper.width_m", g.width_m, hw["gripper_max_width_m"], " m")
    _motion(c, p, s)


def _motion(c: _Checker, p: str, s: Stage) -> None:
    """Speeds measured from the samples, and where the commanded TCP goes."""
    env = c.env
    m = s.motion
    t = np.asarray(m.t)
    pos = np.asarray(m.pos)
    q = np.asarray(m.quat_wxyz)
    if not (len(t) == len(pos) == len(q)):
        c.problems.append(
            f"{p}.motion: t, pos and quat_wxyz differ in length ({len(t)}, {len(pos)}, {len(q)})"
        )
        return
    norms = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-6):
        c.problems.append(f"{p}.motion.quat_wxyz: not unit quaternions")
        return
    if len(t) > 1:
        dt = np.diff(t)
        if np.any(dt <= 0.0):
            c.problems.append(f"{p}.motion.t: sample times must increase strictly")
            return
        v = float(np.max(np.linalg.norm(np.diff(pos, axis=0), axis=1) / dt))
        dots = np.clip(np.abs(np.sum(q[:-1] * q[1:], axis=1)), 0.0, 1.0)
        w = float(np.max(2.0 * np.arccos(dots) / dt))
        vmax = env.speed_margin * float(env.hardware["cartesian_velocity_mps"])
        wmax = env.speed_margin * float(env.hardware["cartesian_angular_velocity_radps"])
        c.most(f"{p}.motion (linear speed of its samples)", v, vmax, " m/s")
        c.most(f"{p}.motion (angular speed of its samples)", w, wmax, " rad/s")
    c.most(f"{p}.motion.duration_s", m.duration_s, c.lim["stage_timeout_s"], " s")
    for what, pose in (
        ("anchor", s.anchor),
        ("start_tcp_W", s.start_tcp_W),
        ("goal_tcp_W", s.goal_tcp_W),
        ("T_tool_tcp", s.T_tool_tcp),
    ):
        n = math.sqrt(sum(x * x for x in pose.quat_wxyz))
        if abs(n - 1.0) > 1e-6:
            c.problems.append(f"{p}.{what}.quat_wxyz: not a unit quaternion (norm {n:.6g})")
            return
    # where the commanded TCP goes: the anchor applied to the motion's samples
    T_W_I = s.anchor.to_se3()
    p_W = (T_W_I.rotation @ pos.T).T + T_W_I.translation
    r = float(np.max(np.linalg.norm(p_W, axis=1)))
    c.most(
        f"{p}.motion (distance of the commanded TCP from the base)", r, env.workspace_radius_m, " m"
    )


def check_plan(plan: Plan, env: Envelope | None = None) -> list[str]:
    """Every field of ``plan`` beyond the envelope, one line each (empty: the plan is inside)."""
    env = env or load_envelope(plan.platform.id)
    c = _Checker(env)
    rate = float(env.hardware["control_rate_hz"])
    if plan.platform.control_rate_hz != rate:
        c.problems.append(
            f"platform.control_rate_hz = {plan.platform.control_rate_hz:g} Hz; the "
            f"{env.platform} runs at {rate:g} Hz"
        )
    hw = env.hardware
    g = plan.platform.gripper
    c.most(
        "platform.gripper.grasp_force_n", g.grasp_force_n, hw["gripper_continuous_force_n"], " N"
    )
    c.most(
        "platform.gripper.release_force_n",
        g.release_force_n,
        hw["gripper_continuous_force_n"],
        " N",
    )
    c.most("platform.gripper.open_width_m", g.open_width_m, hw["gripper_max_width_m"], " m")
    c.most("platform.gripper.speed_mps", g.speed_mps, hw["gripper_max_speed_mps"], " m/s")
    if g.grasp_speed_mps is not None:
        c.most(
            "platform.gripper.grasp_speed_mps",
            g.grasp_speed_mps,
            hw["gripper_max_speed_mps"],
            " m/s",
        )
    if g.preshape_clearance_m is not None:
        c.most(
            "platform.gripper.preshape_clearance_m",
            g.preshape_clearance_m,
            hw["gripper_max_width_m"],
            " m",
        )
    q0 = np.asarray(plan.scene.robot.q)
    bad = np.flatnonzero((q0 < env.q_min) | (q0 > env.q_max))
    for j in bad:
        c.problems.append(
            f"scene.robot.q[{j}] = {q0[j]:.6g} rad is outside joint {j + 1}'s range "
            f"[{env.q_min[j]:g}, {env.q_max[j]:g}]"
        )
    for k, s in enumerate(plan.stages):
        if s.index != k:
            c.problems.append(f"stages[{k}].index = {s.index}; stages are numbered in order")
        _stage(c, k, s)
    return c.problems


def enforce(plan: Plan, source: str = "plan") -> None:
    """Raise :class:`PlanError` (exit 2) listing every field beyond the envelope."""
    problems = check_plan(plan)
    if problems:
        raise PlanError(
            "envelope",
            f"{source}: refused before any motion: {len(problems)} field(s) beyond the "
            f"runtime safety envelope of '{plan.platform.id}' "
            f"(runtime/envelopes/{plan.platform.id}.yaml)",
            problems,
        )
