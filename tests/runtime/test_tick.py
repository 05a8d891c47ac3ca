"""The compiled control tick against the Python reference tick, tick by tick.

Both are fed the same open-loop input sequence — joint states from the real Pinocchio model,
random external torques (so the wrench estimate and the admittance move), a tactile residual
that arrives, goes stale and drops out, a back-off with a reversed feed-forward, a
re-grounded anchor, an admittance reset, a non-finite torque — and must write the same
``out`` array (command, torque, guard inputs) on every tick.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from costream_plan.se3 import SE3, so3_exp
from costream_runtime import tick as tick_mod
from costream_runtime.composer import Stamped
from costream_runtime.controllers import TorqueSafety
from costream_runtime.robot_model import RobotModel
from tests.conftest import EXAMPLES
from tests.plan_builders import stage_dict, to_stage

# An install without a C compiler falls back to the Python tick; here that is a failure
# (test_the_compiled_tick_is_built) rather than a silent skip of the comparisons.


#: the Panda's torque limits, as the runtime's safety envelope gives them
LIMITS = {"joint_torque_nm": [87.0] * 4 + [12.0] * 3, "joint_torque_rate_nmps": 1000.0}


@pytest.fixture(scope="module")
def plan() -> dict[str, Any]:
    from costream_compiler.compiler import compile_task

    return compile_task(EXAMPLES / "drill_insertion" / "task.yaml")


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel.load()


def test_the_compiled_tick_is_built() -> None:
    # CI must run the compiled tick: an install without a C compiler would fall back silently
    assert tick_mod.compiled_available()
    from costream_runtime import _tick

    got = {k: tuple(v) for k, v in _tick.LAYOUT["out"].items()}
    assert got == tick_mod.OUT_INDEX


def _insert_stage(frame: str, residual_fallback: str, **edit: Any) -> Any:
    """The compiled insert stage, admittance on x y z rx ry with a 4 N target along z."""
    stage = stage_dict("insert")
    stage["composition"]["frame"] = frame
    stage["composition"]["fallback"]["residual"] = residual_fallback
    stage["controller"]["force_target"] = [0.0, 0.0, 4.0, 0.0, 0.0, 0.0]
    stage["controller"]["compliant_axes"] = [True, True, True, True, True, False]
    stage["composition"]["owned"]["force"] = ["x", "y", "z", "rx", "ry"]
    for path, value in edit.items():
        node = stage
        *head, last = path.split("__")
        for k in head:
            node = node[k]
        node[last] = value
    return to_stage(stage)


def _pair(stage, model, limits):
    ticks = []
    for kind in ("python", "compiled"):
        safety = TorqueSafety(limits, 0.001)
        safety.last_user = np.linspace(-2.0, 2.0, 7)
        F_filt = np.array([0.5, -0.2, 1.0, 0.01, 0.0, -0.02])
        t = tick_mod.make_tick(
            stage, safety, F_filt, 0.001, q_limits=(model.q_min, model.q_max), kind=kind
        )
        t.begin(model.T_W_tcp.rotation)
        ticks.append(t)
    return ticks


@pytest.mark.parametrize(
    ("frame", "residual_fallback"), [("task", "zero"), ("tool", "hold_last"), ("world", "zero")]
)
def test_compiled_tick_matches_the_reference_every_tick(
    plan, model, frame: str, residual_fallback: str
) -> None:
    rng = np.random.default_rng(7)
    stage = _insert_stage(frame, residual_fallback)
    T_W_I = stage.anchor.to_se3()
    q0 = np.array([0.05, -0.3, 0.02, -2.2, 0.01, 1.9, 0.8])
    model.update(q0, np.zeros(7))
    R_W_F = {"task": T_W_I.rotation, "tool": model.T_W_tcp.rotation, "world": np.eye(3)}[frame]
    ref, fast = _pair(stage, model, LIMITS)
    np.testing.assert_allclose(fast.R_W_F, R_W_F)
    duration = ref.composer.duration_s
    anchor = Stamped(T_W_I, 0.0)
    residual: Stamped | None = None
    t_motion, checked = 0.0, 0
    for k in range(1500):
        now = k * 0.001
        q = q0 + 0.02 * np.sin(0.003 * k + np.arange(7))
        dq = 0.05 * rng.normal(size=7)
        tau_ext = rng.normal(scale=[3, 3, 3, 2, 1, 1, 0.5])
        if k == 1100:  # a broken torque sample: dropped, the wrench filter holds
            tau_ext = np.full(7, np.nan)
        model.update(q, dq)
        for t in (ref, fast):
            assert t.sense(model.J_tcp, tau_ext) == (k != 1100)
        if k == 0:
            for t in (ref, fast):
                t.tare()
        if k % 40 == 0 and k < 900:  # a 25 Hz residual; one frame lost, then a dropout
            value = (
                None
                if k == 280
                else SE3(so3_exp(rng.normal(scale=0.08, size=3)), rng.normal(scale=0.01, size=3))
            )
            residual = Stamped(value, now)
        backing = 600 <= k < 700
        if k == 750:  # a re-grounded anchor
            T_W_I = SE3(
                so3_exp([0.0, 0.01, 0.0]), T_W_I.translation + np.array([0.002, -0.001, 0.0])
            )
            R_new = T_W_I.rotation if frame == "task" else R_W_F
            for t in (ref, fast):
                t.set_anchor(T_W_I, R_new)
            anchor = Stamped(T_W_I, now)
        if k == 800:
            for t in (ref, fast):
                t.reset_admittance()
        if k == 1000:  # a broken torque computation: both hold the last safe command
            model._nle = np.full(7, np.nan)
        if k == 1200:  # the fingers close: the tracking integral holds from here on
            held = ref.integral.copy()
            for t in (ref, fast):
                t.hold_integral()
        for t in (ref, fast):
            t.step(model, q, dq, t_motion, now, anchor, residual, backing)
        np.testing.assert_allclose(fast.out, ref.out, rtol=1e-9, atol=1e-9, err_msg=f"tick {k}")
        assert fast.safe_stop == ref.safe_stop
        checked += 1
        t_motion = t_motion - 0.001 if backing else min(t_motion + 0.001, duration + 0.2)
    for t in (ref, fast):
        t.finish()
    np.testing.assert_allclose(fast.F_filt, ref.F_filt, atol=1e-12)
    np.testing.assert_allclose(fast.safety.last_user, ref.safety.last_user, atol=1e-9)
    assert checked == 1500
    # the sequence did exercise what it claims to
    assert np.abs(ref.adm).max() > 0.0
    assert np.abs(held).max() > 0.0  # it had integrated, and held from tick 1200
    np.testing.assert_array_equal(ref.integral, held)
    np.testing.assert_allclose(fast.integral, held, rtol=0, atol=1e-12)
    assert math.isfinite(float(ref.tau.sum()))


def test_anchor_safe_stop_fallback_is_the_same(plan, model) -> None:
    stage = _insert_stage(
        "task",
        "zero",
        composition__fallback__anchor="safe_stop",
        composition__staleness_s__anchor=0.05,
        controller__mode="impedance",  # no admittance: the command is the composer's
    )
    T_W_I = stage.anchor.to_se3()
    q = np.array([0.05, -0.3, 0.02, -2.2, 0.01, 1.9, 0.8])
    model.update(q, np.zeros(7))
    ref, fast = _pair(stage, model, LIMITS)
    anchor = Stamped(T_W_I, 0.0)
    for k in range(120):
        now = k * 0.001
        for t in (ref, fast):
            t.sense(model.J_tcp, np.zeros(7))
            t.step(model, q, np.zeros(7), now, now, anchor, None, False)
        np.testing.assert_allclose(fast.out, ref.out, rtol=1e-9, atol=1e-9)
        assert fast.safe_stop == ref.safe_stop == (now > 0.05)
    # the held command is the one composed while the anchor was still valid (t = 0.05 s)
    held = ref.composer.last_cmd
    np.testing.assert_allclose(fast.T_cmd().translation, held.translation, atol=1e-12)
    at_stale = T_W_I @ ref.composer.nominal_I(0.05)
    np.testing.assert_allclose(held.translation, at_stale.translation, atol=1e-4)


def test_unknown_tick_kind_lists_the_choices(plan, model) -> None:
    stage = plan.stages[0]
    safety = TorqueSafety(LIMITS, 0.001)
    with pytest.raises(ValueError, match="'compiled', 'python'"):
        tick_mod.make_tick(stage, safety, np.zeros(6), 0.001, kind="fortran")


def test_kernel_refuses_misuse() -> None:
    from costream_runtime import _tick

    sizes = {k: sum(n for _, n in v.values()) for k, v in _tick.LAYOUT.items()}
    P, S, O = (np.zeros(sizes[k]) for k in ("params", "state", "out"))
    k = _tick.Kernel(P, S, O)
    with pytest.raises(RuntimeError, match="already initialised"):
        k.__init__(P, S, O)
    with pytest.raises(RuntimeError, match="before set_trajectory"):
        k.step(*([np.zeros(7)] * 7), 0.0, 0.0, 0, False)
    with pytest.raises(ValueError, match="params: expected a writable float64 array"):
        _tick.Kernel(np.zeros(3), S, O)
    with pytest.raises(ValueError, match="pos: expected 3 float64"):
        k.set_trajectory(*([np.zeros(1)] * 3), *([np.zeros(0)] * 6))
    k2 = _tick.Kernel(np.zeros(sizes["params"]), np.zeros(sizes["state"]), np.zeros(sizes["out"]))
    k2.set_trajectory(np.zeros(1), np.zeros(3), np.array([1.0, 0, 0, 0]), *([np.zeros(0)] * 6))
    with pytest.raises(ValueError, match="q: expected 7 float64"):
        k2.step(np.zeros(6), *([np.zeros(7)] * 6), 0.0, 0.0, 0, False)
