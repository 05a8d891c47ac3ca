"""Human-readable descriptions of plans and profiles (``costream explain`` / ``profiles``)."""

from __future__ import annotations

import math
from typing import Any

from costream_plan.model import AXES, Plan


def _pose(d: dict[str, list[float]]) -> str:
    p = d["pos"]
    from costream_plan.se3 import SE3

    T = SE3.from_dict(d)
    R = T.rotation
    # roll-pitch-yaw (fixed XYZ) in degrees for reading
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, -R[2, 0]))))
    roll = math.degrees(math.atan2(R[2, 1], R[2, 2]))
    yaw = math.degrees(math.atan2(R[1, 0], R[0, 0]))
    return (
        f"pos [{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}] m, rpy [{roll:.1f}, {pitch:.1f}, {yaw:.1f}] deg"
    )


def _axes(names: list[str]) -> str:
    return " ".join(a for a in AXES if a in names) or "none"


def _admittance_axes(s: dict[str, Any]) -> list[str]:
    """As the runtime decides: an admittance profile's compliant axes owned by the force loop."""
    c, force = s["controller"], s["composition"]["owned"]["force"]
    if c["mode"] != "admittance":
        return []
    return [a for a, on in zip(AXES, c["compliant_axes"], strict=True) if on and a in force]


def _as_dict(plan: Plan | dict[str, Any]) -> dict[str, Any]:
    return plan.model_dump(mode="json") if isinstance(plan, Plan) else plan


def stage_summaries(plan: Plan | dict[str, Any]) -> list[dict[str, Any]]:
    plan = _as_dict(plan)
    out = []
    for s in plan["stages"]:
        m = s["motion"]
        out.append(
            {
                "name": s["name"],
                "kind": s["kind"],
                "task_frame": s["task_frame"],
                "tool": s["tool"],
                "anchor": s["anchor"],
                "grounding": s["grounding"],
                "motion": {
                    k: m[k]
                    for k in (
                        "template",
                        "speed",
                        "duration_s",
                        "path_length_m",
                        "peak_linear_speed_mps",
                        "peak_angular_speed_radps",
                    )
                }
                | {"samples": len(m["t"])},
                "controller": {
                    k: s["controller"][k] for k in ("profile", "mode", "stiffness", "damping")
                }
                | {"admittance_axes": _admittance_axes(s)},
                "bounds": s["bounds"],
                "guards": s["guards"],
                "recovery": s["recovery"],
                "composition": s["composition"],
                # why no tactile residual can run on the held part ("" if it can)
                "tactile_residual_blocked": _tactile_blocked(plan, s),
                "gripper": s["gripper"],
            }
        )
    return out


def _tactile_blocked(plan: dict[str, Any], s: dict[str, Any]) -> str:
    """Why the stage's residual cannot run on its held part ("" if it can or has none)."""
    from costream_compiler.tactile_observability import untrackable_reason
    from costream_plan.se3 import SE3

    held = s.get("held_object")
    if not held or not s["composition"]["owned"]["residual"]:
        return ""
    obj = next((o for o in plan["scene"]["objects"] if o["id"] == held["id"]), None)
    if obj is None:
        return ""
    return untrackable_reason(obj["geometry"], obj.get("surface"), SE3.from_dict(held["T_obj_tcp"]))


def explain_plan(plan: Plan | dict[str, Any]) -> str:
    plan = _as_dict(plan)
    lines = [
        f"Plan for: {plan['instruction']}",
        f"platform {plan['platform']['id']} "
        f"(calibration {plan['platform']['calibration_sha256'][:12]}),"
        f" compiler {plan['compiler_version']}, schema {plan['schema_version']}, "
        f"sha256 {plan['plan_sha256'][:12]}",
        "",
    ]
    for s in plan["stages"]:
        c, b, m, g = s["controller"], s["bounds"], s["motion"], s["grounding"]
        lines.append(f"[{s['index']}] {s['name']} ({s['kind']}: {s['relation']})")
        if s.get("description"):
            lines.append(f"    {s['description']}")
        tf = s["task_frame"] or "the TCP pose at stage start"
        lines.append(f"    task frame I = {tf}; moves {s['tool']} onto it")
        how = g["method"]
        if how in ("cold", "warm"):
            terms = ", ".join(f"{t['name']}={t['value']:.2e}" for t in g.get("terms", []))
            how = (
                f"solved ({how} start, {g['iterations']} iterations, cost {g['cost']:.2e}; {terms})"
            )
        lines.append(f"    anchor T_W_I: {_pose(s['anchor'])}  [{how}; source {g['source']}]")
        lines.append(
            f"    motion: {m['template']} at {m['speed']} speed, {m['duration_s']:.2f} s, "
            f"path {m['path_length_m'] * 1000:.1f} mm, peak {m['peak_linear_speed_mps'] * 1000:.0f}"
            f" mm/s and {math.degrees(m['peak_angular_speed_radps']):.0f} deg/s, "
            f"{len(m['t'])} samples"
        )
        K = c["stiffness"]
        lines.append(
            f"    controller: {c['profile']} ({c['mode']}), stiffness "
            f"[{', '.join(f'{k:.0f}' for k in K[:3])}] N/m, "
            f"[{', '.join(f'{k:.0f}' for k in K[3:])}] Nm/rad, damping critical; "
            f"admittance on {_axes(_admittance_axes(s))}"
        )
        comp = s["composition"]
        blocked = _tactile_blocked(plan, s)
        residual = (
            f"motion on {_axes(comp['owned']['motion'])}; "
            f"residual on {_axes(comp['owned']['residual'])} within "
            f"{b['residual_translation_m'] * 1000:.1f} mm / "
            f"{math.degrees(b['residual_rotation_rad']):.1f} deg"
            if not blocked
            else f"no tactile residual can run ({blocked})"
        )
        lines.append(
            f"    composition: {comp['frame']} frame; {residual}; fallback: anchor "
            f"{comp['fallback']['anchor']}, motion {comp['fallback']['motion']}, residual "
            f"{comp['fallback']['residual']}"
        )
        succ = ", ".join(x["type"] for x in g_list(s, "success"))
        fail = ", ".join(_guard_text(x) for x in g_list(s, "failure"))
        lines.append(f"    done when: {succ}; fails on: {fail}")
        rec = (
            "; ".join(_rec_text(r) for r in s["recovery"]) or "none (stage failure stops the task)"
        )
        lines.append(f"    recovery: {rec}")
        if s["gripper"]["command"] != "keep":
            gr = s["gripper"]
            lines.append(
                f"    gripper: {gr['command']} (width {gr['width_m'] * 1000:.0f} mm, "
                f"force {gr['force_n']:.0f} N)"
            )
        lines.append("")
    return "\n".join(lines)


