"""Issue #30, defects 1 and 6 on the real FrankaBackend, against franka-sim through its
shim (:mod:`costream_runtime.franka.fsim_shim`): a push on the arm reported as libfranka
reports it (franka-sim itself reports zero external torque), and a collision reflex
(franka-sim ignores ``setCollisionBehavior``) injected mid-stage.

* The push reads as the push, sign included, in the runtime's wrench estimate (the same
  as the MuJoCo backend's under the same push: ``test_force_sign.py``).
* A reflex in the grasp's guarded descent goes through its ``excess_force`` rule
  (back-off-retry): ``automaticErrorRecovery``, a new motion, the stage completes.
* A reflex in free space, where no rule allows a recovery, is a safe stop and the robot is
  not recovered.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from .conftest import REPO

#: the environment pushes the hand up (world +z) with 12 N: along the EE-TCP axis of the
#: downward-pointing hand, so the wrench at the TCP is the same force and no moment
PUSH = [0.0, 0.0, 12.0, 0.0, 0.0, 0.0]


def _drive(franka_sim, plan, out, *inject: str, loop: str = "torque", extra=()):
    args = [str(plan), "--loop", loop, "--out", str(out)]
    args += ["--control", str(franka_sim.server.control)]
    for x in inject:
        args += ["--inject", x]
    return franka_sim.drive(*args, *extra)


@pytest.mark.slow
def test_a_push_and_a_contact_reflex_on_the_real_backend(franka_sim, fr3_plans, tmp_path):
    log0 = len(franka_sim.log_text())
    s = _drive(
        franka_sim,
        fr3_plans["short"],
        tmp_path,
        f"1.0:{json.dumps({'push': PUSH})}",
        '2.0:{"push": null}',
        '4.25:{"reflex": "cartesian_reflex"}',
        extra=("--set", "gripper_homing=true"),
    )
    log = franka_sim.log_text()[log0:]
    # the push, in the runtime's estimate (world axes, tared at the stage's start)
    rec = np.load(tmp_path / "log.npz")
    t, F = rec["t_s"], rec["wrench"]
    during = (t > 1.5) & (t < 2.0)
    before = t < 0.9
    assert F[during, 2].mean() == pytest.approx(12.0, abs=1.5), F[during, 2].mean()
    assert np.abs(F[during, :2]).max() < 2.0
    assert np.abs(F[before, :3]).max() < 0.5
    # the reflex: the grasp's excess_force rule, automaticErrorRecovery, a new motion
    assert "cartesian_reflex (injected by fsim_shim) -- aborting the motion" in log
    assert "AutomaticErrorRecovery" in log
    assert s["error_recoveries"] == 1
    assert any("cartesian_reflex" in e for e in s["robot_errors"]), s["robot_errors"]
    grasp = next(st for st in s["stages"] if st["name"] == "grasp")
    assert grasp["retries"] == 1 and grasp["outcome"] == "done", s["stages"]
    events = json.loads((tmp_path / "events.json").read_text())
    kinds = [(e["stage"], e["kind"], e["guard"]) for e in events]
    assert ("grasp", "robot_error", "") in kinds
    assert ("grasp", "failure", "excess_force") in kinds
    assert s["task_success"] and s["returncode"] == 0, s["stdout"]
    # the hand was homed once, before the first stage (the calibration asked for it)
    assert s["gripper_homing"] is True
    assert [g["action"] for g in s["gripper_calls"]][:1] == ["homing"]


@pytest.mark.slow
def test_a_reflex_where_no_rule_allows_recovery_stops_without_recovering(
    franka_sim, fr3_plans, tmp_path
):
    log0 = len(franka_sim.log_text())
    s = _drive(franka_sim, fr3_plans["short"], tmp_path, '1.0:{"reflex": "joint_reflex"}')
    log = franka_sim.log_text()[log0:]
    assert "joint_reflex (injected by fsim_shim) -- aborting the motion" in log
    assert "AutomaticErrorRecovery" not in log
    assert s["error_recoveries"] == 0 and s["returncode"] == 1
    assert s["stages"][0]["name"] == "pre_grasp" and s["stages"][0]["outcome"] == "safe_stop"
    events = json.loads((tmp_path / "events.json").read_text())
    stop = [e for e in events if e["kind"] == "safe_stop"]
    assert stop and stop[0]["guard"] == "excess_force", stop


def test_robot_check_prints_the_pushs_sign_and_never_moves_the_arm(franka_sim):
    """``costream robot-check``: with the hand pushed up (+z, by the shim), the printed
    runtime wrench reads +12 N along z and libfranka's own the opposite; no motion is
    started (franka-sim logs every Move)."""
    log0 = len(franka_sim.log_text())
    franka_sim.server.request(push=PUSH)
    try:
        r = franka_sim.run(
            [
                str(REPO / ".venv" / "bin" / "costream"),
                "robot-check",
                "127.0.0.1",
                "--duration",
                "1.5",
            ],
            timeout=60,
        )
    finally:
        franka_sim.server.request(push=None)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = [ln for ln in r.stdout.splitlines() if ln.startswith("F_tcp")]
    assert len(rows) >= 3, r.stdout
    fz = [float(ln.split()[4]) for ln in rows]
    lf = [float(ln.split("fz")[1].split(")")[0]) for ln in rows]
    assert all(abs(f - 12.0) < 0.5 for f in fz), rows
    assert all(abs(f + 12.0) < 0.5 for f in lf), rows
    assert "width" in rows[0] and "period median" in rows[0]
    assert "the arm was not moved" in r.stdout
    assert "kMove" not in franka_sim.log_text()[log0:]
