"""A placement meets its support slowly enough for its force limit, and lets go only once
the fingers are clear of the part (the cup -> plate example)."""

from __future__ import annotations

import numpy as np

from costream_compiler.compiler import compile_task
from costream_compiler.profiles import load_calibration
from tests.conftest import EXAMPLES


def _stage(plan, name):  # type: ignore[no-untyped-def]
    return next(s for s in plan.stages if s.name == name)


def _speed_at_contact(stage) -> float:  # type: ignore[no-untyped-def]
    """The nominal speed where a guarded descent reaches its goal (the calibration's
    overshoot before the end of the motion; a grasp's descent ends at its goal)."""
    m = stage.motion
    t, z = np.asarray(m.t), np.asarray(m.pos)[:, 2]
    over = 0.0 if stage.kind == "grasp" else load_calibration("franka_panda").overshoot_m
    z_goal = z[-1] - over
    v = np.gradient(z, t)
    return float(np.interp(z_goal, z, v))


def test_a_delicate_placement_meets_its_support_at_the_low_force_limits_speed() -> None:
    cal = load_calibration("franka_panda")
    assert cal.contact_speed_mps is not None
    cup = compile_task(EXAMPLES / "cup_to_plate" / "task.yaml")
    place = _stage(cup, "place")  # delicate_placement: the low force limit (10 N)
    assert 0.0 < _speed_at_contact(place) <= cal.contact_speed_mps["low"] + 1e-4
    # a rigid insertion's descent (medium limit) keeps the faster contact
    gpu = compile_task(EXAMPLES / "gpu_insertion" / "task.yaml")
    descents = [s for s in gpu.stages if s.motion.template == "guarded_descent"]
    assert descents
    for s in descents:
        assert _speed_at_contact(s) <= cal.contact_speed_mps["medium"] + 1e-4


def test_release_waits_for_the_fingers_to_clear_a_wide_part() -> None:
    """A 56 mm cup is held wider than half the opening (the former ``released`` width):
    the release now needs the fingers 10 mm (the preshape clearance) past the cup; a drill
    bit's release keeps half the opening."""
    cup = compile_task(EXAMPLES / "cup_to_plate" / "task.yaml")
    g = next(g for g in _stage(cup, "release").guards.success if g.type == "released")
    assert g.min_width_m == np.float64(0.056 + 0.01).round(6)
    drill = compile_task(EXAMPLES / "drill_insertion" / "task.yaml")
    rel = next(s for s in drill.stages if s.kind == "release")
    g = next(g for g in rel.guards.success if g.type == "released")
    assert g.min_width_m == 0.04


def test_a_grasp_closes_with_the_force_its_scene_grasp_states() -> None:
    """The cup's grasp states 20 N (a cup is gripped gently); the drill bit's states none
    and closes with the calibration's 60 N. verify accepts the stated force and flags a
    resealed plan whose grasp squeezes harder than its scene grasp says."""
    import json

    from costream_compiler.plan import calibration_problems
    from costream_plan.io import plan_hash
    from costream_plan.model import Plan

    cup = compile_task(EXAMPLES / "cup_to_plate" / "task.yaml")
    assert _stage(cup, "grasp").gripper.force_n == 20.0
    assert not calibration_problems(cup)
    drill = compile_task(EXAMPLES / "drill_insertion" / "task.yaml")
    grasp = next(s for s in drill.stages if s.gripper.command == "close")
    assert grasp.gripper.force_n == load_calibration("franka_panda").gripper["grasp_force_n"]
    d = json.loads(cup.model_dump_json())
    next(s for s in d["stages"] if s["name"] == "grasp")["gripper"]["force_n"] = 60.0
    d["plan_sha256"] = plan_hash(d)
    problems = calibration_problems(Plan.model_validate_json(json.dumps(d)))
    assert any("gripper.force_n" in p and "stated force" in p for p in problems), problems