def g_list(s: dict[str, Any], key: str) -> list[dict[str, Any]]:
    return s["guards"][key]


def _guard_text(g: dict[str, Any]) -> str:
    t = g["type"]
    if "force_n" in g:
        return f"{t} > {g['force_n']:.0f} N"
    if t == "timeout":
        return f"timeout {g['timeout_s']:.1f} s"
    if t == "no_progress":
        return f"no progress for {g['timeout_s']} s"
    if t == "slip":
        return (
            f"slip > {g['translation_m'] * 1000:.1f} mm / {math.degrees(g['rotation_rad']):.1f} deg"
        )
    return t


def _rec_text(r: dict[str, Any]) -> str:
    s = f"on {r['on']}: {r['action']}"
    if "max_retries" in r:
        s += f" (up to {r['max_retries']}x"
        s += f", back off {r['back_off_m'] * 1000:.0f} mm)" if "back_off_m" in r else ")"
    if "search" in r:
        a, step = r["search"]["axis_I"], r["search"]["step_m"]
        s += (
            f", stepping the anchor {step * 1000:.2f} mm x (+1, -1, +2, -2, ...) along the "
            f"task frame's [{a[0]:+.2f}, {a[1]:+.2f}, {a[2]:+.2f}]"
        )
    return s


def resolved_profiles(platform: str) -> dict[str, Any]:
    from costream_compiler.controller_compiler import _stiffness, damping
    from costream_compiler.profiles import controller_profiles, guard_profiles, load_calibration

    cal = load_calibration(platform)
    ctrl = {}
    for name, p in controller_profiles().items():
        K = _stiffness(p, cal)
        ctrl[name] = {
            "description": p.description,
            "mode": p.mode,
            "compliant_axes": p.compliant_axes,
            "stiffness_levels": p.stiffness,
            "stiffness": dict(zip(AXES, K, strict=True)),
            "damping": {a: round(d, 3) for a, d in zip(AXES, damping(K, cal), strict=True)},
            "force_target_n": {a: cal.force_target_n[lvl] for a, lvl in p.force_target.items()},
        }
    guards = {}
    for name, gp in guard_profiles().items():
        guards[name] = {
            "description": gp.description,
            "force_limit_n": cal.force_limit_n[gp.force_limit],
            "torque_limit_nm": cal.torque_limit_nm[gp.torque_limit],
            "no_progress_timeout_s": cal.no_progress_timeout_s[gp.no_progress_timeout],
            "retries": cal.retries[gp.retries],
            "levels": gp.model_dump(exclude={"description"}),
        }
    return {"platform": platform, "controller_profiles": ctrl, "guard_profiles": guards}


def format_profiles(data: dict[str, Any]) -> str:
    lines = [f"Profiles resolved for platform {data['platform']}", "", "Controller profiles:"]
    for n, p in data["controller_profiles"].items():
        K = p["stiffness"]
        lines.append(f"  {n} ({p['mode']}; compliant: {' '.join(p['compliant_axes']) or 'none'})")
        lines.append(f"      {p['description']}")
        lines.append(
            "      stiffness "
            + ", ".join(
                f"{a}={K[a]:.0f}" + (" Nm/rad" if a.startswith("r") else " N/m") for a in AXES
            )
        )
        if p["force_target_n"]:
            lines.append(
                "      force target "
                + ", ".join(f"{a}={v:.0f} N" for a, v in p["force_target_n"].items())
            )
    lines += ["", "Guard profiles:"]
    for n, g in data["guard_profiles"].items():
        npt = g["no_progress_timeout_s"]
        lines.append(
            f"  {n}: force <= {g['force_limit_n']:.0f} N, torque <= "
            f"{g['torque_limit_nm']:.1f} Nm, no-progress timeout "
            f"{'disabled' if npt is None else f'{npt:.1f} s'}, retries {g['retries']}"
        )
        lines.append(f"      {g['description']}")
    return "\n".join(lines)
