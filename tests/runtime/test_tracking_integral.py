"""The tracking integral: joint friction leaves a Cartesian impedance short of its command;
integrating the pose error (bounded, frozen in contact) takes that back. Checked on the
real simulator (the CPU into its socket, 0.3 mm of play a side, under 0.45 N m of Coulomb
friction on joints 1-4 and 0.18 N m on 5-7) and on the law itself."""

from __future__ import annotations

import json

import numpy as np
import pytest

from costream_compiler.compiler import compile_task
from costream_plan.model import Plan
from costream_runtime.controllers import TrackingIntegral
from costream_runtime.run import RunOptions, run_plan_sim
from tests.conftest import EXAMPLES

FRICTION = {  # an evaluation trial's draw with the arm's joint friction near its upper end
    "pad_friction_factor": 1.0,
    "object_friction_factor": {},
    "mass_factor": {},
    "joint_friction_nm": [0.45] * 4 + [0.18] * 3,  # the profile's ranges: 0.1-0.5, 0.05-0.2
    "payload_mass_error_kg": 0.0,
    "payload_com_error_m": [0.0, 0.0, 0.0],
    "tau_bias_wrench": [0.0] * 6,
    "tau_drift_wrench_per_s": [0.0] * 6,
}


def _without_integral(plan: Plan) -> Plan:
    d = plan.model_dump(mode="json")
    for st in d["stages"]:
        st["controller"]["integral"]["rate_per_s"] = 0.0
    return Plan.model_validate_json(json.dumps(d))


@pytest.mark.slow
def test_under_joint_friction_the_integral_seats_a_cpu_the_bare_impedance_misses() -> None:
    plan = compile_task(EXAMPLES / "cpu_placement" / "task.yaml")
    runs = {}
    for name, p in (("integral", plan), ("bare", _without_integral(plan))):
        s = run_plan_sim(p, RunOptions(seed=0, verbose=False, variation=FRICTION),
                         echo=lambda _m: None)  # fmt: skip
        check = next(c for c in s["world"]["checks"] if c.get("stage") == "place_flat")
        runs[name] = (s["task_success"], check["in_place"])
    ok, at = runs["integral"]
    assert ok and at["lateral_m"] < 0.0003, at  # within the socket's play
    ok, at = runs["bare"]
    assert not ok and at["lateral_m"] > 0.0005, at  # ~1 mm short: on the lead-in, not in


def _integral(force_target=(0.0,) * 6):  # type: ignore[no-untyped-def]
    plan = compile_task(EXAMPLES / "cpu_placement" / "task.yaml")
    ctrl = plan.stages[0].controller.model_copy(update={"force_target": list(force_target)})
    return TrackingIntegral(ctrl, 0.001), ctrl


def test_the_integral_grows_with_the_error_is_bounded_and_freezes_in_contact() -> None:
    ti, ctrl = _integral()
    K = np.asarray(ctrl.stiffness)
    I_W, e = np.zeros(6), np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])
    ti.step(I_W, e, 0.0, np.eye(3))
    assert I_W[0] == pytest.approx(ctrl.integral.rate_per_s * K[0] * 0.001 * 0.001)
    for _ in range(20000):  # 20 s of a 1 mm error: capped
        ti.step(I_W, e, 0.0, np.eye(3))
    assert I_W[0] == pytest.approx(ctrl.integral.max_force_n)
    frozen = I_W.copy()
    ti.step(I_W, -10 * e, ctrl.integral.freeze_force_n + 0.1, np.eye(3))  # in contact
    assert np.array_equal(I_W, frozen)
    # the composition frame's axes: a frame turned 90 deg about z integrates world x on y
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    I2 = np.zeros(6)
    ti.step(I2, e, 0.0, R)
    assert I2[0] > 0 and abs(I2[1]) < 1e-15


def test_no_integration_on_the_axes_the_force_loop_owns() -> None:
    ti, _ = _integral(force_target=(0.0, 0.0, 10.0, 0.0, 0.0, 0.0))
    I_W = np.zeros(6)
    for _ in range(1000):
        ti.step(I_W, np.array([0.001, 0.001, 0.001, 0.0, 0.0, 0.0]), 0.0, np.eye(3))
    assert I_W[2] == 0.0 and I_W[0] > 0.0 and I_W[1] > 0.0
    # the admittance's axes (an insertion's lateral ones): what was integrated stays
    plan = compile_task(EXAMPLES / "cpu_placement" / "task.yaml")
    owned = np.array([True, True, False, False, False, False])
    ti = TrackingIntegral(plan.stages[0].controller, 0.001, owned)
    I_W = np.array([1.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(1000):
        ti.step(I_W, np.array([0.001, 0.001, 0.001, 0.0, 0.0, 0.0]), 0.0, np.eye(3))
    assert I_W[0] == 1.0 and I_W[1] == -1.0 and I_W[2] > 0.0


def test_a_stage_with_a_force_target_never_freezes_its_motion_axes() -> None:
    """A wipe is in contact by design: its lanes are followed against the eraser's
    friction (the integral keeps integrating above the contact threshold)."""
    plan = compile_task(EXAMPLES / "whiteboard_wipe" / "task.yaml")
    wipe = next(st for st in plan.stages if st.kind == "wipe")
    ti = TrackingIntegral(wipe.controller, 0.001)
    I_W = np.zeros(6)
    ti.step(I_W, np.array([0.001, 0.0, 0.001, 0.0, 0.0, 0.0]), 50.0, np.eye(3))
    assert I_W[0] > 0.0 and I_W[2] == 0.0  # lateral follows; the force-target normal holds
