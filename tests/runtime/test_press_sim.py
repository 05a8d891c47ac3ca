"""A force-target press in the real MuJoCo simulation: examples/press_button.

The button is a mechanism in the world (a cap on a spring-loaded slide joint with a travel
stop, pushed by the fingertips through contact and friction). Two simulated runs per module:
the example through the CLI (compile, run, world check), and the same plan in a world whose
spring is far stiffer than the force target can push — the robot's own guards are satisfied
there (the estimated force reaches the target), but the button does not travel, and the
judge, which reads the world and not the plan, says so. The other tests build the world
without the robot (no control loop) and take a fraction of a second.
"""

from __future__ import annotations

import copy
import json
from typing import Any

import mujoco
import numpy as np
import pytest
from pydantic import ValidationError
from typer.testing import CliRunner

import costream_runtime.run as run_module
import costream_runtime.success as success
from costream_compiler.cli import app
from costream_compiler.compiler import compile_task
from costream_compiler.schema.scene import Affordance
from costream_plan.se3 import SE3
from costream_runtime.run import RunOptions, run_plan_sim
from costream_runtime.sim.world_builder import BUTTON_CAP_MASS_KG, build_world
from tests.conftest import EXAMPLES

runner = CliRunner()
TASK = EXAMPLES / "press_button" / "task.yaml"
BUTTON = "panel.button"
STIFF_SPRING_NPM = 20000.0  # 100 N at the 5 mm stop: ten times the 10 N force target
G = 9.81


@pytest.fixture(scope="module")
def plan() -> dict[str, Any]:
    return compile_task(TASK)


def _d(plan: Any) -> dict[str, Any]:
    return plan if isinstance(plan, dict) else plan.model_dump(mode="json")


def _button(plan: Any) -> dict[str, Any]:
    (obj,) = [o for o in _d(plan)["scene"]["objects"] if o["id"] == BUTTON.split(".")[0]]
    (aff,) = [a for a in obj["affordances"] if a["id"] == BUTTON.split(".")[1]]
    return aff


def _press(plan: Any) -> dict[str, Any]:
    (st,) = [s for s in _d(plan)["stages"] if s["kind"] == "press"]
    return st


class _TracedRecord(success.WorldRecord):
    """The judge's world record, also keeping every tick's (t, stage, travel, true force)."""

    last: _TracedRecord | None = None

    def __init__(self, plan: dict[str, Any], backend: Any, *args: Any) -> None:
        super().__init__(plan, backend, *args)
        self.rows: list[tuple[float, int, float, float]] = []
        _TracedRecord.last = self

    def sample(self, stage_index: int) -> None:
        super().sample(stage_index)
        self.rows.append(
            (
                float(self.data.time),
                stage_index,
                self.travel_m(BUTTON),
                self.contact_force_n(BUTTON),
            )
        )


