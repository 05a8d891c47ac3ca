"""The MuJoCo backend: friction grasp, external-torque estimate, determinism, ground truth."""

from __future__ import annotations

import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime.backend import Backend, Command
from costream_runtime.robot_model import RobotModel
from costream_runtime.sim.mujoco_backend import MujocoBackend
from costream_runtime.sim.world_builder import SceneError

from .panda_sim_utils import T_TCP_DOWN, hold, ik

BIT_POS = np.array([0.5, 0.0, 0.04])
T_BIT_TCP = SE3.from_pos_quat([0, 0, 0.02], [0, 1, 0, 0])


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


def bit(pose: SE3) -> dict:
    return {
        "id": "drill_bit",
        "class": "drill_bit",
        "fixed": False,
        "pose": pose.as_dict(),
        "geometry": {"type": "cylinder", "radius": 0.004, "height": 0.08},
        "mass": 0.03,
        "affordances": [
            {"id": "tip", "type": "tip", "pose": {"pos": [0, 0, -0.04], "quat_wxyz": [1, 0, 0, 0]}}
        ],
        "grasps": [{"id": "shank", "pose": T_BIT_TCP.as_dict()}],
    }


def grasp_scene(
    robot: RobotModel, held: bool = False, pos: np.ndarray = BIT_POS
) -> tuple[dict, np.ndarray]:
    T_W_tcp = SE3.from_translation(pos) @ T_BIT_TCP
    q = ik(robot, T_W_tcp)
    scene = {
        "objects": [bit(SE3.from_translation(pos))],
        "robot": {
            "q": q.tolist(),
            "gripper_width": 0.008 if held else 0.08,
            "held_object": "drill_bit" if held else None,
        },
    }
    return scene, q


def slip(backend: MujocoBackend, T_tcp_obj0: SE3) -> tuple[float, float]:
    T = backend.true_T_W_tcp().inverse() @ backend.true_object_pose("drill_bit")
    return T_tcp_obj0.distance(T)


def test_is_a_backend(robot):
    scene, _ = grasp_scene(robot)
    b = MujocoBackend(scene)
    assert isinstance(b, Backend)
    assert b.dt_s == 0.001
    s = b.read()
    assert s.t_s == 0.0 and s.q.shape == (7,) and s.gripper_width_m == pytest.approx(0.08)
    b.apply(Command(np.zeros(7), 0.08, 0.0))
    assert b.read().t_s == pytest.approx(0.001)


def test_friction_grasp_lifts_drill_bit_10cm(robot):
    scene, q_grasp = grasp_scene(robot)
    b = MujocoBackend(scene, seed=1)
    hold(b, robot, q_grasp, 200, 0.08, 20.0)
    assert not any(b.fingers_in_contact("drill_bit"))
    # close with the 70 N class force; the hand closes at most 0.1 m/s (72 mm: 0.72 s)
    hold(b, robot, q_grasp, 900, 0.0, 70.0)
    s = b.read()
    assert b.object_in_contact_with_fingers("drill_bit")
    assert s.gripper_width_m == pytest.approx(0.008, abs=2e-4)
    assert s.gripper_force_n == pytest.approx(70.0, rel=0.05)
    T_tcp_obj0 = b.true_T_W_tcp().inverse() @ b.true_object_pose("drill_bit")
    z0 = b.true_object_pose("drill_bit").translation[2]
    q_up = ik(robot, SE3.from_translation([0, 0, 0.10]) @ b.true_T_W_tcp(), q_grasp)
    for k in range(800):
        s_k = min(1.0, k / 600)
        hold(b, robot, q_grasp + (3 * s_k**2 - 2 * s_k**3) * (q_up - q_grasp), 1, 0.0, 70.0)
    hold(b, robot, q_up, 300, 0.0, 70.0)
    assert b.true_object_pose("drill_bit").translation[2] - z0 == pytest.approx(0.10, abs=2e-3)
    dt_m, dr_rad = slip(b, T_tcp_obj0)
    assert dt_m < 1e-3 and dr_rad < np.deg2rad(1.0)
    assert b.object_in_contact_with_fingers("drill_bit")


