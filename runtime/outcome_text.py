"""A run's outcome as lines a person reads: the verdict with the failing stage and value
first, then each world check item with its tolerance and a ✓ or ✗::

    FAILED at retreat: contact force on panel.button 11.4 N > 10 N
      3/3 stages, 9.54 s simulated; peak force 14.4 N estimated (wrist), 22.7 N true
      press: button panel.button
        pressed 5.05 mm of 5.00 mm (needs 95 %) ✓
        released: 0.12 mm out at the end ✓
        retreat: contact force 11.4 N > 10 N ✗

Only formatting: what passed or failed is what :func:`costream_runtime.success.judge`
decided (its ``ok`` flags and ``reasons``); nothing is judged here. "Estimated" forces are
the controller's wrench estimate the guards saw; "true" ones are the simulator's contact
forces the judge uses.
"""

from __future__ import annotations

import re
from typing import Any

OK, BAD = "✓", "✗"


def _mark(ok: object) -> str:
    return OK if ok else BAD


def _mm(v: float) -> str:
    return f"{v * 1e3:.2f} mm"


def _failed_items(reasons: list[str], phase: str) -> set[str]:
    """The items (first words: ``depth``, ``lateral``, ``tilt``, ``yaw``, ``pulled``,
    ``fell``, ``the``) the judge's reasons for ``phase`` name."""
    out = set()
    for r in reasons:
        _, _, rest = r.partition(f" {phase}: ")
        if rest:
            out.add(rest.split()[0])
    return out


def _pose_items(m: dict[str, Any], tol: dict[str, Any], bad: set[str]) -> list[str]:
    lines = []
    if "lateral_m" in m:
        play = m.get("play_m")
        allow = _mm(tol["lateral_m"]) if tol.get("lateral_m") is not None else "?"
        if play:
            allow += f" + play {play[0] * 1e3:.2f}/{play[1] * 1e3:.2f}"
        lines.append(f"lateral {_mm(m['lateral_m'])} (≤ {allow}) {_mark('lateral' not in bad)}")
    if "tilt_deg" in m:
        t = tol.get("tilt_deg")
        lim = f" (≤ {t:.2f}°)" if t is not None else ""
        lines.append(f"tilt {m['tilt_deg']:.2f}°{lim} {_mark('tilt' not in bad)}")
    if "yaw_deg" in m and tol.get("yaw_deg") is not None:
        lines.append(f"yaw {m['yaw_deg']:.2f}° (≤ {tol['yaw_deg']:.2f}°) {_mark('yaw' not in bad)}")
    return lines


def _placement(c: dict[str, Any]) -> list[str]:
    tol = c.get("tolerance") or {}
    reasons = c.get("reasons") or []
    head = f"{c['stage']}: {c.get('object')} in {c.get('target')}"
    if c.get("superseded_by"):
        head += f" (not counted: {c['superseded_by']} decides)"
    out = [head]
    m, want = c.get("in_place") or {}, c.get("planned_depth_m")
    if m:
        bad = _failed_items(reasons, "in place")
        out.append("  in place, before the hand opened:")
        if want is not None and "depth_m" in m:
            t = f" (±{tol['depth_m'] * 1e3:.2f})" if tol.get("depth_m") is not None else ""
            out.append(
                f"    depth {m['depth_m'] * 1e3:.2f} mm of {want * 1e3:.2f}{t} "
                f"{_mark('depth' not in bad)}"
            )
        out += ["    " + x for x in _pose_items(m, tol, bad)]
    a = c.get("after_release")
    if a:
        bad = _failed_items(reasons, "after release")
        out.append("  after release:")
        fell = a.get("fell_m")
        seated = not ({"pulled", "fell"} & bad)
        where = f"depth {a['depth_m'] * 1e3:.2f} mm" + (
            f", {abs(fell) * 1e3:.2f} mm {'deeper' if fell >= 0 else 'out'}"
            if fell is not None
            else ""
        )
        out.append(f"    stayed seated: {where} {_mark(seated)}")
        out += ["    " + x for x in _pose_items(a, tol, bad)]
        out.append(f"    the hand let go {_mark(a.get('let_go'))}")
    elif m:
        out.append("  after release: not judged (the run ended before the hand let go)")
    return out


