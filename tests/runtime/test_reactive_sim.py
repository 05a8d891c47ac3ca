"""The reactive behavior in the simulated world: an in-hand perturbation mid-insertion.

The bit is turned 10 degrees in the grasp (about the pad normal) half a second into the
insertion, by a torque on the simulated object. With the tactile residual the bit ends
seated and upright in the bore; without the reactive behavior it does not. Both outcomes
and the in-hand rotation are measured on the simulated object, never on the estimate.
"""

import pytest

from costream_compiler.compiler import compile_task
from costream_runtime.run import Perturbation, RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

PERTURB = "rotate:10deg@insert+0.5s"


@pytest.fixture(scope="module")
def plan():
    return compile_task(EXAMPLES / "drill_insertion" / "task.yaml")


def _insert_check(summary):
    return next(c for c in summary["world"]["checks"] if c.get("stage") == "insert")


@pytest.mark.slow
def test_residual_cancels_in_hand_rotation_and_insertion_succeeds(plan):
    s = run_plan_sim(plan, RunOptions(seed=3, perturb=PERTURB, verbose=False), echo=lambda m: None)
    assert s["perturbation_applied_deg"] >= 9.5  # the bit really turned in the hand
    c = _insert_check(s)
    assert s["task_success"], s["world"]
    # at the end of the insertion (before release) the bit is back on nominal: upright, on
    # the bore axis, at the planned depth
    ins = c["in_place"]
    assert ins["tilt_deg"] < 2.0 and ins["lateral_m"] < 0.001
    assert abs(ins["depth_m"] - c["planned_depth_m"]) <= 0.8e-3


@pytest.mark.slow
def test_without_reactive_behavior_the_perturbed_insertion_fails(plan):
    s = run_plan_sim(
        plan,
        RunOptions(seed=3, perturb=PERTURB, ablate="reactive", verbose=False),
        echo=lambda m: None,
    )
    assert s["perturbation_applied_deg"] >= 9.5
    c = _insert_check(s)
    assert not s["task_success"]
    ins = c["in_place"]
    assert ins["tilt_deg"] > 5.0 or ins["lateral_m"] > 0.001 or not ins["ok"]


def test_perturbation_spec_parsing():
    p = Perturbation.parse("rotate:10deg@insert+0.5s")
    assert p.stage == "insert" and p.t_s == 0.5 and abs(p.angle_rad - 0.1745329) < 1e-6
    with pytest.raises(ValueError, match=r"expected e\.g\."):
        Perturbation.parse("spin:10@insert")
    with pytest.raises(ValueError, match="valid choices: reactive"):
        RunOptions(ablate="tactile")


@pytest.mark.slow
def test_reground_on_reobservation_recovers_a_displaced_fixture(plan):
    """The world's fixture is 4 mm from where the plan believes it (beyond the chamfer):
    the insertion stalls, the `reground` rule re-observes the bore (simulated perception
    with the fixture's stated noise), re-solves the stored grounding problem, and the
    retry seats the bit — judged on the simulated bit in the displaced bore."""
    s = run_plan_sim(
        plan, RunOptions(seed=0, displace="fixture:0.004,0,0", verbose=False), echo=lambda m: None
    )
    assert s["task_success"], s["world"]
    c = _insert_check(s)
    assert c["in_place"]["lateral_m"] < 0.001 and c["ok"]


def test_displace_option_is_checked():
    with pytest.raises(ValueError, match="OBJECT:dx,dy,dz"):
        RunOptions(displace="fixture:0.004")
