"""Issue #30, defect 1: libfranka's external-torque sign, mapped once.

libfranka (``include/franka/robot_state.h``) reports ``tau_ext_hat_filtered`` as "the error
between tau_J and the expected torques given by the robot model" and its wrench
``O_F_ext_hat_K`` with "forces applied by the robot to the environment positive, forces
applied by the environment on the robot negative". The runtime's ``tau_ext`` is ``J^T F``
with ``F`` the wrench the environment applies to the robot (the MuJoCo backend's). A push
on the TCP must read the same, sign included, through either backend.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from costream_runtime.backend import Command
from costream_runtime.franka.backend import robot_state_of
from costream_runtime.robot_model import RobotModel

#: the environment pushes the TCP: 12 N along +x, -8 N along z, 0.4 N m about y (world axes)
PUSH_W = np.array([12.0, 0.0, -8.0, 0.0, 0.4, 0.0])


def _estimate(model: RobotModel, tau_ext: np.ndarray) -> np.ndarray:
    """The executor's wrench estimate ``F = (J^T)^+ tau_ext`` (world axes, at the TCP)."""
    return np.linalg.lstsq(model.J_tcp.T, tau_ext, rcond=None)[0]


def _libfranka_state(model: RobotModel, q: np.ndarray, push_W: np.ndarray) -> SimpleNamespace:
    """What libfranka reports under ``push_W`` (the environment on the robot), by its header:
    ``O_F_ext_hat_K = -push_W`` and ``tau_ext_hat_filtered = J^T O_F_ext_hat_K``."""
    O_F_ext_hat_K = -push_W
    return SimpleNamespace(
        q=q.tolist(),
        dq=[0.0] * 7,
        tau_J=[0.0] * 7,
        tau_ext_hat_filtered=(model.J_tcp.T @ O_F_ext_hat_K).tolist(),
        O_F_ext_hat_K=O_F_ext_hat_K.tolist(),
    )


def _mujoco_push(plan, push_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The MuJoCo backend's ``(q, tau_ext)`` one tick into ``push_W`` applied at the TCP."""
    from costream_runtime.sim.mujoco_backend import MujocoBackend

    sim = MujocoBackend(plan.scene.model_dump(mode="json"), seed=0, torque_noise_std_Nm=0.0)
    try:
        m, d = sim.model, sim.data
        site = sim.info.robot.tcp_site_id
        body = int(m.site_bodyid[site])
        s = sim.read()
        model = RobotModel.load()
        model.update(s.q, s.dq)
        hold = Command(model.nle.copy(), float(s.gripper_width_m), 0.0)
        sim.apply(hold)
        s = sim.read()
        # the wrench at the TCP, moved to the body's centre of mass (xfrc_applied's point)
        f, tau = push_W[:3], push_W[3:]
        r = d.site_xpos[site] - d.xipos[body]
        d.xfrc_applied[body] = np.r_[f, tau + np.cross(r, f)]
        model.update(s.q, s.dq)
        sim.apply(Command(model.nle.copy(), float(s.gripper_width_m), 0.0))
        s = sim.read()
        return s.q, s.tau_ext
    finally:
        sim.close()


def test_a_push_reads_the_same_sign_included_on_the_franka_and_in_mujoco(fr3_plans):
    from costream_compiler.plan import load_verified_plan

    plan = load_verified_plan(fr3_plans["short"])
    q, tau_mj = _mujoco_push(plan, PUSH_W)
    model = RobotModel.load()
    model.update(q, np.zeros(7))
    F_mj = _estimate(model, tau_mj)
    assert F_mj == pytest.approx(PUSH_W, abs=0.05)  # MuJoCo: the push itself
    st = robot_state_of(_libfranka_state(model, q, PUSH_W), 0.0)
    F_robot = _estimate(model, st.tau_ext)
    assert F_robot == pytest.approx(F_mj, abs=0.05), (F_robot, F_mj)
    assert np.sign(F_robot[[0, 2]]).tolist() == [1.0, -1.0]