def _button(c: dict[str, Any]) -> list[str]:
    full, travel = c["full_travel_m"], c["travel_m"]
    out = [f"{c['stage']}: button {c['target']}"]
    if "switched" in c:
        n = c["switched"]
        out.append(
            f"  switched {n} time{'s' * (n != 1)} (needs 1), now {'on' if c.get('on') else 'off'} "
            f"{_mark(n == 1)}"
        )
    else:
        frac = c.get("travel_fraction", 0.95)
        pressed = travel >= frac * full
        out.append(f"  pressed {_mm(travel)} of {_mm(full)} (needs {frac:.0%}) {_mark(pressed)}")
    final = c.get("final_travel_m")
    if final is not None:
        rel = c.get("released_fraction", 0.1)
        out.append(
            f"  released: {_mm(final)} in at the end (≤ {_mm(rel * full)}) "
            f"{_mark(final <= rel * full)}"
        )
    by_stage = c.get("contact_force_by_stage")
    if by_stage:
        for s in by_stage:
            over = s["peak_n"] > s["limit_n"]
            op = ">" if over else "≤"
            out.append(
                f"  {s['stage']}: true contact force on the cap {s['peak_n']:.1f} N {op} "
                f"{s['limit_n']:g} N "
                f"{_mark(not over)}"
            )
    elif "peak_contact_force_n" in c:
        out.append(
            f"  true contact force {c['peak_contact_force_n']:.1f} N (its stage's limit "
            f"{c['force_limit_n']:g} N)"
        )
    return out


def _latch(c: dict[str, Any]) -> list[str]:
    tol = c.get("depth_tolerance_m")
    t = f" (±{tol * 1e3:.2f})" if tol is not None else ""
    depth_ok = tol is None or abs(c["depth_m"] - c["slot_depth_m"]) <= tol
    out = [
        f"{c['stage']}: {c.get('object')} latched in {c['target']}",
        f"  detent caught the seat {_mark(c['latched'])}",
        f"  latches shut {c['latches_shut']} of 2 {_mark(c['latches_shut'] == 2)}",
        f"  depth {c['depth_m'] * 1e3:.2f} mm of {c['slot_depth_m'] * 1e3:.2f}{t} "
        f"{_mark(depth_ok)}",
    ]
    if c.get("let_go") is not None:
        out.append(f"  the hand let go {_mark(c['let_go'])}")
    return out


def _wipe(c: dict[str, Any]) -> list[str]:
    lo, hi = c.get("force_band_n") or (None, None)
    out = [
        f"{c['stage']}: wiped {c.get('target')}",
        f"  erased {c['erased_fraction']:.0%} of the marking (needs {c['min_erased']:.0%}) "
        f"{_mark(c['erased_fraction'] >= c['min_erased'] and c.get('ok'))}",
    ]
    if lo is not None:
        out.append(
            f"  in contact: {c.get('contact_in_band_fraction', 0):.0%} of the time inside the "
            f"{lo:g}-{hi:g} N band; true peak normal force {c.get('peak_normal_force_n', 0):.1f} N"
        )
    return out


def _containment(c: dict[str, Any]) -> list[str]:
    need = c["min_inside_fraction"]
    out = [f"{c['stage']}: {c['object']} into {c['target']}"]
    before = c.get("inside_fraction_before_release")
    a = c.get("after_release")
    if a:
        out.append(
            f"  {a['inside_fraction']:.0%} of its {a['vertices']} vertices inside after release "
            f"(needs {need:.0%}) {_mark(a['inside_fraction'] >= need)}"
        )
        out.append(f"  the hand let go {_mark(a.get('let_go'))}")
    else:
        out.append(f"  after release: not judged (the run ended before the hand let go) {BAD}")
    if before is not None:
        out.append(f"  before release: {before:.0%} inside")
    return out


def check_lines(c: dict[str, Any]) -> list[str]:
    """One world check (an entry of ``judge(...)["checks"]``) as lines."""
    if "in_place" in c or ("after_release" in c and "planned_depth_m" in c):
        return _placement(c)
    if "full_travel_m" in c:
        return _button(c)
    if "latches_shut" in c:
        return _latch(c)
    if "erased_fraction" in c:
        return _wipe(c)
    if "min_inside_fraction" in c:
        return _containment(c)
    items = ", ".join(f"{k} {v}" for k, v in c.items() if k not in ("reasons", "ok", "stage"))
    return [f"{c.get('stage')}: {items} {_mark(c.get('ok'))}"]


