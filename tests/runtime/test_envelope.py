"""The runtime's safety envelope: the calibration lies inside it, every example's plan
passes it, and the simulated run never commands beyond it (checked in the log)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from costream_compiler.cli import app
from costream_compiler.compiler import compile_task
from costream_compiler.profiles import load_calibration
from costream_runtime.envelope import check_plan, load_envelope
from tests.conftest import EXAMPLES

REPO = Path(__file__).resolve().parents[2]
runner = CliRunner()


def _compile_press(plan: Path) -> None:
    task = EXAMPLES / "press_button" / "task.yaml"
    assert runner.invoke(app, ["compile", str(task), "-o", str(plan)]).exit_code == 0


def test_every_calibrated_number_lies_inside_the_envelope() -> None:
    """The compiler can never emit a plan the runtime refuses for its numbers alone."""
    cal, env = load_calibration("franka_panda"), load_envelope("franka_panda")
    lim, hw = env.plan_limits, env.hardware
    assert max(cal.stiffness["translation_npm"].values()) <= lim["stiffness_translation_npm"]
    assert max(cal.stiffness["rotation_nmprad"].values()) <= lim["stiffness_rotation_nmprad"]
    assert max(v for v in cal.force_limit_n.values() if v) <= lim["force_guard_n"]
    assert max(cal.force_target_n.values()) <= lim["force_target_n"]
    assert max(cal.torque_limit_nm.values()) <= lim["torque_guard_nm"]
    assert cal.residual_limit.translation_m <= lim["residual_translation_m"]
    assert cal.residual_limit.rotation_rad <= lim["residual_rotation_rad"]
    assert cal.gripper["grasp_force_n"] <= hw["gripper_continuous_force_n"]
    assert cal.hardware.control_rate_hz == hw["control_rate_hz"]
    assert cal.hardware.joint_torque_limit_nm == hw["joint_torque_nm"]
    assert cal.hardware.joint_position_min_rad == hw["joint_position_min_rad"]
    assert cal.hardware.joint_position_max_rad == hw["joint_position_max_rad"]
    for s in cal.speed.values():
        assert s.v_mps <= env.speed_margin * hw["cartesian_velocity_mps"]
        assert s.w_radps <= env.speed_margin * hw["cartesian_angular_velocity_radps"]


@pytest.mark.parametrize(
    "example",
    sorted(p.parent.name for p in EXAMPLES.glob("*/task.yaml")),
)
def test_every_example_plan_is_inside_the_envelope(example: str) -> None:
    assert check_plan(compile_task(EXAMPLES / example / "task.yaml")) == []


def test_the_tick_saturates_to_the_envelope_not_the_plan() -> None:
    from costream_runtime.controllers import TorqueSafety

    env = load_envelope("franka_panda")
    safety = TorqueSafety(env.torque_limits(), 0.001)
    tau = safety(np.full(7, 500.0), np.zeros(7))  # a broken computation asks for 500 Nm
    np.testing.assert_allclose(tau, np.full(7, 1.0))  # 1000 Nm/s: 1 Nm in the first tick
    for _ in range(200):
        tau = safety(np.full(7, 500.0), np.zeros(7))
    np.testing.assert_allclose(tau, env.hardware["joint_torque_nm"])


@pytest.mark.slow
def test_a_run_stays_inside_the_envelope(tmp_path: Path) -> None:
    """The press (the example that pushes hardest) in simulation: torques, torque rates,
    TCP speed and the estimated force within the envelope on every logged tick."""
    plan = tmp_path / "plan.json"
    _compile_press(plan)
    out = tmp_path / "run"
    r = runner.invoke(app, ["run", str(plan), "--sim", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    env = load_envelope("franka_panda")
    with np.load(out / "log.npz") as f:
        log = {k: f[k] for k in f.files}
    tau = log["tau"]
    assert np.all(np.abs(tau) <= np.asarray(env.hardware["joint_torque_nm"]) + 1e-9)
    # the rate limit is on the user torque (gravity excluded); gravity changes slowly
    dtau = np.abs(np.diff(tau, axis=0)).max()
    assert dtau <= env.hardware["joint_torque_rate_nmps"] * 0.001 + 0.05, dtau
    v = np.linalg.norm(np.diff(log["p_meas"], axis=0), axis=1) / 0.001
    assert v.max() <= env.speed_margin * env.hardware["cartesian_velocity_mps"]
    F = np.linalg.norm(log["wrench"][:, :3], axis=1)
    assert F.max() <= env.plan_limits["force_guard_n"]


@pytest.mark.slow
def test_the_runtime_runs_a_plan_without_the_compiler(tmp_path: Path) -> None:
    """`python -m costream_runtime run` with every `costream_compiler` import refused."""
    plan = tmp_path / "plan.json"
    _compile_press(plan)
    blocker = tmp_path / "block" / "sitecustomize.py"
    blocker.parent.mkdir()
    blocker.write_text(
        "import sys\n"
        "class _NoCompiler:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'costream_compiler' or name.startswith('costream_compiler.'):\n"
        "            raise ImportError('the compiler is absent on this machine: ' + name)\n"
        "sys.meta_path.insert(0, _NoCompiler())\n"
    )
    env = dict(os.environ, PYTHONPATH=str(blocker.parent), MUJOCO_GL="egl")
    cmd = [sys.executable, "-m", "costream_runtime"]
    r = subprocess.run([*cmd, "verify", str(plan)], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "run"
    r = subprocess.run(
        [*cmd, "run", str(plan), "--sim", "--quiet", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "SUCCESS: 3/3 stages" in r.stdout
    assert json.loads((out / "summary.json").read_text())["task_success"] is True
    # and the blocker really blocks: importing the compiler fails in that environment
    r = subprocess.run(
        [sys.executable, "-c", "import costream_compiler.compiler"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode != 0 and "the compiler is absent" in r.stderr
    # a tampered plan is refused there too, with exit 2
    d = json.loads(plan.read_text())
    d["stages"][1]["controller"]["stiffness"][0] = 1e7
    from costream_plan.io import canonical_json, plan_hash

    plan.write_text(canonical_json(d | {"plan_sha256": plan_hash(d)}))
    r = subprocess.run([*cmd, "run", str(plan), "--sim"], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "runtime safety envelope" in r.stderr
    assert "Traceback" not in r.stderr
