"""Clothes -> box in the simulated world: a towel (a MuJoCo flex, held by friction only)
pinched by its edge on the table, lifted, lowered into an open box and let go, judged on
its true vertices once the hand has left; and the judge catches a towel left hanging over
the box's wall (the box 100 mm from where the plan believes it)."""

from __future__ import annotations

import pytest

from costream_compiler.compiler import compile_task
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def plan():  # type: ignore[no-untyped-def]
    return compile_task(EXAMPLES / "clothes_to_box" / "task.yaml")


def _check(s: dict) -> dict:
    return next(c for c in s["world"]["checks"] if c.get("stage") == "place")


def test_the_towel_ends_in_the_box(plan) -> None:  # type: ignore[no-untyped-def]
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    assert s["task_success"], s["world"]["reasons"]
    c = _check(s)
    # carried: most of it was over the opening before the hand let go
    assert c["inside_fraction_before_release"] > 0.5
    after = c["after_release"]
    assert after["vertices"] == 81 and after["let_go"]
    assert after["inside_fraction"] >= 0.9
    forces = {f["stage"]: f for f in s["world"]["stage_forces"]}
    assert all(f["ok"] for f in forces.values())  # each under its own guard's limit
    # the pinch presses on the table (rigid_insertion's 25 N); carrying and letting go
    # stay under the delicate-placement limit
    assert forces["grasp"]["guard_limit_n"] == 25.0
    assert max(forces[k]["true_peak_force_n"] for k in ("lift", "transfer", "place")) < 10.0


def test_a_towel_hanging_over_the_wall_fails(plan) -> None:  # type: ignore[no-untyped-def]
    opts = RunOptions(seed=0, displace="storage_box:0,0.1,0", verbose=False)
    s = run_plan_sim(plan, opts, echo=lambda _m: None)
    assert s["completed"]  # every stage ran: only the world says it failed
    assert not s["task_success"]
    after = _check(s)["after_release"]
    assert 0.2 < after["inside_fraction"] < 0.9  # partly in, partly over the wall
    assert any("vertices inside" in r for r in s["world"]["reasons"])