def test_held_object_starts_in_grasp_and_wrench_rotates_it(robot):
    scene, q = grasp_scene(robot, held=True)
    b = MujocoBackend(scene, torque_noise_std_Nm=0.0)
    expected = b.true_T_W_tcp() @ T_BIT_TCP.inverse()
    assert b.true_object_pose("drill_bit").allclose(expected, 1e-9)
    hold(b, robot, q, 300, 0.0, 70.0)
    assert b.object_in_contact_with_fingers("drill_bit")
    T_pad_obj0 = b.true_T_pad_object("drill_bit")
    # Pad z points at the object's axis; the bit's centre is one radius in front of the pad.
    assert T_pad_obj0.translation[2] == pytest.approx(0.004, abs=3e-4)
    b.apply_object_wrench("drill_bit", [0, 0, 0, 0, 1.0, 0], duration_s=0.05)  # 1 Nm about y
    hold(b, robot, q, 400, 0.0, 70.0)
    _, dr = T_pad_obj0.distance(b.true_T_pad_object("drill_bit"))
    assert np.deg2rad(0.05) < dr < np.deg2rad(5.0)  # turned in the grasp, still held
    assert b.object_in_contact_with_fingers("drill_bit")
    assert not b._wrenches  # expired
    assert not b.data.xfrc_applied.any()


def test_turn_in_hand_rotates_the_held_part_about_the_pad_normal_and_it_stays_held(robot):
    scene, q = grasp_scene(robot, held=True, pos=BIT_POS + np.array([0.0, 0.0, 0.05]))
    b = MujocoBackend(scene, torque_noise_std_Nm=0.0)
    hold(b, robot, q, 300, 0.0, 70.0)
    T_pad_obj0 = b.true_T_pad_object("drill_bit")
    T_W_pad = b.true_object_pose("drill_bit") @ T_pad_obj0.inverse()
    for _ in range(100):  # 10 deg in steps of 0.1 deg, a ramp like the perturbation's
        b.turn_object_in_hand(
            "drill_bit", T_W_pad.rotation[:, 2], T_W_pad.translation, np.deg2rad(0.1)
        )
        hold(b, robot, q, 1, 0.0, 70.0)
    T_pad_obj = b.true_T_pad_object("drill_bit")
    dR = T_pad_obj.rotation @ T_pad_obj0.rotation.T
    angle = np.arccos(np.clip((np.trace(dR) - 1.0) / 2.0, -1.0, 1.0))
    assert angle == pytest.approx(np.deg2rad(10.0), abs=np.deg2rad(0.5))
    axis = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    assert abs(axis[2]) / np.linalg.norm(axis) > 0.99  # about the pad normal
    hold(b, robot, q, 300, 0.0, 70.0)  # let go of nothing: friction keeps the new angle
    assert b.object_in_contact_with_fingers("drill_bit")
    _, dr = T_pad_obj.distance(b.true_T_pad_object("drill_bit"))
    assert dr < np.deg2rad(1.0)
    assert not b.unstable()
    with pytest.raises(KeyError, match="drill_bit"):
        b.turn_object_in_hand("nothing", [0, 0, 1], [0, 0, 0], 0.1)


def test_the_perturbation_turns_only_a_held_part_touching_nothing_else(robot):
    from types import SimpleNamespace

    from costream_runtime.run import RunOptions, _SimHooks

    opts = RunOptions(perturb="rotate:10deg@insert+0.0s", verbose=False)
    stage = SimpleNamespace(name="insert", index=0, held_object=SimpleNamespace(id="drill_bit"))
    in_air = BIT_POS + np.array([0.0, 0.0, 0.05])
    # held in the air / held standing on the table / lying on the table under the open hand
    for held, pos, turns in ((True, in_air, True), (True, BIT_POS, False), (False, BIT_POS, False)):
        scene, q = grasp_scene(robot, held=held, pos=pos)
        b = MujocoBackend(scene, torque_noise_std_Nm=0.0)
        width = 0.0 if held else 0.08
        hold(b, robot, q, 300, width, 70.0)
        hooks = _SimHooks(b, None, opts, echo=lambda _m: None)
        T0 = b.true_object_pose("drill_bit")
        for i in range(200):  # 0.2 s of the 20 deg/s ramp: 4 deg
            hooks.on_tick(stage, i * 0.001, i * 0.001)
            hold(b, robot, q, 1, width, 70.0)
        _, dr = T0.distance(b.true_object_pose("drill_bit"))
        if turns:
            assert hooks.turned_rad == pytest.approx(np.deg2rad(3.98), abs=np.deg2rad(0.05))
            assert dr > np.deg2rad(3.0) and not hooks.paused_s
        else:
            assert hooks.turned_rad == 0.0 and dr < np.deg2rad(0.1)
            assert hooks.done if not held else hooks.paused_s == pytest.approx(0.2)
    assert b.object_touches_besides_fingers("drill_bit") == ["world"]


