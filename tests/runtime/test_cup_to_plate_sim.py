"""Cup -> plate in the simulated world, judged on the true cup: set down upright on the
plate and left standing; and the judge catches a cup that tips over when the plate is not
where the plan believes it (11 cm off: the cup lands on the plate's rim, its centre outside)."""

from __future__ import annotations

import pytest

from costream_compiler.compiler import compile_task
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def plan():  # type: ignore[no-untyped-def]
    return compile_task(EXAMPLES / "cup_to_plate" / "task.yaml")


def test_the_cup_stands_on_the_plate_after_the_hand_has_left(plan) -> None:  # type: ignore[no-untyped-def]
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    assert s["task_success"], s["world"]["reasons"]
    check = next(c for c in s["world"]["checks"] if c.get("stage") == "place")
    after = check["after_release"]
    assert after["ok"] and after["let_go"] and after["tilt_deg"] < 1.0
    assert abs(after["fell_m"]) < 0.001  # set down, not dropped
    # the placement met the plate under the delicate limit (10 N over the judge's window)
    assert s["world"]["true_peak_force_n"] < 10.0


def test_a_cup_set_on_the_plates_rim_tips_over_and_fails(plan) -> None:  # type: ignore[no-untyped-def]
    s = run_plan_sim(
        plan, RunOptions(seed=0, displace="plate:0.11,0,0", verbose=False), echo=lambda _m: None
    )
    assert not s["task_success"]
    check = next(c for c in s["world"]["checks"] if c.get("stage") == "place")
    assert not check["ok"]
    assert check["after_release"]["tilt_deg"] > 45.0  # it fell over once let go
    assert any("tilt" in r for r in s["world"]["reasons"])
