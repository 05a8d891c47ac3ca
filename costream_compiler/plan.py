"""The compiler's side of the plan contract: write a sealed plan, verify one against the
installed calibration.

The plan itself is defined once, in :mod:`costream_plan.model`; hashing and reading are in
:mod:`costream_plan.io`; the runtime's safety envelope in ``costream_runtime.envelope``.
What only the compiler can add is the calibration: a plan must have been compiled against
the calibration installed here (its sha256), and every gain and threshold in it must be one
the calibration's levels produce — so a resealed plan that changes a stiffness from 300 to
310 N/m is refused even though 310 is well inside the envelope.
"""

from __future__ import annotations

import math
from pathlib import Path

from costream_plan.errors import PlanError
from costream_plan.io import plan_json
from costream_plan.model import AXES, Plan
from costream_plan.safe_io import write_text_atomic

_ROT = (False, False, False, True, True, True)


def write_plan(plan: Plan, path: Path) -> None:
    """Write the plan file atomically (only a regular file or a new name in an existing
    folder: :func:`costream_plan.safe_io.write_text_atomic`)."""
    write_text_atomic(path, plan_json(plan), what="plan file")


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)


def _in(v: float, levels: set[float]) -> bool:
    return any(_close(v, x) for x in levels)


def calibration_problems(plan: Plan) -> list[str]:
    """Every number of the plan that the installed calibration's levels do not produce."""
    from costream_compiler.controller_compiler import damping
    from costream_compiler.profiles import load_calibration

    cal = load_calibration(plan.platform.id)
    out: list[str] = []

    def level(path: str, v: float | None, levels: set[float], what: str) -> None:
        if v is not None and not _in(v, levels):
            shown = ", ".join(f"{x:g}" for x in sorted(levels))
            out.append(f"{path} = {v:.6g} is not a calibrated {what} (levels: {shown})")

    def equal(path: str, v: float | None, want: float | None) -> None:
        if v is None or want is None:  # an optional figure: both absent, or a mismatch
            if v is not want:
                got = "absent" if v is None else f"{v:.6g}"
                out.append(
                    f"{path} = {got}; the calibration gives "
                    f"{'none' if want is None else f'{want:.6g}'}"
                )
        elif not _close(v, want):
            out.append(f"{path} = {v:.6g}; the calibration gives {want:.6g}")

    k_t, k_r = (
        set(cal.stiffness["translation_npm"].values()),
        set(cal.stiffness["rotation_nmprad"].values()),
    )
    adm = cal.admittance
    forces = {v for v in cal.force_limit_n.values() if v is not None}
    targets = set(cal.force_target_n.values()) | {0.0}
    g = cal.gripper
    for k, s in enumerate(plan.stages):
        p = f"stages[{k}]"
        ct = s.controller
        for i, kv in enumerate(ct.stiffness):
            level(
                f"{p}.controller.stiffness[{i}] ({AXES[i]})",
                kv,
                k_r if _ROT[i] else k_t,
                "stiffness",
            )
        for i, (d, want) in enumerate(
            zip(ct.damping, damping(list(ct.stiffness), cal), strict=True)
        ):
            equal(f"{p}.controller.damping[{i}] ({AXES[i]})", d, want)
        for name, unit_t, unit_r in (
            ("mass", "translation_kg", "rotation_kgm2"),
            ("damping", "translation_nspm", "rotation_nmsprad"),
            ("stiffness", "translation_npm", "rotation_nmprad"),
            ("max_correction", "translation_m", "rotation_rad"),
            ("deadband", "force_n", "torque_nm"),
        ):
            for i, v in enumerate(getattr(ct.admittance, name)):
                equal(
                    f"{p}.controller.admittance.{name}[{i}]",
                    v,
                    adm[name][unit_r if _ROT[i] else unit_t],
                )
        for i, v in enumerate(ct.force_target):
            level(f"{p}.controller.force_target[{i}]", abs(v), targets, "force target")
        equal(
            f"{p}.controller.error_clip.translation_m",
            ct.error_clip.translation_m,
            cal.error_clip.translation_m,
        )
        equal(
            f"{p}.controller.error_clip.rotation_rad",
            ct.error_clip.rotation_rad,
            cal.error_clip.rotation_rad,
        )
        equal(
            f"{p}.controller.nullspace_stiffness",
            ct.nullspace_stiffness,
            cal.nullspace_stiffness_nmprad,
        )
        b = s.bounds
        level(f"{p}.bounds.force_n", b.force_n, forces, "force limit")
        level(
            f"{p}.bounds.torque_nm", b.torque_nm, set(cal.torque_limit_nm.values()), "torque limit"
        )
        level(
            f"{p}.bounds.residual_translation_m",
            b.residual_translation_m,
            {r.translation_m for r in cal.residual_bounds.values()},
            "residual bound",
        )
        level(
            f"{p}.bounds.residual_rotation_rad",
            b.residual_rotation_rad,
            {r.rotation_rad for r in cal.residual_bounds.values()},
            "residual bound",
        )
        st = cal.stage_timeout
        equal(
            f"{p}.bounds.timeout_s", b.timeout_s, st["factor"] * s.motion.duration_s + st["extra_s"]
        )
        cp = s.composition
        for key in ("anchor", "motion", "residual"):
            equal(
                f"{p}.composition.staleness_s.{key}",
                getattr(cp.staleness_s, key),
                cal.staleness_s[key],
            )
        for key in ("translation_mps", "rotation_radps") if cp.residual_rate else ():
            equal(
                f"{p}.composition.residual_rate.{key}",
                getattr(cp.residual_rate, key),
                cal.residual_rate[key],
            )
        for i, gd in enumerate(s.guards.failure):
            gp = f"{p}.guards.failure[{i}]"
            if gd.type == "excess_force":
                equal(f"{gp}.force_n", gd.force_n, b.force_n)
            elif gd.type == "excess_torque":
                equal(f"{gp}.torque_nm", gd.torque_nm, b.torque_nm)
            elif gd.type == "timeout":
                equal(f"{gp}.timeout_s", gd.timeout_s, b.timeout_s)
            elif gd.type == "joint_limit":
                equal(f"{gp}.margin_rad", gd.margin_rad, cal.joint_limit_margin_rad)
            elif gd.type == "slip":
                equal(f"{gp}.translation_m", gd.translation_m, cal.slip_threshold.translation_m)
                equal(f"{gp}.rotation_rad", gd.rotation_rad, cal.slip_threshold.rotation_rad)
        for i, r in enumerate(s.recovery):
            if r.action == "search_retry":
                equal(f"{p}.recovery[{i}].back_off_m", r.back_off_m, cal.back_off_m)
                equal(f"{p}.recovery[{i}].max_retries", r.max_retries, cal.search_points)
            elif r.action != "safe_stop":
                equal(f"{p}.recovery[{i}].back_off_m", r.back_off_m, cal.back_off_m)
                level(
                    f"{p}.recovery[{i}].max_retries",
                    r.max_retries,
                    set(cal.retries.values()),
                    "retry count",
                )
        gr = s.gripper
        grasp = plan.scene.grasp_of(s.target)[1] if gr.command == "close" else None
        if grasp is not None and grasp.force_n is not None:  # the scene states the grip
            if gr.force_n is None or not _close(gr.force_n, grasp.force_n):
                out.append(
                    f"{p}.gripper.force_n = {gr.force_n}; the scene grasp's stated force "
                    f"is {grasp.force_n:g} N"
                )
        else:
            level(
                f"{p}.gripper.force_n",
                gr.force_n,
                {g["grasp_force_n"], g["release_force_n"]},
                "gripper force",
            )
    pg = plan.platform.gripper
    for key in (
        "open_width_m",
        "grasp_force_n",
        "release_force_n",
        "holding_min_width_m",
        "speed_mps",
        "grasp_epsilon_m",
        "grasp_speed_mps",
        "preshape_clearance_m",
    ):
        equal(f"platform.gripper.{key}", getattr(pg, key), g.get(key))
    equal("platform.control_rate_hz", plan.platform.control_rate_hz, cal.hardware.control_rate_hz)
    return out


