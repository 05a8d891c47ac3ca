"""RAM insertion into a latching slot, in the simulated world, judged on the slot itself:
latched (the detent caught the seat, both latches shut over the module's notches), the
module at the slot's depth, the hand let go. The judge catches a module pushed in but not
latched (a seat stiffer than the plan believes) and latches that cannot close (a module
without notches)."""

from __future__ import annotations

import copy

import pytest

from costream_compiler.compiler import compile_task
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def plan():  # type: ignore[no-untyped-def]
    return compile_task(EXAMPLES / "ram_insertion" / "task.yaml")


def _world(plan, edit):  # type: ignore[no-untyped-def]
    scene = copy.deepcopy(plan.scene.model_dump(mode="json"))
    edit({o["id"]: o for o in scene["objects"]})
    return scene


def _latch_check(s: dict) -> dict:
    return next(c for c in s["world"]["checks"] if c.get("stage") == "latch")


def test_the_module_is_latched_at_the_slots_depth(plan) -> None:  # type: ignore[no-untyped-def]
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    assert s["task_success"], s["world"]["reasons"]
    c = _latch_check(s)
    assert c["latched"] and c["latches_shut"] == 2 and c["let_go"]
    assert c["depth_m"] == pytest.approx(0.005, abs=0.0002)
    assert s["world"]["true_peak_force_n"] < 50.0  # the locking guard's limit
    # the seat stage's own check is reported, but the latch press decides the part's place
    seat = next(c for c in s["world"]["checks"] if c.get("stage") == "seat")
    assert seat["superseded_by"] == "latch"


def test_a_seat_stiffer_than_the_press_leaves_the_module_unlatched(plan) -> None:  # type: ignore[no-untyped-def]
    def stiff(objs: dict) -> None:  # 30 N: more than the press's 18 N target
        objs["motherboard"]["affordances"][0]["latch"]["force_n"] = 30.0

    s = run_plan_sim(
        plan, RunOptions(seed=0, verbose=False, world=_world(plan, stiff)), echo=lambda _m: None
    )
    assert not s["task_success"]
    c = _latch_check(s)
    assert not c["latched"] and c["latches_shut"] == 0
    assert c["depth_m"] < 0.004  # it rests on the seat, 1.5 mm short of the floor
    assert any("not latched" in r for r in s["world"]["reasons"])


def test_latches_cannot_shut_on_a_module_without_notches(plan) -> None:  # type: ignore[no-untyped-def]
    def plain(objs: dict) -> None:
        objs["ram"]["affordances"] = [a for a in objs["ram"]["affordances"] if a["type"] != "slot"]

    s = run_plan_sim(
        plan, RunOptions(seed=0, verbose=False, world=_world(plan, plain)), echo=lambda _m: None
    )
    assert not s["task_success"]
    c = _latch_check(s)
    assert not c["latched"] and c["latches_shut"] < 2
