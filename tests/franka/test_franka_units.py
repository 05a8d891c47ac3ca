"""The Franka backend's pieces that need no robot: the rate limiter (a port of
``franka::limitRate`` with a catch-up tracker), the torque-rate limit, the meshless FR3
model for franka-sim, the FR3 calibration, the error names."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from costream_runtime.franka.limits import (
    DELTA_T,
    MAX_TORQUE_RATE,
    CartesianRateLimiter,
    TorqueRateLimiter,
)

LIMITS = dict(
    velocity_mps=0.5,
    acceleration_mps2=1.0,
    jerk_mps3=100.0,
    angular_velocity_radps=1.2,
    angular_acceleration_radps2=4.0,
    angular_jerk_radps3=400.0,
)


def _rotz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _run(lim: CartesianRateLimiter, target: np.ndarray, n: int) -> np.ndarray:
    return np.array([lim(target).copy() for _ in range(n)])


def test_a_step_is_reached_without_overshoot_within_velocity_acceleration_and_jerk():
    T0 = np.eye(4)
    T0[:3, 3] = [0.4, 0.0, 0.5]
    target = T0.copy()
    target[:3, 3] += [0.05, 0.0, -0.05]  # a 71 mm step
    target[:3, :3] = _rotz(0.3)
    out = _run(CartesianRateLimiter(T0, LIMITS), target, 3000)
    p = out[:, :3, 3]
    v = np.diff(p, axis=0) / DELTA_T
    a = np.diff(v, axis=0) / DELTA_T
    j = np.diff(a, axis=0) / DELTA_T
    assert np.linalg.norm(v, axis=1).max() <= 0.5 + 1e-9
    assert np.linalg.norm(a, axis=1).max() <= 1.0 + 1e-6
    assert np.linalg.norm(j, axis=1).max() <= 100.0 + 1e-3
    # it arrives, and does not circle the target (plain limitRate overshoots a step)
    assert np.linalg.norm(p[-1] - target[:3, 3]) < 1e-6
    d = np.linalg.norm(p - target[:3, 3], axis=1)
    arrive = int(np.argmax(d < 1e-4))
    assert d[arrive:].max() < 2e-3
    ang = [
        math.acos(np.clip((np.trace(R.T @ target[:3, :3]) - 1) / 2, -1, 1)) for R in out[:, :3, :3]
    ]
    assert ang[-1] < 1e-6
    w = [
        math.acos(np.clip((np.trace(out[i + 1, :3, :3] @ out[i, :3, :3].T) - 1) / 2, -1, 1))
        / DELTA_T
        for i in range(len(out) - 1)
    ]
    assert max(w) <= 1.2 + 1e-6


def test_a_feasible_stream_passes_unchanged():
    T0 = np.eye(4)
    lim = CartesianRateLimiter(T0, LIMITS)
    for k in range(2000):  # 0.1 m/s^2 ramp: far inside every limit
        t = k * DELTA_T
        T = T0.copy()
        T[0, 3] = 0.05 * t * t
        out = lim(T)
        assert np.allclose(out, T, atol=1e-12)
    assert lim.limited == 0


def test_the_limits_never_exceed_libfrankas():
    lim = CartesianRateLimiter(np.eye(4), {"velocity_mps": 10.0, "angular_jerk_radps3": 1e6})
    assert lim.lim_t[0] == pytest.approx(3.0 - 1e-3)
    assert lim.lim_r[2] == pytest.approx(0.99 * (8500.0 - 1e-3))


@pytest.mark.parametrize("bad", [{"velocity_mps": -1.0}, {"speed": 1.0}, {"jerk_mps3": "x"}])
def test_bad_stream_limits_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="stream limit"):
        CartesianRateLimiter(np.eye(4), bad)


def test_a_non_finite_pose_or_torque_is_never_passed_on():
    T = np.eye(4)
    T[0, 3] = math.nan
    with pytest.raises(ValueError, match="not finite"):
        CartesianRateLimiter(np.eye(4))(T)
    with pytest.raises(ValueError, match="not finite"):
        TorqueRateLimiter([87.0] * 7)(np.full(7, math.inf))


def test_torques_are_rate_limited_and_saturated():
    lim = TorqueRateLimiter([87, 87, 87, 87, 12, 12, 12])
    out = [lim(np.array([100.0, -100.0, 5, 0, 50, 0, 0])).copy() for _ in range(200)]
    d = np.abs(np.diff(np.array([np.zeros(7), *out]), axis=0)).max()
    assert d <= MAX_TORQUE_RATE * DELTA_T + 1e-12
    assert out[-1].tolist() == [87.0, -87.0, 5.0, 0.0, 12.0, 0.0, 0.0]
    # after a lost cycle the robot holds what it last received: the limit is taken from it
    assert lim(np.zeros(7), last=np.full(7, 3.0)) == pytest.approx([3.0 - 0.999999] * 7)


def test_the_meshless_fr3_puts_link7_at_the_flange_of_our_model():
    """The model franka-sim serves the tests from (``make franka-sim`` writes it from the
    FR3 URDF franka-sim ships): its ``O_T_EE`` is link 7's pose, which must be the flange."""
    mujoco = pytest.importorskip("mujoco")
    from costream_runtime.robot_model import RobotModel

    path = Path(__file__).resolve().parents[2] / ".cache" / "franka-sim" / "fr3_meshless.xml"
    if not path.exists():
        pytest.skip("the franka-sim model is not built (make franka-sim)")
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    q = np.array([0.1, -0.6, 0.2, -2.2, 0.1, 1.7, 0.6])
    d.qpos[:7] = q
    mujoco.mj_forward(m, d)
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "fr3_link7")
    ours = RobotModel.load()
    ours.update(q, np.zeros(7))
    F = ours.T_W_flange()
    assert np.allclose(d.xpos[b], F.translation, atol=1e-6)
    assert np.allclose(d.xmat[b].reshape(3, 3), F.rotation, atol=1e-6)
    assert m.nbody == 10 and m.njnt == 7
    assert m.jnt_range[5].tolist() == pytest.approx([0.54092, 4.5205])


