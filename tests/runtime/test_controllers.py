"""Controllers: torque safety, Cartesian impedance, admittance and the wrench estimate.

Reference formulas computed here by hand (with the real Pinocchio model of the Panda)::

    e   = [p_cmd - p ; rotvec(R_cmd R^T)]          each part clipped to its norm bound
    tau = J^T (K_W e - D_W (J dq - v_cmd)) + nle + (I - J^T pinv(J^T)) (k (q_ns - q) - d dq)
    F   = pinv(J^T) tau_ext

Admittance per axis: ``M x'' + D x' + K x = F_ext + F_target`` (|x| <= max_correction).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from costream_plan.model import Controller, Ownership
from costream_plan.se3 import SE3, so3_exp
from costream_runtime.controllers import (
    Admittance,
    CartesianImpedance,
    TorqueSafety,
    wrench_from_tau_ext,
)
from costream_runtime.robot_model import RobotModel
from tests.plan_builders import axes_of, controller, ownership

TAU_MAX = np.array([87.0, 87, 87, 87, 12, 12, 12])
LIMITS = {"joint_torque_nm": TAU_MAX.tolist(), "joint_torque_rate_nmps": 1000.0}
DT_S = 0.001


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel.load()


def _random_q(rng: np.random.Generator, m: RobotModel) -> np.ndarray:
    lo, hi = np.asarray(m.q_min), np.asarray(m.q_max)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return mid + rng.uniform(-0.6, 0.6, size=7) * half


def _ctrl(**over: Any) -> Controller:
    K = [2000.0, 1500.0, 1000.0, 120.0, 100.0, 80.0]
    c = {
        "stiffness": K,
        "damping": [2.0 * math.sqrt(k) for k in K],
        "error_clip": {"translation_m": 0.01, "rotation_rad": 0.05},
        "nullspace_stiffness": 10.0,
        "nullspace_posture_q": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
    }
    return controller(c | over)


# ---- torque safety ----
def test_torque_rate_is_limited_to_1nm_per_tick_on_the_user_torque() -> None:
    safety = TorqueSafety(LIMITS, DT_S)
    g = np.array([20.0, -30.0, 5.0, 10.0, 1.0, -2.0, 0.5])
    want = np.array([50.0, -50.0, 0.3, 0.0, 5.0, -5.0, 0.7])
    prev_user = np.zeros(7)
    for k in range(1, 8):
        # gravity changes by up to 3 Nm per tick: it is not rate limited
        g_k = g + k * np.array([3.0, 3.0, 3.0, 3.0, 0.2, 0.2, 0.2])
        total = safety(want, g_k)
        user = total - g_k
        step = user - prev_user
        assert np.all(np.abs(step) <= 1.0 + 1e-12)
        np.testing.assert_allclose(user, np.clip(want, -1.0 * k, 1.0 * k), atol=1e-12)
        prev_user = user
    assert safety.saturated
    # after enough ticks the user torque reaches the request and the flag clears
    for _ in range(60):
        total = safety(want, g)
    np.testing.assert_allclose(total, want + g, atol=1e-12)
    assert not safety.saturated


def test_total_torque_is_saturated_to_the_joint_limits() -> None:
    safety = TorqueSafety(LIMITS, DT_S)
    g = np.array([30.0, -40.0, 0.0, 20.0, 5.0, -6.0, 0.0])
    want = np.array([200.0, -200.0, 100.0, -200.0, 20.0, -20.0, 13.0])
    for _ in range(300):
        total = safety(want, g)
    np.testing.assert_allclose(total, np.clip(want + g, -TAU_MAX, TAU_MAX), atol=1e-12)
    assert np.all(np.abs(total) <= TAU_MAX)
    assert safety.saturated
    # gravity alone beyond the limit is saturated too
    total = TorqueSafety(LIMITS, DT_S)(np.zeros(7), np.full(7, 100.0))
    np.testing.assert_allclose(total, TAU_MAX)


def test_nan_torque_holds_the_last_safe_command() -> None:
    safety = TorqueSafety(LIMITS, DT_S)
    g = np.array([10.0, -20.0, 3.0, 8.0, 0.5, 0.2, 0.1])
    for _ in range(5):
        last = safety(np.full(7, 3.0), g)
    np.testing.assert_allclose(last - g, np.full(7, 3.0), atol=1e-12)
    for bad in (np.full(7, np.nan), np.array([0, 0, np.inf, 0, 0, 0, 0.0])):
        held = safety(bad, g)
        assert np.all(np.isfinite(held))
        np.testing.assert_allclose(held, last, atol=1e-12)
    # and it recovers from there at the rate limit
    out = safety(np.zeros(7), g)
    np.testing.assert_allclose(out - g, np.full(7, 2.0), atol=1e-12)


# ---- Cartesian impedance ----
def _hand_torque(
    c: dict[str, Any],
    R_W_F: np.ndarray,
    T_cmd: SE3,
    T: SE3,
    J: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    nle: np.ndarray,
    v_cmd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    e = np.concatenate(
        [
            T_cmd.translation - T.translation,
            Rotation.from_matrix(T_cmd.rotation @ T.rotation.T).as_rotvec(),
        ]
    )
    for sl, lim in (
        (slice(0, 3), c.error_clip.translation_m),
        (slice(3, 6), c.error_clip.rotation_rad),
    ):
        n = np.linalg.norm(e[sl])
        if n > lim:
            e[sl] *= lim / n
    A = np.kron(np.eye(2), R_W_F)
    K_W = A @ np.diag(c.stiffness) @ A.T
    D_W = A @ np.diag(c.damping) @ A.T
    F = K_W @ e - D_W @ (J @ dq - v_cmd)
    N = np.eye(7) - J.T @ np.linalg.pinv(J.T)
    k = c.nullspace_stiffness
    tau_ns = N @ (k * (np.asarray(c.nullspace_posture_q) - q) - 2 * math.sqrt(k) * dq)
    return J.T @ F + nle + tau_ns, tau_ns


def test_impedance_torque_matches_hand_computation(model: RobotModel) -> None:
    rng = np.random.default_rng(11)
    for _ in range(10):
        q, dq = _random_q(rng, model), rng.normal(scale=0.3, size=7)
        model.update(q, dq)
        T = model.T_W_tcp
        T_cmd = SE3(
            so3_exp(rng.normal(scale=0.02, size=3)) @ T.rotation,
            T.translation + rng.normal(scale=0.004, size=3),
        )
        R_W_F = so3_exp(rng.normal(size=3))
        v_cmd = rng.normal(scale=0.05, size=6)
        for k_ns in (0.0, 10.0):
            c = _ctrl(nullspace_stiffness=k_ns)
            imp = CartesianImpedance(c)
            imp.set_gain_frame(R_W_F)
            tau = imp.torque(T_cmd, T, model.J_tcp, q, dq, model.nle, v_cmd)
            want, tau_ns = _hand_torque(c, R_W_F, T_cmd, T, model.J_tcp, q, dq, model.nle, v_cmd)
            # exact without the posture term; with it, the controller's projector carries a
            # 1e-6 regularisation of (J J^T)^-1, hence the looser tolerance
            np.testing.assert_allclose(tau, want, atol=1e-9 if k_ns == 0.0 else 2e-3)
        # the posture torque produces no wrench at the TCP
        np.testing.assert_allclose(wrench_from_tau_ext(model.J_tcp, tau_ns), 0.0, atol=1e-5)


def test_impedance_gains_apply_in_the_gain_frame(model: RobotModel) -> None:
    """A 1 mm error along F's x with K_x != K_y gives K_x * 1 mm along F's x only."""
    q = np.array([0.1, -0.6, 0.05, -2.2, 0.02, 1.7, 0.7])
    model.update(q, np.zeros(7))
    T = model.T_W_tcp
    R_W_F = SE3.from_rpy_deg([0, 0, 0], [0, 0, 90]).rotation  # F's x is world y
    c = _ctrl(nullspace_stiffness=0.0)
    imp = CartesianImpedance(c)
    imp.set_gain_frame(R_W_F)
    T_cmd = SE3(T.rotation, T.translation + R_W_F @ [0.001, 0.0, 0.0])
    tau = imp.torque(T_cmd, T, model.J_tcp, q, np.zeros(7), model.nle)
    F_W = wrench_from_tau_ext(model.J_tcp, tau - model.nle)
    np.testing.assert_allclose(F_W, [0.0, 2000.0 * 0.001, 0, 0, 0, 0], atol=1e-4)


def test_pose_error_is_clipped() -> None:
    imp = CartesianImpedance(_ctrl())
    T = SE3.from_rpy_deg([0.4, 0.1, 0.3], [180, 0, 0])
    T_far = SE3(so3_exp([0.0, 0.3, 0.0]) @ T.rotation, T.translation + np.array([0.03, -0.04, 0.0]))
    e = imp.pose_error(T_far, T)
    np.testing.assert_allclose(e[:3], [0.006, -0.008, 0.0], atol=1e-12)
    np.testing.assert_allclose(e[3:], [0.0, 0.05, 0.0], atol=1e-12)
    np.testing.assert_array_equal(imp.last_error, e)
    T_near = SE3(
        so3_exp([0.01, 0.0, -0.02]) @ T.rotation, T.translation + np.array([0.002, 0, 0.001])
    )
    np.testing.assert_allclose(
        imp.pose_error(T_near, T), [0.002, 0, 0.001, 0.01, 0, -0.02], atol=1e-12
    )


# ---- admittance ----
def _adm_ctrl(
    axes: list[bool],
    force_target: list[float] | None = None,
    stiffness: float = 300.0,
    max_m: float = 0.004,
    deadband: tuple[float, float] = (0.0, 0.0),
) -> tuple[Controller, Ownership]:
    """Calibration values of profiles/platforms/franka_panda.yaml, as in a packet: an
    admittance profile compliant on ``axes``, which the force loop owns."""
    ctrl = {
        "mode": "admittance",
        "compliant_axes": axes,
        "admittance": {
            "mass": [2.0, 2.0, 2.0, 0.02, 0.02, 0.02],
            "damping": [400.0, 400.0, 400.0, 2.0, 2.0, 2.0],
            "stiffness": [stiffness] * 3 + [5.0] * 3,
            "max_correction": [max_m] * 3 + [0.06] * 3,
            "deadband": [deadband[0]] * 3 + [deadband[1]] * 3,
        },
        "force_target": [float(f) for f in (force_target or [0.0] * 6)],
    }
    return controller(ctrl), ownership(force=axes_of(axes))


INSERT_AXES = [True, True, False, True, True, False]  # x y rx ry, as the insert stage


def test_admittance_moves_only_along_its_axes_and_converges_to_f_over_k() -> None:
    adm = Admittance(*_adm_ctrl(INSERT_AXES), DT_S)
    F = np.array([0.6, -0.3, 8.0, 0.1, -0.05, 1.0])  # z and rz are not admittance axes
    for _ in range(15000):
        x = adm.step(F)
    assert x[2] == 0.0 and x[5] == 0.0
    want = np.array([0.6 / 300, -0.3 / 300, 0.0, 0.1 / 5, -0.05 / 5, 0.0])
    np.testing.assert_allclose(x, want, rtol=1e-3, atol=1e-9)


def test_admittance_deadband_ignores_what_the_estimate_can_make_up() -> None:
    """Below the deadband nothing moves (the phantom wrench of friction in free motion);
    above it the loop answers the excess; an axis with a force target keeps its set point."""
    adm = Admittance(*_adm_ctrl(INSERT_AXES, deadband=(1.5, 0.4)), DT_S)
    for _ in range(15000):
        x = adm.step(np.array([0.9, -1.2, 0.0, 0.3, -0.35, 0.0]))
    np.testing.assert_array_equal(x, 0.0)
    for _ in range(15000):
        x = adm.step(np.array([2.4, -2.0, 0.0, 0.55, 0.0, 0.0]))
    np.testing.assert_allclose(x[[0, 1, 3]], [0.9 / 300, -0.5 / 300, 0.15 / 5], rtol=1e-3)
    press = Admittance(
        *_adm_ctrl(
            [False, False, True, False, False, False], [0, 0, 10.0, 0, 0, 0], deadband=(1.5, 0.4)
        ),
        DT_S,
    )
    assert press.deadband[2] == 0.0  # the force loop's own axis regulates the set point


def test_admittance_correction_stays_within_max_correction() -> None:
    adm = Admittance(*_adm_ctrl([True] * 6), DT_S)
    F = np.array([50.0, -50.0, 20.0, 5.0, -5.0, 2.0])
    peak = np.zeros(6)
    for _ in range(5000):
        x = adm.step(F)
        peak = np.maximum(peak, np.abs(x))
    max_corr = np.array([0.004] * 3 + [0.06] * 3)
    assert np.all(peak <= max_corr + 1e-15)
    np.testing.assert_allclose(np.abs(x), max_corr)
    # the force goes away: the correction returns towards zero
    for _ in range(15000):
        x = adm.step(np.zeros(6))
    assert np.all(np.abs(x) < 1e-3 * max_corr)
    adm.reset()
    np.testing.assert_array_equal(adm.x, 0.0)


def test_force_target_presses_along_z_until_the_surface_pushes_back() -> None:
    """Pressing (z compliant, 10 N target) on a 5000 N/m surface 1 mm away."""
    F_t, k_env, gap_m, K_a = 10.0, 5000.0, 0.001, 300.0
    adm = Admittance(
        *_adm_ctrl([False, False, True, False, False, False], [0, 0, F_t, 0, 0, 0]), DT_S
    )
    x = np.zeros(6)
    xs = []
    for _ in range(20000):
        # the environment pushes back on the robot (F_ext along -z) once in contact
        F_ext = np.array([0, 0, -k_env * max(0.0, x[2] - gap_m), 0, 0, 0])
        x = adm.step(F_ext)
        xs.append(x[2])
    assert np.all(np.diff(xs[:200]) > 0)  # moves into the surface (+z) from the start
    x_eq = (F_t + k_env * gap_m) / (k_env + K_a)  # F_ext + F_target = K_a x
    assert x[2] == pytest.approx(x_eq, rel=1e-3)
    F_contact = k_env * (x[2] - gap_m)
    assert F_contact == pytest.approx(F_t - K_a * x[2], rel=1e-3)
    assert 0.9 * F_t < F_contact < F_t
    np.testing.assert_array_equal(x[[0, 1, 3, 4, 5]], 0.0)


def test_admittance_apply_displaces_the_command_in_frame_F() -> None:
    T_cmd = SE3.from_rpy_deg([0.5, 0.1, 0.2], [180, 0, 30])
    R_W_F = SE3.from_rpy_deg([0, 0, 0], [0, 0, 90]).rotation
    x = np.array([0.002, 0.0, 0.0, 0.0, 0.0, 0.1])
    T = Admittance.apply(T_cmd, x, R_W_F)
    np.testing.assert_allclose(T.translation - T_cmd.translation, [0.0, 0.002, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        T.rotation @ T_cmd.rotation.T, so3_exp(R_W_F @ [0, 0, 0.1]), atol=1e-12
    )
    assert Admittance.apply(T_cmd, np.zeros(6), R_W_F) is T_cmd


# ---- wrench estimate ----
def test_wrench_from_tau_ext_recovers_a_known_wrench(model: RobotModel) -> None:
    rng = np.random.default_rng(12)
    checked = 0
    while checked < 20:
        model.update(_random_q(rng, model), np.zeros(7))
        J = model.J_tcp
        s_min = np.linalg.svd(J, compute_uv=False).min()
        if s_min < 0.1:  # away from singularities, where (J J^T + 1e-6 I)^-1 is exact enough
            continue
        F = np.concatenate([rng.uniform(-30, 30, 3), rng.uniform(-3, 3, 3)])
        bound = 1e-6 / s_min**2 * np.linalg.norm(F) + 1e-9
        np.testing.assert_allclose(wrench_from_tau_ext(J, J.T @ F), F, atol=bound)
        checked += 1
    # an external torque that is not of the form J^T F: the estimate is its least-squares fit
    tau = rng.normal(size=7)
    F_ls = np.linalg.lstsq(J.T, tau, rcond=None)[0]
    np.testing.assert_allclose(
        wrench_from_tau_ext(J, tau), F_ls, atol=1e-6 / s_min**2 * np.linalg.norm(F_ls) + 1e-9
    )


def test_admittance_runs_only_on_compliant_axes_the_force_loop_owns() -> None:
    """Ownership decides: compliant on x y rx ry, but the force loop owns only x and z."""
    ctrl, _ = _adm_ctrl(INSERT_AXES, [0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    adm = Admittance(ctrl, ownership(force=["x", "z"]), DT_S)
    np.testing.assert_array_equal(adm.axes, [True, False, False, False, False, False])
    # z is owned but not compliant: no admittance there, so its force target is not applied
    np.testing.assert_array_equal(adm.F_target, np.zeros(6))
    impedance = controller({"mode": "impedance", "compliant_axes": INSERT_AXES})
    assert not Admittance(impedance, ownership(force=["x", "y"]), DT_S).active
