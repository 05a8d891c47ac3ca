"""Tests of the numpy modified-DH forward kinematics, with the Panda calibration's table."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from costream_compiler.kinematics import calibrated_tcp_pose, dh_forward
from costream_compiler.profiles import load_calibration
from costream_plan.se3 import SE3

Q_HOME = [0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4]
CAL = load_calibration("franka_panda")
HW = CAL.hardware
PANDA_TCP_OFFSET_M = HW.tcp_offset_m
joint_vectors = st.lists(st.floats(-2.8, 2.8), min_size=7, max_size=7)


def test_home_pose_matches_franka_reference():
    # Franka's O_T_EE at the "ready" pose: (0.3069, 0, 0.4869), EE z pointing down, x = base x.
    T = calibrated_tcp_pose(Q_HOME, CAL)
    np.testing.assert_allclose(T.translation, [0.30689, 0.0, 0.48688], atol=2e-5)
    np.testing.assert_allclose(T.rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-9)


def test_zero_configuration_is_the_stacked_table():
    T = dh_forward(np.zeros(7), HW.dh_a_m, HW.dh_d_m, HW.dh_alpha_rad, HW.flange_d_m)
    # Arm straight up: x = a4 + a5 + a7 = 0.088, z = d1 + d3 + d5 - flange_d.
    np.testing.assert_allclose(
        T.translation, [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-12
    )
    np.testing.assert_allclose(T.rotation, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(joint_vectors)
def test_tcp_is_flange_rotated_and_offset(q):
    T_flange = dh_forward(q, HW.dh_a_m, HW.dh_d_m, HW.dh_alpha_rad, HW.flange_d_m)
    T_tcp = calibrated_tcp_pose(q, CAL)
    T_flange_tcp = T_flange.inverse() @ T_tcp
    np.testing.assert_allclose(T_flange_tcp.translation, [0, 0, PANDA_TCP_OFFSET_M], atol=1e-12)
    expected = SE3.from_rpy_deg([0, 0, 0], [0, 0, -45])
    assert T_flange_tcp.allclose(expected @ SE3.from_translation([0, 0, PANDA_TCP_OFFSET_M]), 1e-12)
    R = T_tcp.rotation
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


@settings(max_examples=30, deadline=None)
@given(joint_vectors, st.floats(-3.0, 3.0))
def test_last_joint_spins_tcp_about_flange_axis(q, dq7):
    q2 = list(q)
    q2[6] += dq7
    T1, T2 = calibrated_tcp_pose(q, CAL), calibrated_tcp_pose(q2, CAL)
    np.testing.assert_allclose(T1.translation, T2.translation, atol=1e-12)
    np.testing.assert_allclose(T1.rotation[:, 2], T2.rotation[:, 2], atol=1e-12)
    assert T1.distance(T2)[1] == pytest.approx(abs(np.arctan2(np.sin(dq7), np.cos(dq7))), abs=1e-9)


def test_custom_table_and_length_check():
    dh = {"a": [0.0, 0.5], "d": [0.0, 0.0], "alpha": [0.0, 0.0], "flange_d": 0.0}
    T = dh_forward([np.pi / 2, 0.0], dh["a"], dh["d"], dh["alpha"], 0.0)
    np.testing.assert_allclose(T.translation, [0.0, 0.5, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="same length"):
        dh_forward([0.0] * 6, HW.dh_a_m, HW.dh_d_m, HW.dh_alpha_rad, HW.flange_d_m)


def test_module_stays_light():
    code = (
        "import sys, costream_compiler.kinematics; "
        "print(any(m in sys.modules for m in ('mujoco', 'pinocchio')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