def force_lines(world: dict[str, Any]) -> list[str]:
    """The true contact forces per stage: the stages over their guard limit, else one line
    with the peak."""
    forces = world.get("stage_forces") or []
    over = [f for f in forces if not f.get("ok", True)]
    lines = [
        f"{f['stage']}: true contact force (windowed) {f['true_peak_force_n']:.1f} N > "
        f"{f['guard_limit_n']:g} N (its guard limit) {BAD}"
        for f in over
    ]
    if forces and not over:
        peak = max(forces, key=lambda f: f["true_peak_force_n"])
        lines.append(
            f"true contact force (windowed) within every stage's guard limit: peak "
            f"{peak['true_peak_force_n']:.1f} N in {peak['stage']} (limit "
            f"{peak['guard_limit_n']:g} N) {OK}"
        )
    return lines


def world_lines(world: dict[str, Any]) -> list[str]:
    """The world judge's verdict (``judge(...)``) as indented lines, checks then forces."""
    out: list[str] = []
    for c in world.get("checks") or []:
        out += check_lines(c)
    out += force_lines(world)
    if not world.get("checks") and world.get("reasons"):
        out += [f"{r} {BAD}" for r in world["reasons"]]
    return out


#: units of the guard values a stopped stage reports (``safe_stop: GUARD = VALUE``)
GUARD_UNITS = {"excess_force": "N", "excess_torque": "Nm", "no_progress": "s", "timeout": "s"}
_LIMIT_KEYS = {"excess_force": "excess_force_n", "excess_torque": "excess_torque_nm"}
_GUARD_EVENT = re.compile(r"^(safe_stop|failure): (\w+) = (\S+)$")


def _guard_reason(summary: dict[str, Any], stage: str, why: str) -> str:
    """``safe_stop: excess_force = 10.03`` -> ``excess_force guard: 10.03 N estimated >
    10 N limit (safe stop)``, with the stage's limit from the summary."""
    m = _GUARD_EVENT.match(why)
    if m is None:
        return why
    kind, guard, value = m.groups()
    unit = GUARD_UNITS.get(guard, "")
    st = next((x for x in summary.get("stages") or [] if x.get("name") == stage), {})
    limit = st.get(_LIMIT_KEYS.get(guard, ""))
    est = " estimated" if guard in _LIMIT_KEYS else ""
    text = f"{guard} guard: {value} {unit}{est}".rstrip()
    if limit is not None:
        text += f" > {limit:g} {unit} limit"
    return text + (" (safe stop)" if kind == "safe_stop" else "")


def failure_line(summary: dict[str, Any]) -> str | None:
    """``failed at STAGE: REASON`` of a run summary, or None when it succeeded."""
    if summary.get("task_success"):
        return None
    stage, why = summary.get("failed_stage"), summary.get("failure_reason")
    if why and stage and str(why).startswith(f"{stage}: "):
        why = str(why)[len(stage) + 2 :]
    if why and stage:
        why = _guard_reason(summary, stage, str(why))
    if stage is None and why is None:
        return "failed"
    return f"failed at {stage}: {why}" if stage else f"failed: {why}"


def forces_text(summary: dict[str, Any]) -> str:
    """``peak force 14.4 N estimated (wrist), 22.7 N true`` from a run summary."""
    est = summary.get("peak_force_n")
    true = (summary.get("world") or {}).get("true_peak_force_n")
    s = f"peak force {est:.1f} N estimated (wrench estimate)" if est is not None else ""
    if true is not None:
        s += f", {true:.1f} N true (simulator)"
    return s


def outcome_lines(summary: dict[str, Any], detail: str = "") -> list[str]:
    """The verdict lines of a run: the failure (stage and value) first, the run's counts,
    then the world checks. ``detail`` is appended to the counts line (timing)."""
    counts = (
        f"{summary.get('stages_done', '?')}/{summary.get('stages_total', '?')} stages, "
        f"{summary.get('duration_s', 0.0):.2f} s simulated, {forces_text(summary)}{detail}"
    )
    if summary.get("task_success"):
        head = [f"SUCCESS: {counts}"]
    else:
        fail = failure_line(summary) or "failed"
        head = [f"FAILED {fail.removeprefix('failed').lstrip()}".rstrip(), f"  {counts}"]
    world = summary.get("world") or {}
    return head + ["  " + ln for ln in world_lines(world)]