def test_the_fr3_calibration_compiles_and_its_joint_limits_are_franka_s():
    from costream_compiler.profiles import load_calibration

    cal = load_calibration("franka_fr3")
    assert cal.hardware.joint_position_min_rad[5] == 0.5445
    assert cal.hardware.joint_position_max_rad[3] == -0.1518
    assert cal.hardware.joint_velocity_limit_radps[5] == 4.18


def test_error_flags_are_named():
    plf = pytest.importorskip("pylibfranka")
    from costream_runtime.franka.backend import errors_of

    assert errors_of(plf.Errors()) == []


def test_a_stop_from_0_2_mps_decelerates_along_its_path_without_reversal():
    """Ctrl-C / a signal at 0.2 m/s: the brake does not hold the pose captured at the stop
    (the arm would overshoot and drive back) but ramps the speed to zero along the motion,
    within the stream limits."""
    T0 = np.eye(4)
    lim = CartesianRateLimiter(T0, LIMITS)
    out = []
    for k in range(1500):  # a ramp to 0.2 m/s along x+y, then cruising
        T = T0.copy()
        t = k * DELTA_T
        s = 0.5 * 0.5 * t * t if t < 0.4 else 0.04 + 0.2 * (t - 0.4)
        T[:2, 3] = s / math.sqrt(2.0)
        out.append(lim(T).copy())
    assert np.linalg.norm(lim.v[:3]) == pytest.approx(0.2, rel=1e-3)
    T_brake = lim.start_brake()
    n = 0
    while not lim.at_rest and n < 5000:
        out.append(lim.brake_step().copy())
        n += 1
    assert lim.at_rest and n * DELTA_T < T_brake + 0.05
    p = np.array(out)[:, :3, 3]
    u = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    along = (p[1499:] - p[1499]) @ u
    assert np.diff(along).min() > -1e-9  # never back
    # the braking distance: 20 mm at 1 m/s^2 at best; the S-curve at 90 %: 23 mm
    assert 0.02 < along[-1] < 0.024
    v = np.diff(p, axis=0) / DELTA_T
    a = np.diff(v, axis=0) / DELTA_T
    j = np.diff(a, axis=0) / DELTA_T
    assert np.linalg.norm(a, axis=1).max() <= 1.0 + 1e-6
    assert np.linalg.norm(j, axis=1).max() <= 100.0 + 1e-3


def test_the_loop_timer_counts_missed_cycles_by_the_wall_clock():
    from costream_runtime.franka.timing import LoopTimer

    tm = LoopTimer()
    t = 0
    for k in range(100):
        t += 1_000_000 if k != 50 else 15_000_000  # one 15 ms gap: 14 cycles missed
        tm.state_in(t, k * 1e-3, True)
        tm.command_out(t + 100_000)
    st = tm.stats()
    assert st["overruns"] == 1 and st["missed_cycles_max_run"] == 14
    assert st["work_median_ms"] == pytest.approx(0.1)
    assert "14 cycles in a row" in tm.warning()
    quiet = LoopTimer()
    for k in range(10):
        quiet.state_in(k * 1_000_000, 0.0, True)
    assert quiet.warning() is None and quiet.stats()["overruns"] == 0