def press_scene(robot: RobotModel) -> tuple[dict, np.ndarray, SE3]:
    T_W_tcp = SE3.from_translation([0.5, 0.0, 0.1 + 0.009 + 0.003]) @ T_TCP_DOWN
    q = ik(robot, T_W_tcp)
    table = {
        "id": "table",
        "fixed": True,
        "pose": {"pos": [0.5, 0.0, 0.05], "quat_wxyz": [1, 0, 0, 0]},
        "geometry": {"type": "box", "size": [0.3, 0.3, 0.1]},
        "mass": 20.0,
        "affordances": [
            {
                "id": "top",
                "type": "surface",
                "pose": {"pos": [0, 0, 0.05], "quat_wxyz": [1, 0, 0, 0]},
            }
        ],
    }
    return {"objects": [table], "robot": {"q": q.tolist(), "gripper_width": 0.0}}, q, T_W_tcp


def impedance(b: MujocoBackend, robot: RobotModel, T_des: SE3, push_n: float, n: int):
    K = np.array([1000, 1000, 0, 100, 100, 100.0])
    D = 2 * np.sqrt(K) + np.array([0, 0, 20.0, 0, 0, 0])
    for _ in range(n):
        s = b.read()
        robot.update(s.q, s.dq)
        T, J = robot.T_W_tcp, robot.J_tcp
        e = np.concatenate(
            [T_des.translation - T.translation, T.rotation @ (T.inverse() @ T_des).log()[3:]]
        )
        F = K * e - D * (J @ s.dq) + np.array([0, 0, -push_n, 0, 0, 0])
        b.apply(Command(robot.gravity + J.T @ F - 1.0 * s.dq, 0.0, 20.0))
    return b.read()


def contact_force_on_robot(b: MujocoBackend) -> np.ndarray:
    """Ground truth for the test only: the world's contact force on the robot, world axes."""
    m, d = b.model, b.data
    root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "panda_link0")
    f6, total = np.zeros(6), np.zeros(3)
    for i in range(d.ncon):
        c = d.contact[i]
        mujoco.mj_contactForce(m, d, i, f6)
        f_W = c.frame.reshape(3, 3).T @ f6[:3]  # force on geom2
        if m.body_rootid[m.geom_bodyid[c.geom2]] == root:
            total += f_W
        elif m.body_rootid[m.geom_bodyid[c.geom1]] == root:
            total -= f_W
    return total


def test_tau_ext_reflects_pressing_force_and_is_zero_in_free_motion(robot):
    scene, _, T_des = press_scene(robot)
    b = MujocoBackend(scene, torque_noise_std_Nm=0.0)
    s = impedance(b, robot, T_des, 0.0, 300)
    assert np.abs(s.tau_ext).max() < 1e-6  # free (no contact yet)
    for push_n in (10.0, 25.0):
        s = impedance(b, robot, T_des, push_n, 600)
        robot.update(s.q, s.dq)
        F_est = np.linalg.pinv(robot.J_tcp.T) @ s.tau_ext
        truth = contact_force_on_robot(b)
        assert F_est[2] == pytest.approx(push_n, rel=0.1)
        assert truth[2] == pytest.approx(push_n, rel=0.1)
        np.testing.assert_allclose(F_est[:3], truth, atol=0.1 * push_n)
        np.testing.assert_allclose(s.tau_J, b.data.ctrl[:7], atol=1e-9)


def test_free_motion_tau_ext_is_noise_only(robot):
    _, q = grasp_scene(robot)
    scene = {"objects": [], "robot": {"q": q.tolist(), "gripper_width": 0.08}}
    b = MujocoBackend(scene, seed=5, torque_noise_std_Nm=0.05)
    exts = []
    for k in range(300):
        q_des = q + 0.3 * np.sin(2 * np.pi * k / 300) * np.array([1, 0, 1, 0, 1, 0, 1.0])
        hold(b, robot, q_des, 1, 0.08, 20.0)
        exts.append(b.read().tau_ext)
    exts = np.array(exts)
    assert np.abs(exts.mean(axis=0)).max() < 0.02
    assert exts.std(axis=0) == pytest.approx(np.full(7, 0.05), rel=0.25)


