"""Guards (each fires when it should and only then) and the supervisor's decisions."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from costream_runtime import guards
from costream_runtime.guards import FAILURE, SUCCESS, GuardState, Observation
from costream_runtime.supervisor import Decision, Event, Supervisor
from tests.plan_builders import failure_guard, stage_dict, success_guard, to_stage

Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])


def obs(**over: Any) -> Observation:
    """A quiet observation mid-stage: nothing should fire on it."""
    base: dict[str, Any] = {
        "t_stage_s": 1.0,
        "t_motion_s": 1.0,
        "motion_duration_s": 2.0,
        "F_ext_F": np.zeros(6),
        "progress_m": 0.0,
        "pose_error_m": 0.0,
        "q": Q_HOME.copy(),
        "q_min": Q_MIN,
        "q_max": Q_MAX,
        "gripper_width_m": 0.08,
        "gripper_commanded": "keep",
        "gripper_settled": True,
        "holding": False,
    }
    return Observation(**(base | over))


def _F(
    fx: float = 0.0,
    fy: float = 0.0,
    fz: float = 0.0,
    mx: float = 0.0,
    my: float = 0.0,
    mz: float = 0.0,
) -> np.ndarray:
    return np.array([fx, fy, fz, mx, my, mz])


def _q_near_limit(joint: int, margin_rad: float, upper: bool = True) -> np.ndarray:
    q = Q_HOME.copy()
    q[joint] = Q_MAX[joint] - margin_rad if upper else Q_MIN[joint] + margin_rad
    return q


# (params, an observation that fires, observations that do not) for every guard
SUCCESS_CASES: dict[str, tuple[dict[str, Any], Observation, list[Observation]]] = {
    "motion_done": (
        {"pose_error_m": 0.004, "settle_s": 0.5},
        obs(t_motion_s=2.0, pose_error_m=0.001),
        [
            obs(t_motion_s=1.99, pose_error_m=0.0),
            obs(t_motion_s=2.2, pose_error_m=0.01),
            obs(t_motion_s=9.0, pose_error_m=0.01),  # long past the end, still off target
            obs(t_motion_s=2.2, pose_error_m=0.001, force_owned=True),  # force still settling
        ],
    ),
    "contact_made": (
        {"force_n": 3.0},
        obs(F_ext_F=_F(fz=-3.5)),
        [obs(F_ext_F=_F(fz=-2.9)), obs(F_ext_F=_F(fx=10.0, fz=1.0))],
    ),
    "depth_reached": (
        {"depth_m": 0.02, "tolerance_m": 0.002},
        obs(progress_m=0.0185),
        [
            obs(progress_m=0.0175),
            obs(progress_m=-0.03),
            obs(progress_m=0.02, holding=True, part_in_hand=False),  # the part left the hand
        ],
    ),
    "object_in_gripper": (
        {"min_width_m": 0.001},
        obs(gripper_commanded="close", gripper_width_m=0.0079),
        [
            obs(gripper_commanded="close", gripper_width_m=0.0002),  # closed on nothing
            obs(gripper_commanded="close", gripper_width_m=0.0079, gripper_settled=False),
            obs(gripper_commanded="open", gripper_width_m=0.0079),
        ],
    ),
    "released": (
        {"min_width_m": 0.07},
        obs(gripper_commanded="open", gripper_width_m=0.0795),
        [
            obs(gripper_commanded="open", gripper_width_m=0.0079),
            obs(gripper_commanded="open", gripper_width_m=0.08, gripper_settled=False),
        ],
    ),
    "force_reached": (
        {"force_n": 10.0, "fraction": 0.8},
        obs(F_ext_F=_F(fz=-8.5)),
        [obs(F_ext_F=_F(fz=-7.5)), obs(F_ext_F=_F(fx=20.0))],
    ),
}

FAILURE_CASES: dict[str, tuple[dict[str, Any], Observation, list[Observation]]] = {
    "excess_force": (
        {"force_n": 25.0},
        obs(F_ext_F=_F(fx=15.0, fy=15.0, fz=-15.0)),
        [obs(F_ext_F=_F(fx=10.0, fy=10.0, fz=-15.0, mx=50.0)), obs()],
    ),
    "excess_torque": (
        {"torque_nm": 2.0},
        obs(F_ext_F=_F(mx=1.5, my=1.5)),
        [obs(F_ext_F=_F(fz=100.0, mx=1.0, my=1.0)), obs()],
    ),
    "slip": (
        {"translation_m": 0.003, "rotation_rad": 0.09},
        obs(slip_m=0.0031),
        [obs(slip_m=0.0029, slip_rad=0.089), obs()],
    ),
    "joint_limit": (
        {"margin_rad": 0.05},
        obs(q=_q_near_limit(3, 0.04)),
        [obs(q=_q_near_limit(3, 0.06)), obs(q=_q_near_limit(5, 0.06, upper=False))],
    ),
    "timeout": (
        {"timeout_s": 9.625},
        obs(t_stage_s=9.7),
        [obs(t_stage_s=9.6)],
    ),
    "lost_track": ({}, obs(tactile_lost=True), [obs(tactile_lost=False)]),
    "grasp_lost": (
        {"min_width_m": 0.001},
        obs(holding=True, gripper_width_m=0.0004),
        [obs(holding=True, gripper_width_m=0.0079), obs(holding=False, gripper_width_m=0.0)],
    ),
    # no_progress needs a history: see test_no_progress_*
}


def test_every_guard_has_a_case() -> None:
    assert set(SUCCESS_CASES) == set(SUCCESS)
    assert set(FAILURE_CASES) | {"no_progress"} == set(FAILURE)


@pytest.mark.parametrize("name", sorted(SUCCESS_CASES))
def test_success_predicate_fires_only_when_it_holds(name: str) -> None:
    params, fire, quiet = SUCCESS_CASES[name]
    params = success_guard({"type": name, **params})
    fired, _ = SUCCESS[name](fire, params, GuardState())
    assert fired
    for o in quiet:
        assert not SUCCESS[name](o, params, GuardState())[0], o


@pytest.mark.parametrize("name", sorted(FAILURE_CASES))
def test_failure_guard_fires_only_when_it_should(name: str) -> None:
    params, fire, quiet = FAILURE_CASES[name]
    params = failure_guard({"type": name, **params})
    fired, _ = FAILURE[name](fire, params, GuardState())
    assert fired
    for o in quiet:
        assert not FAILURE[name](o, params, GuardState())[0], o


def _fg(kind: str, **params: Any) -> Any:
    return failure_guard({"type": kind, **params})


def test_guard_values_say_what_fired() -> None:
    assert guards.excess_force(
        obs(F_ext_F=_F(3.0, 4.0, 12.0)), _fg("excess_force", force_n=1.0), GuardState()
    ) == (
        True,
        pytest.approx(13.0),
    )
    assert guards.joint_limit(
        obs(q=_q_near_limit(1, 0.02)), _fg("joint_limit", margin_rad=0.05), GuardState()
    )[1] == pytest.approx(0.02)
    assert guards.timeout(obs(t_stage_s=3.5), _fg("timeout", timeout_s=3.0), GuardState())[1] == 3.5
    assert (
        guards.depth_reached(
            obs(progress_m=0.019),
            success_guard({"type": "depth_reached", "depth_m": 0.02, "tolerance_m": 0.002}),
            GuardState(),
        )[1]
        == 0.019
    )
    assert guards.slip(
        obs(slip_rad=0.18), _fg("slip", translation_m=0.003, rotation_rad=0.09), GuardState()
    )[1] == pytest.approx(2.0)


def _progress_run(
    g: dict[str, Any], profile: list[tuple[float, float]], state: GuardState | None = None
) -> list[tuple[float, bool, float]]:
    """Feed (t_stage_s, progress_m) samples at 1 kHz; return (t, fired, value) per sample."""
    state = state or GuardState()
    out = []
    for t, p in profile:
        packet = _fg("no_progress", **g)
        fired, v = guards.no_progress(obs(t_stage_s=t, progress_m=p), packet, state)
        out.append((t, fired, v))
    return out


NO_PROGRESS = {"timeout_s": 1.0, "min_advance_m": 0.0005}


def test_no_progress_fires_after_the_timeout_when_stalled() -> None:
    ts = np.arange(0.0, 3.0, 0.001)
    # advances 10 mm/s for 1 s, then stalls at 10 mm
    prof = [(t, 0.01 * min(t, 1.0)) for t in ts]
    res = _progress_run(NO_PROGRESS, prof)
    first = next(t for t, fired, _ in res if fired)
    # the last counted advance (>= 0.5 mm beyond the best) was at t <= 1 s
    assert 1.9 < first < 2.01
    assert not any(fired for t, fired, _ in res if t < 1.9)


def test_no_progress_is_quiet_while_advancing_or_disabled() -> None:
    ts = np.arange(0.0, 5.0, 0.001)
    prof = [(t, 0.001 * t) for t in ts]  # 1 mm/s: an advance of 0.5 mm every 0.5 s
    assert not any(fired for _, fired, _ in _progress_run(NO_PROGRESS, prof))
    # moving back and forth without net progress is not progress
    wobble = [(t, 0.0004 * np.sin(10 * t)) for t in ts]
    assert any(fired for _, fired, _ in _progress_run(NO_PROGRESS, wobble))
    disabled = {"timeout_s": None, "min_advance_m": 0.0005}
    assert not any(fired for _, fired, _ in _progress_run(disabled, wobble))


# ---- the supervisor ------------------------------------------------------------------------
def make_stage(
    success: list[dict[str, Any]], failure: list[dict[str, Any]], recovery: list[dict[str, Any]]
) -> Any:
    """The compiled insert stage with these guards and recovery rules."""
    d = stage_dict("insert")
    d["guards"] = {"success": success, "failure": failure}
    d["recovery"] = recovery
    return to_stage(d)


INSERT = make_stage(
    success=[
        {"type": "depth_reached", "depth_m": 0.02, "tolerance_m": 0.002},
        {"type": "contact_made", "force_n": 3.0},
    ],
    failure=[
        {"type": "excess_force", "force_n": 25.0},
        {"type": "slip", "translation_m": 0.003, "rotation_rad": 0.09},
        {"type": "timeout", "timeout_s": 9.0},
        {"type": "joint_limit", "margin_rad": 0.05},
    ],
    recovery=[
        {"on": "excess_force", "action": "back_off_retry", "max_retries": 2, "back_off_m": 0.01},
        {"on": "slip", "action": "reground", "max_retries": 1, "back_off_m": 0.01},
        {"on": "timeout", "action": "safe_stop"},
    ],
)


def _check_event(ev: Event, kind: str, guard: str, value: float, t_s: float) -> None:
    assert (ev.kind, ev.stage, ev.guard, ev.t_s) == (kind, "insert", guard, t_s)
    assert ev.value == pytest.approx(value)
    d = ev.as_dict()
    assert set(d) == {"t_s", "stage", "kind", "guard", "value", "detail"}
    assert d["value"] == pytest.approx(value, abs=1e-6)


def test_continue_until_every_success_predicate_holds() -> None:
    sup = Supervisor(INSERT)
    assert sup.evaluate(obs(progress_m=0.019), 3.0).action == "continue"  # depth, no contact
    assert sup.evaluate(obs(F_ext_F=_F(fz=-5.0)), 3.1).action == "continue"  # contact only
    d = sup.evaluate(obs(progress_m=0.019, F_ext_F=_F(fz=-5.0)), 3.2)
    assert d.action == "advance" and d.rule is None
    (ev,) = d.events
    _check_event(ev, "success", "depth_reached+contact_made", 5.0, 3.2)


def test_a_failure_takes_precedence_over_success() -> None:
    sup = Supervisor(INSERT)
    d = sup.evaluate(obs(progress_m=0.019, F_ext_F=_F(fz=-30.0)), 4.0)
    assert d.action == "recover"


def test_recovery_while_the_budget_lasts_then_safe_stop() -> None:
    sup = Supervisor(INSERT)
    bad = obs(F_ext_F=_F(fz=-30.0))
    for attempt in (1, 2):
        d = sup.evaluate(bad, 5.0 + attempt)
        assert d.action == "recover"
        assert d.rule is not None and d.rule.action == "back_off_retry"
        assert d.rule.back_off_m == 0.01
        fail, rec = d.events
        _check_event(fail, "failure", "excess_force", 30.0, 5.0 + attempt)
        _check_event(rec, "recovery", "excess_force", 30.0, 5.0 + attempt)
        assert f"attempt {attempt}/2" in rec.detail and "back_off_retry" in rec.detail
    d = sup.evaluate(bad, 8.0)
    assert d.action == "safe_stop"
    fail, stop = d.events
    _check_event(fail, "failure", "excess_force", 30.0, 8.0)
    _check_event(stop, "safe_stop", "excess_force", 30.0, 8.0)
    assert "budget exhausted" in stop.detail
    assert sup.retries_used == {"excess_force": 2}


def test_each_rule_keeps_its_own_budget() -> None:
    sup = Supervisor(INSERT)
    slipped = obs(slip_m=0.004)
    d = sup.evaluate(slipped, 1.0)
    assert d.action == "recover" and d.rule is not None and d.rule.action == "reground"
    assert "reground (attempt 1/1)" in d.events[1].detail
    # the reground budget is spent; back-off still has its own
    assert sup.evaluate(obs(F_ext_F=_F(fx=40.0)), 1.1).action == "recover"
    d = sup.evaluate(slipped, 1.2)
    assert d.action == "safe_stop" and "budget exhausted" in d.events[1].detail


def test_safe_stop_without_a_rule_or_by_rule() -> None:
    sup = Supervisor(INSERT)
    d = sup.evaluate(obs(q=_q_near_limit(0, 0.01)), 2.0)  # joint_limit has no rule
    assert d.action == "safe_stop" and d.rule is None
    fail, stop = d.events
    _check_event(fail, "failure", "joint_limit", 0.01, 2.0)
    _check_event(stop, "safe_stop", "joint_limit", 0.01, 2.0)
    assert stop.detail == "no recovery rule"
    d = Supervisor(INSERT).evaluate(obs(t_stage_s=9.5), 9.5)
    assert d.action == "safe_stop" and d.events[1].detail == "rule says safe_stop"
    _check_event(d.events[1], "safe_stop", "timeout", 9.5, 9.5)


def test_restart_forgets_progress_memory() -> None:
    stage = make_stage(
        success=[{"type": "depth_reached", "depth_m": 0.02, "tolerance_m": 0.002}],
        failure=[{"type": "no_progress", **NO_PROGRESS}],
        recovery=[
            {"on": "no_progress", "action": "back_off_retry", "max_retries": 1, "back_off_m": 0.01}
        ],
    )
    sup = Supervisor(stage)
    decisions = []
    for t in np.arange(0.0, 1.5, 0.001):  # stalled at 5 mm from the start
        decisions.append((t, sup.evaluate(obs(t_stage_s=t, progress_m=0.005), t)))
    t_fail, d = next((t, d) for t, d in decisions if d.action != "continue")
    assert d.action == "recover" and 1.0 < t_fail < 1.01
    _check_event(d.events[0], "failure", "no_progress", d.events[0].value, t_fail)
    assert d.events[0].value > 1.0
    sup.restart(t_fail)
    # after the restart the stall is measured afresh: quiet for another timeout
    later = [
        sup.evaluate(obs(t_stage_s=t, progress_m=0.005), t)
        for t in np.arange(t_fail + 0.001, t_fail + 0.99, 0.001)
    ]
    assert all(x.action == "continue" for x in later)
    d = sup.evaluate(obs(t_stage_s=t_fail + 1.2, progress_m=0.005), t_fail + 1.2)
    assert d.action == "safe_stop" and "budget exhausted" in d.events[1].detail


def test_decision_and_event_are_values() -> None:
    d = Decision("continue")
    assert d.events == () and d.rule is None
    ev = Event(1.0, "insert", "failure", "slip", 0.5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ev.value = 1.0  # type: ignore[misc]


def test_compiled_plan_guards_evaluate() -> None:
    """Every guard a compiled plan uses exists and accepts its packet parameters."""
    from costream_compiler.compiler import compile_task
    from tests.conftest import EXAMPLES

    plan = compile_task(EXAMPLES / "drill_insertion" / "task.yaml")
    for stage in plan.stages:
        sup = Supervisor(stage)
        # a quiet tick at the very start of the stage: no failure may fire
        d = sup.evaluate(obs(t_stage_s=0.0, t_motion_s=0.0, progress_m=-0.03), 0.0)
        assert d.action in ("continue", "advance"), (stage.name, d.events)
        assert set(sup.last_values) == stage.guards.failure_types() | {
            g.type for g in stage.guards.success
        }
        for rule in stage.recovery:
            assert rule.on in FAILURE


def test_a_suppressed_guard_is_held_off_until_released() -> None:
    """The executor holds a persisting condition (slip) off during its own recovery."""
    sup = Supervisor(INSERT)
    slipped = obs(slip_m=1.0, slip_rad=1.0)  # far beyond any slip threshold
    assert sup.evaluate(slipped, 1.0).action == "recover"
    sup.suppressed.add("slip")
    assert sup.evaluate(slipped, 1.001).action == "continue"
    sup.suppressed.clear()
    assert sup.evaluate(slipped, 1.002).action in ("recover", "safe_stop")


def test_depth_counts_from_the_face_touched_first() -> None:
    """Contact localisation: with a touch window, the first touch near the mouth plane (the
    part put on the face by a search) is the mouth, and the depth counts from it — a part
    that met the face 0.9 mm above where its estimate put the mouth stops 0.9 mm sooner;
    a touch outside the window (a wall deep in the bore) is not the face."""
    g = success_guard(
        {
            "type": "depth_reached", "depth_m": 0.02, "tolerance_m": 0.0001,
            "touch_window_m": 0.0015, "touch_force_n": 3.0,
        }
    )  # fmt: skip
    s = GuardState()
    assert not guards.depth_reached(obs(progress_m=-0.0009, F_ext_F=_F(fz=-1.0)), g, s)[0]
    assert "mouth_m" not in s.extra  # no touch yet: 1 N is not one
    fired, depth = guards.depth_reached(obs(progress_m=-0.0009, F_ext_F=_F(fz=-4.0)), g, s)
    assert not fired and depth == pytest.approx(0.0)
    assert s.extra["mouth_m"] == pytest.approx(-0.0009)
    assert not guards.depth_reached(obs(progress_m=0.0188), g, s)[0]
    fired, depth = guards.depth_reached(obs(progress_m=0.0191), g, s)
    assert fired and depth == pytest.approx(0.0200)
    # a first touch far from the plane is not the face: the depth counts from the anchor
    s2 = GuardState()
    guards.depth_reached(obs(progress_m=0.008, F_ext_F=_F(fz=-5.0)), g, s2)
    assert "mouth_m" not in s2.extra
    assert not guards.depth_reached(obs(progress_m=0.0195), g, s2)[0]
    assert guards.depth_reached(obs(progress_m=0.01995), g, s2)[0]
