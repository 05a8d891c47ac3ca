"""Tests of the SE(3) grounding solver and its residual library (real casadi, no mocks)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from costream_compiler.errors import CostreamError
from costream_plan.grounding import (
    LENGTH_SCALE_M,
    AxisAlign,
    FrameAlign,
    GroundingError,
    OrientationAlign,
    PointAlign,
    PointOnPlane,
    Standoff,
    solve,
    term_value,
)
from costream_plan.grounding.solver import evaluator, pack_params
from costream_plan.se3 import SE3


def random_pose(rng: np.random.Generator) -> SE3:
    q = rng.normal(size=4)
    return SE3.from_pos_quat(rng.uniform(-0.5, 0.5, 3), q)


def keypoint_terms(
    rng: np.random.Generator, T_true: SE3, n: int, noise_m: float = 0.0
) -> list[PointAlign]:
    P_I = rng.uniform(-0.05, 0.05, (n, 3))
    P_W = T_true @ P_I + noise_m * rng.normal(size=(n, 3))
    return [PointAlign(p, q, name=f"kp{i}") for i, (p, q) in enumerate(zip(P_I, P_W, strict=True))]


def axis_terms(rng: np.random.Generator, T_true: SE3, sign_aware: bool) -> list[AxisAlign]:
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    return [AxisAlign(a, T_true.rotation @ a, weight=2.0, sign_aware=sign_aware, name="axis")]


# ---- known answers ----------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(12))
def test_known_answer_recovers_true_pose(seed: int) -> None:
    rng = np.random.default_rng(seed)
    T_true = random_pose(rng)
    n = 3 + seed % 6  # 3..8 keypoints
    terms: list = keypoint_terms(rng, T_true, n)
    variant = seed % 3  # none / sign-aware axis / sign-free axis (multi-start path)
    if variant:
        terms += axis_terms(rng, T_true, sign_aware=variant == 1)
    res = solve(terms)
    d_m, d_rad = res.T_W_I.distance(T_true)
    assert d_m < 1e-6 and d_rad < 1e-6
    assert res.method == "cold" and res.converged
    assert res.cost < 1e-8
    assert [r.name for r in res.terms] == [t.name for t in terms]
    assert all(r.cost < 1e-8 for r in res.terms)


def test_standoff_and_free_yaw_recover_constrained_components() -> None:
    rng = np.random.default_rng(3)
    T_true = random_pose(rng)
    bore_W = np.array([0.4, -0.1, 0.2])
    n_W = np.array([0.0, 0.6, 0.8])
    terms = [
        Standoff((0, 0, 0), bore_W, n_W, distance_m=0.05, name="standoff"),
        OrientationAlign(T_true.rotation, free_axis="z", name="bit_axis"),
    ]
    res = solve(terms)
    assert res.method == "cold"
    np.testing.assert_allclose(res.T_W_I.translation, bore_W + 0.05 * n_W, atol=1e-9)
    np.testing.assert_allclose(res.T_W_I.rotation[:, 2], T_true.rotation[:, 2], atol=1e-9)


def test_free_axis_accepts_collinear_keypoints_on_the_axis() -> None:
    rng = np.random.default_rng(4)
    T_true = random_pose(rng)
    P_I = np.array([[0, 0, 0.0], [0, 0, 0.03], [0, 0, 0.08]])  # on the bit's z axis
    terms = [PointAlign(p, T_true @ p) for p in P_I]
    with pytest.raises(GroundingError) as err:
        solve(terms)  # rotation about the line is undetermined and not declared
    assert err.value.reason == "degenerate"
    assert "rotation about" in str(err.value)
    res = solve([*terms, OrientationAlign(T_true.rotation, free_axis="z")])
    for p in P_I:  # the constrained components: points on the axis land on their targets
        np.testing.assert_allclose(res.T_W_I @ p, T_true @ p, atol=1e-9)


def test_sign_free_axes_accept_any_pose_on_the_symmetry_set() -> None:
    rng = np.random.default_rng(5)
    T_true = random_pose(rng)
    Rt = T_true.rotation
    terms = [
        PointAlign((0, 0, 0), T_true.translation),
        AxisAlign((0, 0, 1), -Rt[:, 2], sign_aware=False),  # flipped target: still a solution
        AxisAlign((1, 0, 0), Rt[:, 0], sign_aware=False),
    ]
    res = solve(terms)
    R = res.T_W_I.rotation
    assert abs(R[:, 2] @ Rt[:, 2]) == pytest.approx(1.0, abs=1e-12)
    assert abs(R[:, 0] @ Rt[:, 0]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(res.T_W_I.translation, T_true.translation, atol=1e-9)


def test_point_on_plane_contact_is_satisfied() -> None:
    rng = np.random.default_rng(6)
    T_true = random_pose(rng)
    a, b, c = np.array([0, 0, 0.0]), np.array([0.05, 0, 0]), np.array([0.0, 0.04, 0.01])
    n_W = T_true.rotation @ np.array([0.0, 0.3, 1.0]) / np.linalg.norm([0.0, 0.3, 1.0])
    terms = [
        PointAlign(a, T_true @ a),
        PointAlign(b, T_true @ b),
        PointOnPlane(c, T_true @ c + 0.2 * np.cross(n_W, T_true.rotation[:, 0]), n_W),
    ]
    res = solve(terms)
    assert res.cost < 1e-8
    assert abs(n_W @ (res.T_W_I @ c - T_true @ c)) < 1e-7
    assert res.terms[2].translation_error_m < 1e-7


def test_orientation_align_full_and_frame_align_with_points() -> None:
    rng = np.random.default_rng(7)
    T_true = random_pose(rng)
    terms = [
        PointAlign((0.01, 0.02, 0.03), T_true @ np.array([0.01, 0.02, 0.03])),
        OrientationAlign(T_true),
    ]
    d_m, d_rad = solve(terms).T_W_I.distance(T_true)
    assert d_m < 1e-9 and d_rad < 1e-9
    res = solve([FrameAlign(T_true), PointAlign((0, 0, 0.1), T_true @ np.array([0, 0, 0.1]))])
    assert res.method == "cold" and res.iterations <= 2
    assert max(res.T_W_I.distance(T_true)) < 1e-9


# ---- exact / warm ---------------------------------------------------------------------------
def test_single_frame_align_is_exact_without_iterating() -> None:
    T = random_pose(np.random.default_rng(8))
    res = solve([FrameAlign(T, weight=3.0, name="fixture")])
    assert res.method == "exact" and res.iterations == 0 and res.cost == 0.0
    assert res.T_W_I.allclose(T, atol=0.0)
    assert res.terms[0].name == "fixture" and res.terms[0].translation_error_m == 0.0


def test_warm_start_from_nearby_pose_is_a_single_local_solve() -> None:
    rng = np.random.default_rng(9)
    T_true = random_pose(rng)
    terms = keypoint_terms(rng, T_true, 5) + axis_terms(rng, T_true, sign_aware=False)
    T_prev = T_true @ SE3.exp([0.004, -0.003, 0.002, 0.03, -0.02, 0.05])
    res = solve(terms, warm_start=T_prev)
    assert res.method == "warm" and res.n_starts == 1 and res.converged
    assert 1 <= res.iterations <= 10
    assert max(res.T_W_I.distance(T_true)) < 1e-6


def test_warm_start_at_a_stationary_point_falls_back_to_cold() -> None:
    T_true = random_pose(np.random.default_rng(10))
    R = T_true.rotation
    terms = [
        PointAlign((0, 0, 0), T_true.translation),
        AxisAlign((0, 0, 1), R[:, 2]),
        AxisAlign((1, 0, 0), R[:, 0]),
    ]
    # Rotated by π about y both axes are antipodal: zero gradient, the cost maximum.
    T_flip = T_true @ SE3.exp([0, 0, 0, 0, np.pi, 0])
    res = solve(terms, warm_start=T_flip)
    assert res.method == "cold" and res.n_starts >= 2
    assert max(res.T_W_I.distance(T_true)) < 1e-6


def test_noisy_keypoints_solution_is_within_the_noise_level() -> None:
    rng = np.random.default_rng(11)
    sigma_m = 5e-4
    for _ in range(5):
        T_true = random_pose(rng)
        terms = keypoint_terms(rng, T_true, 8, noise_m=sigma_m)
        res = solve(terms, tolerance=1.0)
        d_m, d_rad = res.T_W_I.distance(T_true)
        assert d_m < 3 * sigma_m and d_rad < 3 * sigma_m / 0.03
        # The truth is feasible, so the optimum cannot be worse than it.
        truth_cost = sum(t.weight * term_value(t, T_true) for t in terms)
        assert res.cost <= truth_cost
        warm = solve(terms, warm_start=T_true, tolerance=1.0)
        assert warm.method == "warm" and warm.cost == pytest.approx(res.cost, rel=1e-9)


# ---- degenerate / failing inputs ---------------------------------------------------------------
def test_all_weights_zero_raises() -> None:
    with pytest.raises(GroundingError, match="all residual weights are zero") as err:
        solve([PointAlign((0, 0, 0), (1, 0, 0), weight=0.0)])
    assert err.value.reason == "all_weights_zero"
    assert isinstance(err.value, CostreamError)
    with pytest.raises(GroundingError, match="no residual terms"):
        solve([])


def test_axis_terms_only_leave_translation_free() -> None:
    with pytest.raises(GroundingError, match="translation along") as err:
        solve([OrientationAlign(np.eye(3))])
    assert err.value.reason == "degenerate" and err.value.result is not None


def test_inconsistent_terms_name_the_failing_term() -> None:
    terms = [
        FrameAlign(SE3.identity(), name="fixture_a"),
        FrameAlign(SE3.from_translation([0.05, 0, 0]), weight=2.0, name="fixture_b"),
    ]
    with pytest.raises(GroundingError, match="fixture_a") as err:
        solve(terms)
    e = err.value
    assert e.reason == "cost_above_tolerance" and e.term == "fixture_a"
    # The weighted mean is the least-squares compromise: x = 2/3 · 5 cm.
    assert e.result is not None
    assert e.result.T_W_I.translation[0] == pytest.approx(0.05 * 2 / 3, abs=1e-9)


def test_invalid_term_inputs_raise_value_error() -> None:
    with pytest.raises(ValueError, match="non-zero direction"):
        AxisAlign((0, 0, 0), (0, 0, 1))
    with pytest.raises(ValueError, match="weight"):
        PointAlign((0, 0, 0), (0, 0, 0), weight=-1.0)
    with pytest.raises(ValueError, match="not a rotation"):
        OrientationAlign(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="free_axis"):
        OrientationAlign(np.eye(3), free_axis="w")  # type: ignore[arg-type]


# ---- residual library -----------------------------------------------------------------------
def all_term_kinds(rng: np.random.Generator) -> list:
    def u() -> np.ndarray:
        v = rng.normal(size=3)
        return v / np.linalg.norm(v)

    T = random_pose(rng)
    p, q = rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.5, 0.5, 3)
    return [
        PointAlign(p, q),
        Standoff(p, q, u(), distance_m=0.03),
        PointOnPlane(p, q, u()),
        AxisAlign(u(), u(), sign_aware=True),
        AxisAlign(u(), u(), sign_aware=False),
        OrientationAlign(T.rotation),
        OrientationAlign(T.rotation, free_axis="x"),
        OrientationAlign(T.rotation, free_axis="z"),
        FrameAlign(T),
    ]


@pytest.mark.parametrize("index", range(9))
def test_casadi_gradient_matches_finite_differences_of_numpy_evaluator(index: int) -> None:
    rng = np.random.default_rng(100 + index)
    term = all_term_kinds(rng)[index]
    T = random_pose(rng)
    f = evaluator([term])
    f.set_params(pack_params([term]))
    c, g, H = f(T.rotation, T.translation)
    assert c == pytest.approx(term_value(term, T), rel=1e-12, abs=1e-15)
    grad = 2.0 * g  # d||r||²/dδ = 2 Jᵀ r

    def J_at(delta: np.ndarray) -> float:
        scaled = np.concatenate([LENGTH_SCALE_M * delta[:3], delta[3:]])
        return term_value(term, T @ SE3.exp(scaled))

    h = 1e-6
    fd = np.array([(J_at(h * e) - J_at(-h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-7 * (1 + np.abs(grad).max()))
    assert np.abs(grad).max() > 1e-3  # a random pose is not a stationary point
    # H = JᵀJ: symmetric positive semi-definite, with Jᵀr = g consistent (Cauchy–Schwarz).
    np.testing.assert_allclose(H, H.T, atol=1e-12)
    assert np.linalg.eigvalsh(H).min() > -1e-9
    assert g @ g <= c * np.trace(H) * (1 + 1e-9)


def test_weights_normalise_one_centimetre_against_one_radian() -> None:
    T = SE3.identity()
    assert term_value(PointAlign((0, 0, 0), (0.01, 0, 0)), T) == pytest.approx(1.0)
    th = 1e-3
    R_th = SE3.exp([0, 0, 0, th, 0, 0]).rotation
    for term in (
        AxisAlign((0, 0, 1), R_th[:, 2]),
        AxisAlign((0, 0, 1), R_th[:, 2], sign_aware=False),
        OrientationAlign(R_th),
        OrientationAlign(R_th, free_axis="y"),
    ):
        assert term_value(term, T) == pytest.approx(th**2, rel=1e-5)
    assert term_value(FrameAlign(SE3(R_th, [0.01, 0, 0])), T) == pytest.approx(1 + th**2, rel=1e-6)


def test_casadi_function_is_built_once_per_structure() -> None:
    rng = np.random.default_rng(12)
    a = keypoint_terms(rng, random_pose(rng), 4)
    b = keypoint_terms(rng, random_pose(rng), 4)
    assert evaluator(a) is evaluator(b)
    assert evaluator(a).function is evaluator(b).function
    assert evaluator(a) is not evaluator(a[:3])
    c = [AxisAlign((0, 0, 1), (0, 0, 1), sign_aware=False)]
    assert evaluator(c) is not evaluator([AxisAlign((0, 0, 1), (0, 0, 1))])


def test_importing_grounding_does_not_import_casadi() -> None:
    code = "import sys, costream_plan.grounding; print('casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_solve_is_deterministic_and_global_stage_works_without_closed_form() -> None:
    rng = np.random.default_rng(13)
    T_true = random_pose(rng)
    terms = keypoint_terms(rng, T_true, 4, noise_m=5e-4) + axis_terms(rng, T_true, False)
    a, b = solve(terms, tolerance=1.0), solve(terms, tolerance=1.0)
    assert np.array_equal(a.T_W_I.matrix(), b.T_W_I.matrix()) and a.cost == b.cost
    sampled = solve(terms, tolerance=1.0, closed_form_start=False, n_starts=6)
    assert sampled.n_starts == 6 and sampled.cost == pytest.approx(a.cost, rel=1e-9)
    only = solve(terms, tolerance=1.0, closed_form_start=False, n_starts=0)
    assert only.n_starts == 1
    with pytest.raises(ValueError, match="n_starts"):
        solve(terms, n_starts=-1)


@pytest.mark.parametrize(("symmetry", "start_deg", "want_deg"), [(90.0, 9.0, 0.0),
                         (90.0, 50.0, 90.0), (180.0, 100.0, 180.0), (None, 9.0, 9.0)])  # fmt: skip
def test_free_turn_lands_on_the_targets_symmetric_turns(symmetry, start_deg, want_deg) -> None:
    """A turn left free about a square (rectangular) slot's axis lands on a multiple of 90
    (180) deg from the slot's sides, the least turn from where the tool is; a round bore's
    stays where the tool is."""
    from costream_plan.symmetry import turn_deg

    R_slot = SE3.from_rpy_deg([0, 0, 0], [180.0, 0.0, 20.0]).rotation
    mouth = np.array([0.5, 0.1, 0.05])
    terms = [
        PointAlign((0, 0, 0), mouth, name="mouth"),
        OrientationAlign(R_slot, free_axis="z", turn_symmetry_deg=symmetry, weight=0.1),
    ]
    warm = SE3.from_translation(mouth + 0.01) @ SE3.from_rotation(
        R_slot @ SE3.from_rpy_deg([0, 0, 0], [0, 0, start_deg]).rotation
    )
    res = solve(terms, warm_start=warm)
    off = (turn_deg(R_slot, res.T_W_I.rotation) - want_deg + 180.0) % 360.0 - 180.0
    assert off == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(res.T_W_I.rotation[:, 2], R_slot[:, 2], atol=1e-8)
    np.testing.assert_allclose(res.T_W_I.translation, mouth, atol=1e-8)


def test_turn_symmetry_needs_a_free_axis() -> None:
    with pytest.raises(ValueError, match="turn_symmetry_deg"):
        OrientationAlign(np.eye(3), turn_symmetry_deg=90.0)
    with pytest.raises(ValueError, match="turn_symmetry_deg"):
        OrientationAlign(np.eye(3), free_axis="z", turn_symmetry_deg=0.0)