def verify_calibration(plan: Plan, source: str = "plan") -> None:
    """Refuse a plan for a platform without a calibration here, compiled against another
    calibration, or carrying numbers its calibration's levels do not produce."""
    from costream_compiler.profiles import available_platforms, calibration_sha256

    platform = plan.platform.id
    if platform not in available_platforms():
        raise PlanError(
            "platform",
            f"{source}: plan was compiled for platform {platform!r}, which has no "
            f"calibration here; available: {', '.join(available_platforms())}",
        )
    want = calibration_sha256(platform)
    if plan.platform.calibration_sha256 != want:
        raise PlanError(
            "calibration",
            f"{source}: plan was compiled against calibration "
            f"{plan.platform.calibration_sha256[:12]}… of '{platform}' but the installed "
            f"calibration is {want[:12]}…; recompile",
        )
    problems = calibration_problems(plan)
    if problems:
        raise PlanError(
            "calibration",
            f"{source}: {len(problems)} number(s) that the calibration of '{platform}' does "
            "not produce (the plan was edited and resealed?)",
            problems,
        )


def load_verified_plan(
    path: Path, platform: str | None = None, public_key: Path | None = None
) -> Plan:
    """What ``verify``, ``explain`` and ``run`` trust: the runtime's checks (hash, structure,
    safety envelope, optional signature) and the installed calibration's."""
    from costream_runtime.trust import load_trusted_plan

    plan = load_trusted_plan(path, platform=platform, public_key=public_key)
    verify_calibration(plan, str(path))
    return plan
