"""MuJoCo, Pinocchio and the calibration's DH table agree on every frame the runtime uses."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from costream_compiler.kinematics import calibrated_tcp_pose, dh_forward
from costream_compiler.profiles import load_calibration
from costream_plan.se3 import SE3
from costream_runtime.robot_model import RobotModel, panda_asset_path

N_CONFIGS = 25


@pytest.fixture(scope="module")
def mj():
    model = mujoco.MjModel.from_xml_path(str(panda_asset_path()))
    return model, mujoco.MjData(model)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


def random_configs(robot: RobotModel, n: int = N_CONFIGS) -> np.ndarray:
    rng = np.random.default_rng(7)
    return rng.uniform(robot.q_min, robot.q_max, size=(n, 7))


def mj_site(model, data, name: str) -> SE3:
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    return SE3(data.site_xmat[i].reshape(3, 3), data.site_xpos[i])


def assert_same_pose(A: SE3, B: SE3, tol: float = 1e-6) -> None:
    dt, dr = A.distance(B)
    assert dt <= tol and dr <= tol, (dt, dr, A, B)


def test_model_shape_and_limits(robot):
    assert robot.model.nq == 7
    np.testing.assert_allclose(robot.q_min[[3, 5]], [-3.0718, -0.0175])
    np.testing.assert_allclose(robot.q_max[[3, 5]], [-0.0698, 3.7525])


def test_frames_agree_mujoco_pinocchio_dh(mj, robot):
    model, data = mj
    cal = load_calibration("franka_panda")
    for q in random_configs(robot):
        data.qpos[:] = 0.0
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        robot.update(q, np.zeros(7))
        T_tcp_mj, T_flange_mj = mj_site(model, data, "tcp"), mj_site(model, data, "flange")
        assert_same_pose(robot.T_W_tcp, T_tcp_mj)
        assert_same_pose(robot.T_W_flange(), T_flange_mj)
        assert_same_pose(robot.frame_pose("gelsight_pad"), mj_site(model, data, "gelsight_pad"))
        # the compiler's kinematics come from the calibration: it must match the MJCF
        assert_same_pose(calibrated_tcp_pose(q, cal), T_tcp_mj)
        hw = cal.hardware
        T_dh = dh_forward(q, hw.dh_a_m, hw.dh_d_m, hw.dh_alpha_rad, hw.flange_d_m)
        assert_same_pose(T_dh, T_flange_mj)


def test_gelsight_site_agrees_with_open_fingers(mj):
    """Full (unreduced) Pinocchio model with the fingers open: the pad site still agrees."""
    model, data = mj
    full = pin.buildModelFromMJCF(str(panda_asset_path()))
    pdata = full.createData()
    fid = full.getFrameId("gelsight_pad")
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = np.concatenate([rng.uniform(-1.5, 1.5, 7), np.full(2, rng.uniform(0, 0.04))])
        q[3] = rng.uniform(-3.0, -0.1)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pin.framesForwardKinematics(full, pdata, q)
        oMf = pdata.oMf[fid]
        assert_same_pose(SE3(oMf.rotation, oMf.translation), mj_site(model, data, "gelsight_pad"))
        # The pad's z axis points toward the other finger (the grasped object).
        T_pad = mj_site(model, data, "gelsight_pad")
        T_tcp = mj_site(model, data, "tcp")
        to_tcp = T_tcp.translation - T_pad.translation
        assert np.dot(T_pad.rotation[:, 2], to_tcp) == pytest.approx(q[7], abs=1e-9)


def test_tcp_jacobian_agrees_with_mujoco_and_finite_differences(mj, robot):
    model, data = mj
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for q in random_configs(robot):
        data.qpos[:] = 0.0
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, jacr, site)
        robot.update(q, np.zeros(7))
        J = robot.J_tcp
        np.testing.assert_allclose(J, np.vstack([jacp[:, :7], jacr[:, :7]]), atol=1e-6)
    # Finite differences of the pose: J dq is the tcp twist in world axes.
    q = random_configs(robot, 1)[0]
    robot.update(q, np.zeros(7))
    T0, J0 = robot.T_W_tcp, robot.J_tcp.copy()
    h = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        robot.update(q + dq, np.zeros(7))
        T1 = robot.T_W_tcp
        v = (T1.translation - T0.translation) / h
        w = T0.rotation @ (T0.inverse() @ T1).log()[3:] / h
        np.testing.assert_allclose(np.concatenate([v, w]), J0[:, i], atol=1e-5)


def test_dynamics_agree_with_mujoco(mj, robot):
    model, data = mj
    M_mj = np.zeros((model.nv, model.nv))
    rng = np.random.default_rng(11)
    for q in random_configs(robot, 10):
        dq = rng.normal(0, 1.0, 7)
        data.qpos[:] = 0.0
        data.qvel[:] = 0.0
        data.qpos[:7], data.qvel[:7] = q, dq
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, M_mj)
        robot.update(q, dq)
        np.testing.assert_allclose(robot.M, M_mj[:7, :7], atol=1e-9)
        np.testing.assert_allclose(robot.nle, data.qfrc_bias[:7], atol=1e-9)
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(robot.gravity, data.qfrc_bias[:7], atol=1e-9)
    assert np.all(np.linalg.eigvalsh(robot.M) > 0)


def test_properties_are_read_only_and_require_update():
    fresh = RobotModel.load()
    with pytest.raises(RuntimeError, match="update"):
        _ = fresh.J_tcp
    fresh.update(np.zeros(7), np.zeros(7))
    for arr in (fresh.J_tcp, fresh.M, fresh.nle, fresh.gravity):
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(ValueError, match="Available frames"):
        fresh.frame_pose("nope")


def test_terms_of_one_update_are_not_overwritten_by_the_next() -> None:
    # the control tick keeps the arrays of raw_terms(); Pinocchio must hand out copies
    m = RobotModel.load()
    q0, q1 = np.zeros(7), np.full(7, 0.3)
    m.update(q0, np.zeros(7))
    before = [a.copy() for a in m.raw_terms()]
    held = m.raw_terms()
    m.update(q1, np.ones(7))
    for a, b in zip(held, before, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.allclose(m.raw_terms()[1], before[1])
