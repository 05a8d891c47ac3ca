"""Small test-side helpers: damped-least-squares IK and a joint-space PD loop."""

from __future__ import annotations

import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.backend import Command
from costream_runtime.robot_model import RobotModel

Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
T_TCP_DOWN = SE3.from_pos_quat([0, 0, 0], [0, 1, 0, 0])  # tcp z pointing down (world -z)


def ik(model: RobotModel, T_W_target: SE3, q0: np.ndarray = Q_HOME, iters: int = 200) -> np.ndarray:
    """Joint angles that place the TCP at ``T_W_target`` (damped least squares)."""
    q = np.array(q0, dtype=float)
    for _ in range(iters):
        model.update(q, np.zeros(7))
        T = model.T_W_tcp
        err = np.concatenate(
            [
                T_W_target.translation - T.translation,
                T.rotation @ (T.inverse() @ T_W_target).log()[3:],
            ]
        )
        if np.linalg.norm(err) < 1e-10:
            break
        J = model.J_tcp
        q += J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), err)
        q = np.clip(q, model.q_min, model.q_max)
    return q


def pd_tau(model: RobotModel, q: np.ndarray, dq: np.ndarray, q_des: np.ndarray) -> np.ndarray:
    """Gravity-compensated joint PD torque (the model must be updated at ``q, dq``)."""
    kp = np.array([600, 600, 600, 600, 250, 150, 50.0])
    kd = 2 * np.sqrt(kp) * 0.8
    return model.gravity + kp * (q_des - q) - kd * dq


def hold(backend, model: RobotModel, q_des: np.ndarray, n: int, width: float, force: float):
    """Run ``n`` ticks of joint PD toward ``q_des`` with the given gripper command."""
    for _ in range(n):
        s = backend.read()
        model.update(s.q, s.dq)
        backend.apply(Command(pd_tau(model, s.q, s.dq, q_des), width, force))
