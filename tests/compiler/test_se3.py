"""Property tests of the SE(3) value type over random samples, and agreement with Pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

from costream_plan.se3 import SE3, matrix_to_quat_wxyz, quat_wxyz_to_matrix

rng = np.random.default_rng(1234)


def random_pose(r=rng) -> SE3:
    q = r.normal(size=4)
    return SE3.from_pos_quat(r.normal(size=3), q / np.linalg.norm(q))


POSES = [random_pose() for _ in range(60)]
TWISTS = [np.concatenate([rng.normal(size=3), rng.normal(size=3) * 0.9]) for _ in range(60)]


@pytest.mark.parametrize("i", range(20))
def test_group_axioms(i):
    A, B, C = POSES[i], POSES[i + 20], POSES[i + 40]
    assert ((A @ B) @ C).allclose(A @ (B @ C), atol=1e-12)
    assert (A @ SE3.identity()).allclose(A) and (SE3.identity() @ A).allclose(A)
    assert (A @ A.inverse()).allclose(SE3.identity(), atol=1e-12)
    assert (A.inverse() @ A).allclose(SE3.identity(), atol=1e-12)
    assert np.allclose(A.rotation @ A.rotation.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("xi", TWISTS)
def test_exp_log_round_trip(xi):
    assert np.allclose(SE3.exp(xi).log(), xi, atol=1e-9)


@pytest.mark.parametrize("T", POSES[:30])
def test_log_exp_round_trip(T):
    assert SE3.exp(T.log()).allclose(T, atol=1e-9)


@pytest.mark.parametrize("xi", TWISTS[:30])
def test_agrees_with_pinocchio_exp6_log6(xi):
    M = pin.exp6(pin.Motion(xi[:3], xi[3:]))
    T = SE3.exp(xi)
    assert np.allclose(T.matrix(), M.homogeneous, atol=1e-12)
    assert np.allclose(T.log(), pin.log6(M).vector, atol=1e-9)
    # quaternion order: ours wxyz, Eigen's xyzw
    q_xyzw = pin.Quaternion(M.rotation).coeffs()
    q = T.quat_wxyz
    assert np.allclose(q, np.r_[q_xyzw[3], q_xyzw[:3]] * np.sign(q_xyzw[3]), atol=1e-9)


def test_small_and_near_pi_rotations():
    for th in (0.0, 1e-9, 1e-5, np.pi - 1e-5, np.pi - 1e-7):
        xi = np.array([0.1, -0.2, 0.3, th, 0.0, 0.0])
        assert np.allclose(SE3.exp(xi).log(), xi, atol=1e-6)


@pytest.mark.parametrize("i", range(10))
def test_interpolation_endpoints_and_midpoint(i):
    A, B = POSES[i], POSES[i + 10]
    assert A.interpolate(B, 0.0).allclose(A) and A.interpolate(B, 1.0).allclose(B)
    M = A.interpolate(B, 0.5)
    # the midpoint is equidistant in rotation and halfway in translation
    _, ra = A.distance(M)
    _, rb = M.distance(B)
    assert abs(ra - rb) < 1e-9
    assert np.allclose(M.translation, 0.5 * (A.translation + B.translation))


def test_points_and_quaternions():
    T = POSES[0]
    p = rng.normal(size=(5, 3))
    assert np.allclose(T @ p, (T.matrix() @ np.c_[p, np.ones(5)].T).T[:, :3])
    assert np.allclose(T @ p[0], (T @ p)[0])
    q = T.quat_wxyz
    assert np.isclose(np.linalg.norm(q), 1.0) and q[0] >= 0
    assert np.allclose(quat_wxyz_to_matrix(matrix_to_quat_wxyz(T.rotation)), T.rotation)


def test_immutable():
    T = POSES[0]
    with pytest.raises(AttributeError):
        T.foo = 1
    with pytest.raises(ValueError):
        T.translation[0] = 5.0


def test_adjoint_maps_twists():
    T, xi = POSES[3], TWISTS[3] * 1e-4
    # T exp(xi) T^-1 = exp(Ad_T xi)
    lhs = T @ SE3.exp(xi) @ T.inverse()
    assert lhs.allclose(SE3.exp(T.adjoint() @ xi), atol=1e-10)


def test_zero_quaternion_rejected():
    with pytest.raises(ValueError):
        SE3.from_pos_quat([0, 0, 0], [0, 0, 0, 0])
