"""Speed of the simulated Panda: ``mj_step`` idle and while grasping, and ``RobotModel.update``.

Run: ``python benchmarks/bench_sim_step.py``. Prints medians over repeated blocks (µs per
call) and the ratios against the idle step measured in the same run; ends with one
``RESULT`` line.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from costream_plan.se3 import SE3
from costream_runtime.backend import Command
from costream_runtime.robot_model import RobotModel
from costream_runtime.sim.mujoco_backend import MujocoBackend

BLOCKS, STEPS = 7, 500
T_BIT_TCP = SE3.from_pos_quat([0, 0, 0.02], [0, 1, 0, 0])


def ik(model: RobotModel, T_target: SE3, q: np.ndarray) -> np.ndarray:
    q = q.copy()
    for _ in range(100):
        model.update(q, np.zeros(7))
        T = model.T_W_tcp
        err = np.concatenate(
            [T_target.translation - T.translation, T.rotation @ (T.inverse() @ T_target).log()[3:]]
        )
        J = model.J_tcp
        q += J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), err)
    return q


def scene(q: np.ndarray, held: bool) -> dict:
    bit = {
        "id": "drill_bit",
        "fixed": False,
        "pose": {"pos": [0.5, 0.0, 0.04], "quat_wxyz": [1, 0, 0, 0]},
        "geometry": {"type": "cylinder", "radius": 0.004, "height": 0.08},
        "mass": 0.03,
        "grasps": [{"id": "shank", "pose": T_BIT_TCP.as_dict()}],
    }
    robot = {"q": q.tolist(), "gripper_width": 0.008 if held else 0.08}
    robot["held_object"] = "drill_bit" if held else None
    return {"objects": [bit] if held else [], "robot": robot}


def time_steps(b: MujocoBackend, model: RobotModel, q_des: np.ndarray, width: float) -> float:
    """Median µs per bare ``mj_step`` with a gravity-compensated joint PD held fixed."""
    meds = []
    for _ in range(BLOCKS):
        s = b.read()
        model.update(s.q, s.dq)
        tau = model.gravity + 400 * (q_des - s.q) - 30 * s.dq
        b.apply(Command(tau, width, 70.0))  # sets the controls
        t0 = time.perf_counter()
        for _ in range(STEPS):
            mujoco.mj_step(b.model, b.data)
        meds.append((time.perf_counter() - t0) / STEPS * 1e6)
    return float(np.median(meds))


def main() -> None:
    model = RobotModel.load()
    q_home = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    q = ik(model, SE3.from_translation([0.5, 0, 0.04]) @ T_BIT_TCP, q_home)

    idle = MujocoBackend(scene(q, held=False), torque_noise_std_Nm=0.0)
    idle_us = time_steps(idle, model, q, 0.08)

    grasp = MujocoBackend(scene(q, held=True), torque_noise_std_Nm=0.0)
    for _ in range(300):
        s = grasp.read()
        model.update(s.q, s.dq)
        grasp.apply(Command(model.gravity + 400 * (q - s.q) - 30 * s.dq, 0.0, 70.0))
    assert grasp.object_in_contact_with_fingers("drill_bit")
    ncon = grasp.data.ncon
    grasp_us = time_steps(grasp, model, q, 0.0)

    tick = []  # full tick: read + RobotModel.update + PD + apply (one mj_step)
    for _ in range(BLOCKS):
        t0 = time.perf_counter()
        for _ in range(STEPS):
            s = grasp.read()
            model.update(s.q, s.dq)
            grasp.apply(Command(model.gravity + 400 * (q - s.q) - 30 * s.dq, 0.0, 70.0))
        tick.append((time.perf_counter() - t0) / STEPS * 1e6)
    tick_us = float(np.median(tick))

    upd = []
    rng = np.random.default_rng(0)
    qs = rng.uniform(model.q_min, model.q_max, size=(STEPS, 7))
    dq = np.zeros(7)
    for _ in range(BLOCKS):
        t0 = time.perf_counter()
        for qi in qs:
            model.update(qi, dq)
        upd.append((time.perf_counter() - t0) / STEPS * 1e6)
    update_us = float(np.median(upd))

    print(f"mj_step idle (robot only, no contact):    {idle_us:7.1f} us")
    print(f"mj_step grasping drill bit ({ncon:2d} contacts): {grasp_us:7.1f} us "
          f"({grasp_us / idle_us:.2f}x idle)")  # fmt: skip
    print(f"RobotModel.update (FK+J+M+nle+g):         {update_us:7.1f} us "
          f"({update_us / idle_us:.2f}x idle step)")  # fmt: skip
    print(f"full sim tick (read+update+PD+apply):     {tick_us:7.1f} us "
          f"-> {1000.0 / tick_us:.1f}x real time")  # fmt: skip
    print(
        f"RESULT step_idle_us={idle_us:.1f} step_grasp_us={grasp_us:.1f} "
        f"grasp_over_idle={grasp_us / idle_us:.2f} model_update_us={update_us:.1f} "
        f"tick_us={tick_us:.1f} realtime_factor={1000.0 / tick_us:.1f}"
    )


if __name__ == "__main__":
    main()
