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


@pytest.mark.slow
def test_a_tactile_worker_killed_mid_run_is_reported_and_the_run_carries_on(plan, monkeypatch):
    """The worker process is killed 1 s after the grasp's reference: no estimate arrives
    after that, the stages run on their residual fallback, and the run says so."""
    from costream_runtime import async_estimator

    due = async_estimator.AsyncTactileResidual.due
    state = {"ref_t": None, "killed_at": None, "stamps": []}

    def due_then_kill(self, t_s):
        if self.T_tcp_s is not None and state["ref_t"] is None:
            state["ref_t"] = t_s
        if state["killed_at"] is None and state["ref_t"] is not None and t_s > state["ref_t"] + 1:
            self._proc._proc.kill()
            self._proc._proc.join()
            state["killed_at"] = t_s
        return due(self, t_s)

    update = async_estimator.AsyncTactileResidual.update

    def recording_update(self, t_s):
        est = update(self, t_s)
        state["stamps"].append(est.t_s)
        return est

    monkeypatch.setattr(async_estimator.AsyncTactileResidual, "due", due_then_kill)
    monkeypatch.setattr(async_estimator.AsyncTactileResidual, "update", recording_update)
    said = []
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=said.append)
    assert state["killed_at"] is not None
    assert "exit code -9" in s["tactile_broken"]["drill_bit"]
    assert any("tactile estimates for 'drill_bit' stopped mid-run" in m for m in said)
    assert state["stamps"] and max(state["stamps"]) <= state["killed_at"]
    assert s["stages_done"] >= 1 and not s["sim_unstable"]