@pytest.fixture(scope="module")
def cli_press(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """``costream compile`` + ``costream run --sim`` of the example, the world traced."""
    d = tmp_path_factory.mktemp("press")
    plan_path, out = d / "plan.json", d / "run"
    compiled = runner.invoke(app, ["compile", str(TASK), "-o", str(plan_path)])
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(success, "WorldRecord", _TracedRecord)
        ran = runner.invoke(app, ["run", str(plan_path), "--sim", "--seed", "0", "--out", str(out)])
    with np.load(out / "log.npz") as f:
        log = {k: f[k] for k in f.files}
    return {
        "compiled": compiled,
        "ran": ran,
        "plan": json.loads(plan_path.read_text()),
        "log": log,
        "summary": json.loads((out / "summary.json").read_text()),
        "events": json.loads((out / "events.json").read_text()),
        "world": np.array(_TracedRecord.last.rows),
    }


# ---- the world: a spring-loaded button, no weld ---------------------------------------------
def test_scene_describes_a_spring_button_only_with_all_its_numbers() -> None:
    pose = {"pos": [0.0, 0.0, 0.0], "quat_wxyz": [0.0, 1.0, 0.0, 0.0]}
    spring = {"diameter": 0.03, "travel": 0.005, "stiffness": 800.0}
    ok = Affordance.model_validate({"id": "b", "type": "button", "pose": pose, **spring})
    assert (ok.travel, ok.stiffness) == (0.005, 800.0)
    assert Affordance.model_validate({"id": "b", "type": "button"}).travel is None  # rigid
    with pytest.raises(ValidationError, match="missing stiffness"):
        Affordance.model_validate({"id": "b", "type": "button", "diameter": 0.03, "travel": 0.005})
    with pytest.raises(ValidationError, match="cannot have them"):
        Affordance.model_validate({"id": "b", "type": "bore", "depth": 0.02, **spring})


def test_button_is_a_cap_on_a_spring_slide_joint_with_a_travel_stop(plan: dict[str, Any]) -> None:
    """Pushed along its axis by a known force (no robot), the cap moves F/k, stops at its
    travel, and springs back when let go; it never touches its housing."""
    aff = _button(plan)
    k, travel = aff["stiffness"], aff["travel"]
    model, info = build_world(_d(plan)["scene"], include_robot=False)
    b = info.buttons[BUTTON]
    assert model.neq == 0  # no weld or other equality constraint anywhere
    assert model.jnt_type[b.joint_id] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_allclose(model.jnt_range[b.joint_id], [0.0, travel])
    assert model.jnt_stiffness[b.joint_id] == pytest.approx(k)
    assert b.travel_m == travel
    data = mujoco.MjData(model)
    T_W_A = SE3.from_dict(_d(plan)["scene"]["objects"][0]["pose"]) @ SE3.from_dict(aff["pose"])
    axis_W = T_W_A.rotation[:, 2]  # into the panel (down)
    weight_n = BUTTON_CAP_MASS_KG * G * float(-axis_W[2])  # the cap's weight along it

    def settle(push_n: float) -> float:
        data.xfrc_applied[b.body_id, :3] = push_n * axis_W
        for _ in range(1500):
            mujoco.mj_step(model, data)
        assert data.ncon == 0  # the cap slides in its housing without touching it
        return float(data.qpos[b.qposadr])

    assert settle(0.0) == pytest.approx(weight_n / k, abs=2e-5)
    assert settle(2.0) == pytest.approx((2.0 + weight_n) / k, abs=2e-5)  # on the spring
    assert k * travel < 10.0
    assert settle(10.0) == pytest.approx(travel, abs=1e-4)  # on the stop
    assert settle(0.0) == pytest.approx(weight_n / k, abs=2e-5)  # springs back out


# ---- the example runs to world-judged success ------------------------------------------------
@pytest.mark.slow
def test_cli_compiles_and_runs_the_press_to_world_judged_success(cli_press: dict) -> None:
    assert cli_press["compiled"].exit_code == 0, cli_press["compiled"].output
    ran = cli_press["ran"]
    assert ran.exit_code == 0, ran.output
    assert "SUCCESS: 3/3 stages" in ran.output
    assert "press: button panel.button" in ran.output  # the world check, as lines
    assert "pressed " in ran.output and "true contact force on the cap" in ran.output
    summary = cli_press["summary"]
    assert summary["task_success"] and summary["completed"]
    (check,) = summary["world"]["checks"]
    assert check["ok"]
    full = check["full_travel_m"]
    assert check["travel_m"] >= success.BUTTON_TRAVEL_FRACTION * full
    assert check["final_travel_m"] <= success.BUTTON_RELEASED_FRACTION * full
    assert 0.0 < check["peak_contact_force_n"] < check["force_limit_n"]
    assert not [e for e in cli_press["events"] if e["kind"] in ("failure", "recovery", "safe_stop")]


@pytest.mark.slow
def test_estimated_press_force_reaches_the_force_target_while_the_button_is_held(
    cli_press: dict,
) -> None:
    """Tolerance: at rest the admittance obeys ``K_a x = F_ext + F_target`` with
    ``|x| <= x_max``, so a settled press is within ``K_a x_max`` (1.2 N on the Panda) of its
    target; the law itself is checked too, and that without the correction the nominal
    alone would press outside that band (it is the force target that sets the force)."""
    plan, log, world = cli_press["plan"], cli_press["log"], cli_press["world"]
    st = _press(plan)
    ctrl = st["controller"]
    F_t = ctrl["force_target"][2]
    K_a, x_max = ctrl["admittance"]["stiffness"][2], ctrl["admittance"]["max_correction"][2]
    K_z = ctrl["stiffness"][2]
    assert ctrl["profile"] == "force_press" and F_t == 10.0 and ctrl["compliant_axes"][2]
    assert "z" in st["composition"]["owned"]["force"]  # admittance runs on z
    tol = K_a * x_max
    np.testing.assert_array_equal(world[:, 0], log["t_s"])  # one world sample per tick
    z_I = SE3.from_dict(st["anchor"]).rotation[:, 2]  # the press axis
    F_press = -(log["wrench"][:, :3] @ z_I)  # estimated force of the hand on the button
    x = log["admittance"][:, 2]
    full = _button(plan)["travel"]
    in_press = log["stage"] == st["index"]
    held = in_press & (world[:, 2] >= success.BUTTON_TRAVEL_FRACTION * full)
    t = log["t_s"]
    assert held[np.flatnonzero(in_press)[-1]]  # the press stage ends with the button down
    assert t[held].max() - t[held].min() > 1.0  # held down for over a second
    settled = held & (t >= t[in_press].max() - 0.3)  # the last 0.3 s of the hold
    assert settled.sum() >= 290
    assert np.abs(F_press[settled] - F_t).max() <= tol
    assert np.abs(x[settled]).max() < x_max  # the correction is not saturated
    assert F_press[settled].mean() == pytest.approx(F_t - K_a * x[settled].mean(), abs=0.1)
    assert F_press[settled].mean() - K_z * x[settled].mean() > F_t + tol  # nominal alone
    # the estimate (from joint torques) agrees with the world's true contact force
    assert world[settled, 3].mean() == pytest.approx(F_press[settled].mean(), abs=0.2)


# ---- a button the force target cannot press: the world says no ---------------------------------
@pytest.mark.slow
def test_a_spring_too_stiff_for_the_force_target_is_not_judged_pressed(
    plan: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Only the world's spring is stiffer; the plan (and so the controller) is unchanged."""
    aff = _button(plan)
    F_t = _press(plan)["controller"]["force_target"][2]
    assert STIFF_SPRING_NPM * aff["travel"] >= 10 * F_t
    real = run_module.world_scene

    def stiffer(p: Any, opts: RunOptions) -> dict[str, Any]:
        scene = copy.deepcopy(real(p, opts))
        for a in scene["objects"][0]["affordances"]:
            a["stiffness"] = STIFF_SPRING_NPM
        return scene

    monkeypatch.setattr(run_module, "world_scene", stiffer)
    s = run_plan_sim(plan, RunOptions(seed=0, verbose=False), echo=lambda _m: None)
    # the robot's guards are satisfied: the press ends on force_reached (estimated wrench)
    assert s["completed"] and [st["outcome"] for st in s["stages"]] == ["done"] * 3
    (check,) = s["world"]["checks"]
    assert not check["ok"] and not s["task_success"]
    assert check["travel_m"] < 0.5 * aff["travel"]  # F/k of a 10-20 N press: ~1 mm of 5
    assert check["final_travel_m"] <= success.BUTTON_RELEASED_FRACTION * aff["travel"]
