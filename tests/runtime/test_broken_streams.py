"""A broken joint-torque stream in the real simulation: dropped samples, then a safe stop.

The backend is the MuJoCo one; only what it reports is broken (``tau_ext`` becomes NaN,
as a failed sensor read would), the physics is untouched. One broken sample is dropped
(the wrench filter holds) and the stage carries on; a stream that stays broken for more
than ``WRENCH_LOST_TICKS`` ticks stops the stage safely, and no command is ever
non-finite or unbounded.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from costream_compiler.compiler import compile_task
from costream_plan.io import seal
from costream_runtime.backend import Command, RobotState
from costream_runtime.executor import WRENCH_LOST_TICKS, Executor
from costream_runtime.recorder import Recorder
from costream_runtime.robot_model import RobotModel
from costream_runtime.sim.mujoco_backend import MujocoBackend
from tests.conftest import EXAMPLES

pytestmark = pytest.mark.slow


class BrokenTorques:
    """A MuJoCo backend whose ``tau_ext`` reads NaN on ``[t_from, t_to)``."""

    def __init__(self, backend: MujocoBackend, t_from: float, t_to: float) -> None:
        self.inner, self.t_from, self.t_to = backend, t_from, t_to
        self.dt_s = backend.dt_s
        self.commands: list[np.ndarray] = []
        self.tcp: list[tuple[float, np.ndarray]] = []  # (t, true TCP position) per tick

    def read(self) -> RobotState:
        s = self.inner.read()
        if self.t_from <= s.t_s < self.t_to:
            s = s._replace(tau_ext=np.full(7, np.nan))
        return s

    def apply(self, cmd: Command) -> None:
        self.commands.append(np.array(cmd.tau_Nm))
        self.tcp.append((self.inner.read().t_s, self.inner.true_T_W_tcp().translation.copy()))
        self.inner.apply(cmd)


@pytest.fixture(scope="module")
def first_stage() -> dict[str, Any]:
    plan = compile_task(EXAMPLES / "drill_insertion" / "task.yaml")
    pd = plan.model_dump(mode="json")
    return seal(pd | {"stages": pd["stages"][:1]})  # pre_grasp: a free-space motion


def _run(plan: dict[str, Any], t_from: float, t_to: float):
    backend = BrokenTorques(MujocoBackend(plan.scene.model_dump(mode="json"), seed=0), t_from, t_to)
    rec = Recorder()
    ex = Executor(plan, backend, RobotModel.load(), rec)
    return ex.run(), backend, rec


def test_a_single_broken_sample_is_dropped(first_stage) -> None:
    res, _, rec = _run(first_stage, 0.5, 0.5005)  # exactly one tick
    assert res.completed and not res.safe_stopped
    assert np.isfinite(rec.buf[: rec.n]).all()  # the wrench log never saw the NaN


def test_a_lost_wrench_stream_stops_the_stage_safely(first_stage) -> None:
    t_from = 0.5
    res, backend, _ = _run(first_stage, t_from, 1e9)
    assert res.safe_stopped and not res.completed
    stop = next(e for e in res.events if e.kind == "safe_stop")
    assert stop.guard == "wrench_fallback"
    # it fires once the stream has been broken for WRENCH_LOST_TICKS ticks, not before
    assert t_from + WRENCH_LOST_TICKS * 1e-3 <= stop.t_s <= t_from + (WRENCH_LOST_TICKS + 3) * 1e-3
    taus = np.array(backend.commands)
    assert np.isfinite(taus).all()
    assert (np.abs(taus) <= np.array([87, 87, 87, 87, 12, 12, 12]) + 1e-9).all()
    # the safe stop holds the arm where it was (the whole 0.5 s hold, judged in the world)
    hold = np.array([p for t, p in backend.tcp if t >= stop.t_s])
    assert len(hold) >= 450
    # it was moving when the stream broke: it stops within 2 mm (1.3 mm measured) ...
    assert np.linalg.norm(hold - hold[0], axis=1).max() < 2e-3
    # ... and is at rest by the end of the hold (no sag: gravity is still compensated)
    assert np.linalg.norm(hold[-1] - hold[-100]) < 1e-4


class FastJoints(BrokenTorques):
    """Reports joint 4 moving at 3 rad/s (beyond the Panda's 2.175) from ``t_from`` on."""

    def read(self) -> RobotState:
        s = self.inner.read()
        if self.t_from <= s.t_s < self.t_to:
            dq = np.array(s.dq)
            dq[3] = 3.0
            s = s._replace(dq=dq)
        return s


def test_a_joint_speed_beyond_the_envelope_stops_the_stage(first_stage) -> None:
    """Whatever the plan says, a joint faster than the envelope's limit is a safe stop."""
    backend = FastJoints(
        MujocoBackend(first_stage.scene.model_dump(mode="json"), seed=0), 0.3, 0.31
    )
    res = Executor(first_stage, backend, RobotModel.load(), Recorder()).run()
    assert res.safe_stopped and not res.completed
    stop = next(e for e in res.events if e.kind == "safe_stop")
    assert stop.guard == "joint_velocity" and 0.3 <= stop.t_s <= 0.302
    assert stop.value == pytest.approx(3.0 / 2.175, rel=1e-6)
