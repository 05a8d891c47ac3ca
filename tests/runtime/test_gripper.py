"""The Franka Hand's move / grasp semantics and its physical limits in the MuJoCo backend."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime import gripper as hand
from costream_runtime.backend import Command
from costream_runtime.robot_model import RobotModel
from costream_runtime.sim.franka_hand import GRASP_FORCE_RATE_N_PER_S
from costream_runtime.sim.mujoco_backend import MujocoBackend

from .panda_sim_utils import pd_tau
from .test_mujoco_backend import grasp_scene


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.load()


def test_goals_are_clipped_to_the_hands_limits():
    g = hand.grasp(0.2, 5.0, 500.0)
    assert (g.width_m, g.speed_mps, g.force_n) == (0.08, hand.MAX_SPEED_MPS, 70.0)
    assert hand.move(-1.0, 0.01) == hand.GripperGoal("move", 0.0, 0.01)
    with pytest.raises(ValueError, match="speed"):
        hand.move(0.04, 0.0)
    with pytest.raises(ValueError, match="force"):
        hand.grasp(0.04, 0.05, -1.0)
    g = hand.grasp(0.008, 0.05, 60, 0.001, 0.002)
    assert g.grasped(0.0075) and g.grasped(0.0099) and not g.grasped(0.0069)
    assert not hand.move(0.008, 0.05).grasped(0.008)


def test_expected_grasp_width_from_the_believed_geometry():
    down = {"pos": [0, 0, 0.02], "quat_wxyz": [0, 1, 0, 0]}
    cyl = {"geometry": {"type": "cylinder", "radius": 0.004, "height": 0.07}}
    assert hand.expected_grasp_width(cyl, down) == pytest.approx(0.008)
    box = {"geometry": {"type": "box", "size": [0.03, 0.02, 0.05]}}
    assert hand.expected_grasp_width(box, down) == pytest.approx(0.02)  # closing along y
    yawed = SE3.from_pos_quat([0, 0, 0], [0, 1, 0, 0]) @ SE3.from_rpy_deg([0, 0, 0], [0, 0, 90])
    assert hand.expected_grasp_width(box, yawed.as_dict()) == pytest.approx(0.03)
    mesh = {"geometry": {"type": "mesh", "file": "x.stl"}}
    assert hand.expected_grasp_width(mesh, down) is None
    unknown = hand.grasp_goal_for(mesh, down, 0.05, 60)
    assert unknown.grasped(0.0) and unknown.grasped(0.08)


def test_closing_axis_matches_the_mujoco_model(robot):
    scene, _ = grasp_scene(robot)
    b = MujocoBackend(scene)
    m, d = b.model, b.data
    pads = [
        d.geom_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)]
        for n in ("panda_leftfinger_pad", "panda_rightfinger_pad")
    ]
    axis_W = (pads[1] - pads[0]) / np.linalg.norm(pads[1] - pads[0])
    axis_tcp = b.true_T_W_tcp().rotation.T @ axis_W
    assert abs(axis_tcp @ hand.CLOSING_AXIS_TCP) == pytest.approx(1.0, abs=1e-6)


def close_on_bit(robot, goal: hand.GripperGoal, n: int = 1400):
    scene, q = grasp_scene(robot)
    b = MujocoBackend(scene, seed=1)
    widths, z = [], []
    for k in range(n):
        s = b.read()
        robot.update(s.q, s.dq)
        g = hand.move(0.08, 0.1) if k < 50 else goal
        b.apply(Command(pd_tau(robot, s.q, s.dq, q), 0.08, 0.0, g))
        widths.append(s.gripper_width_m)
        z.append(b.true_object_pose("drill_bit").translation[2])
    return b, q, np.array(widths), np.array(z)


def test_grasp_closes_at_the_hands_speed_without_overshoot(robot):
    # asked for 5 m/s: the hand's limit (0.1 m/s) applies
    b, q, w, z = close_on_bit(robot, hand.grasp(0.008, 5.0, 60.0))
    speed = -np.diff(w) / b.dt_s
    assert speed.max() == pytest.approx(hand.MAX_SPEED_MPS, rel=0.02)
    assert 0.6 < (w[50] - 0.008) / hand.MAX_SPEED_MPS < 0.8  # 72 mm of travel took ~0.72 s
    s = b.read()
    assert s.gripper_is_grasped and s.gripper_force_n == pytest.approx(60.0, rel=0.02)
    assert w[-1] - w.min() < 2e-4  # fingers did not drive into the bit and bounce back
    assert np.abs(z - z[0]).max() < 1e-4  # the bit was not kicked in the grasp
    assert b.object_in_contact_with_fingers("drill_bit")
    # a release starts at once (no wound-up servo reference) at the move's speed
    w_rel = []
    for _ in range(100):
        s = b.read()
        robot.update(s.q, s.dq)
        b.apply(Command(pd_tau(robot, s.q, s.dq, q), 0.08, 0.0, hand.move(0.08, 0.05)))
        w_rel.append(s.gripper_width_m)
    assert w_rel[20] > w[-1] + 2e-4
    assert np.diff(w_rel).max() / b.dt_s <= 0.05 * 1.02
    assert not b.read().gripper_is_grasped


def test_grasp_on_nothing_is_not_grasped_and_force_is_capped(robot):
    scene, q = grasp_scene(robot)
    scene["objects"] = []
    b = MujocoBackend(scene, seed=1)
    for _ in range(1000):
        s = b.read()
        robot.update(s.q, s.dq)
        b.apply(Command(pd_tau(robot, s.q, s.dq, q), 0.0, 0.0, hand.grasp(0.008, 0.1, 70.0)))
    s = b.read()
    assert s.gripper_width_m < 1e-3 and not s.gripper_is_grasped
    assert b.model.actuator_forcerange[b.info.robot.gripper_actuator_id][1] <= 70.0


def test_a_grasps_squeeze_builds_up_once_the_fingers_are_blocked(robot):
    """The force limit closes at the moving force and rises at the hand's rate after the
    fingers stop on the part; the grasp is reported only once the squeeze is applied."""
    scene, q = grasp_scene(robot)
    b = MujocoBackend(scene, seed=1, default_gripper_force_n=20.0)
    limit, grasped, speed = [], [], []
    gid = b.info.robot.gripper_actuator_id
    for k in range(1400):
        s = b.read()
        robot.update(s.q, s.dq)
        g = hand.move(0.08, 0.1) if k < 50 else hand.grasp(0.008, 0.1, 60.0)
        b.apply(Command(pd_tau(robot, s.q, s.dq, q), 0.08, 0.0, g))
        limit.append(float(b.model.actuator_forcerange[gid][1]))
        grasped.append(s.gripper_is_grasped)
        speed.append(abs(b._width_rate()))
    limit, speed = np.array(limit), np.array(speed)
    closing = np.flatnonzero(speed[50:] > 0.05) + 50
    assert limit[closing].max() <= 20.0 + GRASP_FORCE_RATE_N_PER_S * b.dt_s  # moving force
    first_full = int(np.argmax(limit >= 60.0))
    rise_s = (first_full - closing[-1]) * b.dt_s
    expected_s = (60.0 - 20.0) / GRASP_FORCE_RATE_N_PER_S
    assert expected_s <= rise_s <= expected_s + 0.05
    first_grasped = grasped.index(True)
    assert first_grasped >= first_full  # libfranka's grasp returns once the force is applied
    assert b.read().gripper_force_n == pytest.approx(60.0, rel=0.02)
