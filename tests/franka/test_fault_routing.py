"""How the executor routes a robot-side error (what FrankaBackend reports as ``fault``).

The executor's side of the routing, checked on the MuJoCo backend with the robot's error
injected at a chosen tick: a contact reflex is the stage's ``excess_force`` failure (the
grasp's rule backs off and retries, and the robot is re-armed with
``automaticErrorRecovery``); any other error is a safe stop naming it. The same paths on
the real ``FrankaBackend``, with the reflex injected through franka-sim's shim (franka-sim
itself never raises one), are ``test_robot_faults.py``.
"""

from __future__ import annotations

import pytest

from costream_runtime.executor import Executor
from costream_runtime.recorder import Recorder
from costream_runtime.robot_model import RobotModel


class FaultInjector:
    """The simulated arm, plus a robot error raised at ``t_s`` into stage ``stage``."""

    def __init__(self, sim, error: str, stage_start_s: float, force: bool) -> None:
        self.sim, self.error, self.at, self.force = sim, error, stage_start_s, force
        self.dt_s = sim.dt_s
        self.fault: str | None = None
        self.cleared: list[bool] = []
        self._fired = False

    def read(self):
        s = self.sim.read()
        if not self._fired and s.t_s >= self.at:
            self._fired, self.fault = True, self.error
        return s

    def apply(self, cmd) -> None:
        self.sim.apply(cmd)

    def fault_is_force(self) -> bool:
        return self.force

    def clear_fault(self, recover: bool) -> None:
        self.cleared.append(recover)
        self.fault = None


def _run(plan_path, error: str, at_s: float, force: bool):
    from costream_compiler.plan import load_verified_plan
    from costream_runtime.sim.mujoco_backend import MujocoBackend

    plan = load_verified_plan(plan_path)
    sim = MujocoBackend(plan.scene.model_dump(mode="json"), seed=0)
    b = FaultInjector(sim, error, at_s, force)
    ex = Executor(plan, b, RobotModel.load(), Recorder())
    try:
        return ex.run(), b
    finally:
        sim.close()


@pytest.mark.slow
def test_a_contact_reflex_goes_through_the_stages_excess_force_recovery(fr3_plans):
    # 4.2 s: in the grasp's guarded descent (pre_grasp ends at 3.9 s), whose excess_force
    # rule is back_off_retry
    res, b = _run(fr3_plans["short"], "cartesian_reflex", 4.2, force=True)
    assert b.cleared == [True]  # recovered: automaticErrorRecovery on the robot
    kinds = [(e.stage, e.kind, e.guard) for e in res.events]
    assert ("grasp", "robot_error", "") in kinds
    assert ("grasp", "failure", "excess_force") in kinds
    grasp = next(s for s in res.stages if s.name == "grasp")
    assert grasp.retries == 1 and grasp.outcome == "done" and res.completed


@pytest.mark.slow
def test_any_other_robot_error_is_a_safe_stop_that_names_it(fr3_plans):
    res, b = _run(fr3_plans["short"], "communication_constraints_violation", 0.5, force=False)
    assert b.cleared == [False]
    assert res.safe_stopped and not res.completed
    stop = [e for e in res.events if e.kind == "safe_stop"]
    assert stop[0].guard == "robot_error"
    assert stop[0].detail == "communication_constraints_violation"
    assert res.stages[0].outcome == "safe_stop"