def test_joint_friction_slows_the_arm_but_is_no_external_torque(robot):
    """The torque sensors are on the link side (as the Franka's): Coulomb friction in the
    joints (0.4 N m each, an evaluation trial's) holds the arm back, and tau_J carries it,
    but tau_ext stays zero in free motion; pressing still reads the contact."""
    _, q = grasp_scene(robot)
    scene = {"objects": [], "robot": {"q": q.tolist(), "gripper_width": 0.08}}
    b = MujocoBackend(scene, seed=5, torque_noise_std_Nm=0.0)
    b.model.dof_frictionloss[b.info.robot.arm_dofadr] = 0.4
    fric = []
    for k in range(300):
        q_des = q + 0.3 * np.sin(2 * np.pi * k / 300) * np.array([1, 0, 1, 0, 1, 0, 1.0])
        hold(b, robot, q_des, 1, 0.08, 20.0)
        s = b.read()
        assert np.abs(s.tau_ext).max() < 1e-6, s.tau_ext
        fric.append(s.tau_J - b.data.ctrl[:7])  # what the link got less what the motor gave
    assert np.abs(np.array(fric)).max() == pytest.approx(0.4, abs=1e-6)  # friction is there
    scene, _, T_des = press_scene(robot)
    b = MujocoBackend(scene, torque_noise_std_Nm=0.0)
    b.model.dof_frictionloss[b.info.robot.arm_dofadr] = 0.4
    s = impedance(b, robot, T_des, 20.0, 600)
    robot.update(s.q, s.dq)
    F_est = np.linalg.pinv(robot.J_tcp.T) @ s.tau_ext
    np.testing.assert_allclose(F_est[:3], contact_force_on_robot(b), atol=1.0)


def test_same_seed_same_trajectory(robot):
    scene, _ = grasp_scene(robot)

    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        b = MujocoBackend(scene, seed=seed)
        for k in range(300):
            s = b.read()
            robot.update(s.q, s.dq)
            b.apply(Command(robot.gravity + 2.0 * s.tau_ext + 0.5 * np.sin(k / 20), 0.0, 70.0))
        s = b.read()
        return np.concatenate([s.q, s.dq, s.tau_ext]), b.data.qpos.copy()

    a1, p1 = run(3)
    a2, p2 = run(3)
    a3, _ = run(4)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(p1, p2)
    assert not np.array_equal(a1, a3)


def test_commands_are_clamped_and_validated(robot):
    scene, _ = grasp_scene(robot)
    b = MujocoBackend(scene, torque_noise_std_Nm=0.0)
    b.apply(Command(np.array([500.0, -500, 0, 0, 100, -100, 0]), 0.5, 500.0))
    np.testing.assert_allclose(b.read().tau_J, [87, -87, 0, 0, 12, -12, 0])
    assert b.data.ctrl[b.info.robot.gripper_actuator_id] == pytest.approx(0.08)
    np.testing.assert_allclose(
        b.model.actuator_forcerange[b.info.robot.gripper_actuator_id], [-70, 70]
    )
    with pytest.raises(ValueError, match="finite"):
        b.apply(Command(np.full(7, np.nan), 0.0, 0.0))
    with pytest.raises(KeyError, match="objects"):
        b.true_object_pose("nope")
    bad = {"objects": [], "robot": {"q": [0.0] * 6}}
    with pytest.raises(SceneError, match=r"robot\.q"):
        MujocoBackend(bad)


def test_render_offscreen_egl():
    """Rendering runs in a fresh process: MUJOCO_GL is read when mujoco is imported."""
    code = (
        "from costream_runtime.sim.mujoco_backend import MujocoBackend\n"
        "b = MujocoBackend({'objects': [], 'robot': {}})\n"
        "img = b.render('side', 160, 120)\n"
        "b.close()\n"
        "print(img.shape, float(img.std()) > 5.0)\n"
    )
    env = {**os.environ, "MUJOCO_GL": "egl"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("(120, 160, 3) True")


def test_a_diverged_integration_counts_as_unstable(robot):
    """A body flung faster than anything in the cell moves (an integration that diverged
    without MuJoCo's bad-acceleration reset) marks the run unstable: not evidence."""
    scene, _ = grasp_scene(robot)
    b = MujocoBackend(scene, torque_noise_std_Nm=0.0)
    for _ in range(20):  # unpowered: the arm sags, slowly in 20 ms
        b.apply(Command(np.zeros(7), 0.08, 0.0))
    assert not b.unstable()
    dof = b.model.jnt_dofadr[b.model.body_jntadr[b.info.object_body_id["drill_bit"]]]
    b.data.qvel[dof : dof + 3] = [0.0, 0.0, 150.0]  # m/s
    b.apply(Command(np.zeros(7), 0.08, 0.0))
    assert b.unstable()
