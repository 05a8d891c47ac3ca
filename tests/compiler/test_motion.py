"""Tests of the predictive behaviour: timing, templates, sampled motion, keypoint tracks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from costream_compiler.motion.keypoint_tracks import (
    KeypointTracks,
    TrackFileError,
    lift_tracks,
    load_tracks,
    save_tracks,
    synthesize_tracks,
)
from costream_compiler.motion.templates import (
    build,
    coverage,
    coverage_waypoints_xy,
    guarded_descent,
    insertion,
    template_parameters,
)
from costream_compiler.motion.timing import (
    MotionLimits,
    min_jerk_duration,
    min_jerk_path,
)
from costream_compiler.motion.trajectory import Motion
from costream_plan.quat import qangle, qconj, qlog, qmul
from costream_plan.se3 import SE3
from costream_plan.trajectory import SampledTrajectory

ROOT = Path(__file__).resolve().parents[2]
LIMITS = MotionLimits(0.25, 1.0, 1.0, 4.0)
T_A = SE3.from_rpy_deg([0.01, -0.02, -0.05], [180.0, 0.0, 10.0])
T_B = SE3.from_rpy_deg([0.02, 0.01, 0.0], [175.0, 5.0, 40.0])
FAR = SE3.from_rpy_deg([0.3, 0.1, -0.05], [180.0, 0.0, 90.0])


def _rates(m: Motion, dt: float = 1e-3) -> tuple[np.ndarray, ...]:
    """Finite-difference |v|, |a|, |w|, |alpha| on a uniform grid (independent of Motion)."""
    t = np.arange(0.0, m.duration_s + dt, dt)
    P, Q = m.evaluate(t)
    v = np.diff(P, axis=0) / dt
    w_body = qlog(qmul(qconj(Q[:-1]), Q[1:])) / dt
    # spatial angular velocity (same norm as body, but differences must be in one frame)
    from costream_plan.quat import qrotate

    w = qrotate(Q[:-1], w_body)
    a = np.diff(v, axis=0) / dt
    al = np.diff(w, axis=0) / dt
    n = np.linalg.norm
    return n(v, axis=1), n(a, axis=1), n(w, axis=1), n(al, axis=1)


def _assert_within_limits(m: Motion, lim: MotionLimits, slack: float = 0.02) -> None:
    v, a, w, al = _rates(m)
    assert v.max() <= lim.v_max_mps * (1 + slack)
    assert a.max() <= lim.a_max_mps2 * (1 + slack)
    assert w.max() <= lim.w_max_radps * (1 + slack)
    assert al.max() <= lim.alpha_max_radps2 * (1 + slack)


# ---- timing -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("goal", "lim"),
    [
        (T_B, LIMITS),
        (FAR, LIMITS),
        (FAR, MotionLimits(1.7, 13.0, 2.5, 25.0)),
        (SE3.from_rpy_deg([0.01, -0.02, -0.05], [120.0, 30.0, 10.0]), LIMITS),  # pure rotation
    ],
)
def test_min_jerk_segment_respects_limits_with_one_active_and_exact_ends(goal, lim):
    m = build("min_jerk_to", {}, T_A, goal, lim)
    _assert_within_limits(m, lim, slack=1e-3)
    v, a, w, al = _rates(m)
    ratios = [
        v.max() / lim.v_max_mps,
        a.max() / lim.a_max_mps2,
        w.max() / lim.w_max_radps,
        al.max() / lim.alpha_max_radps2,
        lim.min_duration_s / m.duration_s,
    ]
    assert max(ratios) > 0.98  # the duration is the smallest the limits allow
    assert m.start.allclose(T_A, atol=1e-12)
    assert m.end.allclose(goal, atol=1e-12)
    assert m.sample(-1.0).allclose(T_A, atol=1e-12)
    assert m.sample(m.duration_s + 5.0).allclose(goal, atol=1e-12)


def test_min_jerk_closed_form_duration():
    lim = MotionLimits(0.1, 10.0, 10.0, 100.0, min_duration_s=0.0)
    assert min_jerk_duration(0.2, 0.0, lim) == pytest.approx(1.875 * 0.2 / 0.1)
    lim = MotionLimits(10.0, 0.5, 10.0, 100.0, min_duration_s=0.0)
    assert min_jerk_duration(0.2, 0.0, lim) == pytest.approx(np.sqrt(5.7735 * 0.2 / 0.5), 1e-4)
    assert min_jerk_duration(1e-6, 0.0, LIMITS) == LIMITS.min_duration_s  # floor
    with pytest.raises(ValueError, match="v_max_mps"):
        MotionLimits(0.0, 1.0, 1.0, 1.0)


def test_multi_segment_path_is_continuous_in_pose_and_velocity_at_joins():
    wps = [T_A, T_B, FAR, T_A]
    m = min_jerk_path(wps, LIMITS, dwell_s=0.2)
    dt = 1e-4
    for tk in m.knots_s[1:-1]:
        before = m.evaluate(np.array([tk - 2 * dt, tk - dt, tk]))
        after = m.evaluate(np.array([tk, tk + dt, tk + 2 * dt]))
        assert np.allclose(before[0][-1], after[0][0], atol=1e-12)
        v_before = np.linalg.norm(before[0][-1] - before[0][-2]) / dt
        v_after = np.linalg.norm(after[0][1] - after[0][0]) / dt
        assert v_before < 1e-3 and v_after < 1e-3  # rest-to-rest: both sides at rest
    for wp, tk in zip(wps[1:], m.knots_s[[1, 3, 5]], strict=True):
        assert m.sample(tk).allclose(wp, atol=1e-12)
    _assert_within_limits(m, LIMITS, slack=1e-3)


def test_pieces_that_do_not_meet_are_rejected():
    a = build("hold", {"duration_s": 1.0}, T_A, None, LIMITS)
    b = build("hold", {"duration_s": 1.0}, T_B, None, LIMITS)
    with pytest.raises(ValueError, match="do not meet"):
        Motion.concatenate([a, b])
    joined = Motion.concatenate([a, build("min_jerk_to", {}, T_A, T_B, LIMITS), b])
    assert joined.end.allclose(T_B, atol=1e-12)
    assert joined.duration_s == pytest.approx(2.0 + min_jerk_duration(*T_A.distance(T_B), LIMITS))


# ---- templates ---------------------------------------------------------------------
GOAL = SE3.from_rpy_deg([0.0, 0.0, 0.08], [180.0, 0.0, 25.0])
START = SE3.from_rpy_deg([0.0, 0.0, 0.0], [180.0, 0.0, 0.0])
CASES = [
    ("min_jerk_to", {}, FAR),
    ("guarded_descent", {"overshoot_m": 0.01}, GOAL),
    ("insertion", {"depth_m": 0.02}, None),
    ("insertion", {"depth_m": 0.02, "search": "spiral", "search_radius_m": 0.003}, None),
    ("insertion", {"depth_m": 0.02, "search": "wiggle", "wiggle_amplitude_rad": 0.03}, None),
    ("press_and_hold", {"press_depth_m": 0.004, "hold_s": 0.5}, GOAL),
    ("lift", {"height_m": 0.1}, None),
    ("transfer", {"clearance_height_m": 0.05}, FAR),
    ("coverage", {"region_size_m": [0.1, 0.06], "lane_spacing_m": 0.02}, None),
    ("coverage", {"region_size_m": [0.1, 0.06], "lane_spacing_m": 0.02, "pattern": "spiral"}, None),
    ("release_retreat", {"retreat_m": 0.05, "dwell_s": 0.3}, None),
    ("hold", {"duration_s": 0.5}, None),
]


@pytest.mark.parametrize(("name", "params", "goal"), CASES)
def test_templates_start_exactly_respect_limits_and_resample_within_tolerance(name, params, goal):
    m = build(name, params, START, goal, LIMITS)
    assert m.start.allclose(START, atol=1e-12)
    _assert_within_limits(m, LIMITS)
    # Stored samples: linear + slerp interpolation within 0.05 mm / 5e-4 rad everywhere
    # (checked off the 1 ms grid the sampler used).
    traj = m.sampled()
    t = np.linspace(0.0, m.duration_s, 40_001) + 1.7e-5
    P, Q = traj.sample_many(t)
    P_true, Q_true = m.evaluate(t)
    assert np.linalg.norm(P - P_true, axis=1).max() < 5e-5
    assert qangle(Q, Q_true).max() < 5e-4
    assert len(traj) < max(3, m.duration_s * 200)  # far fewer than one per tick


def test_resample_tighter_tolerance_gives_more_samples_and_smaller_error():
    m = build("transfer", {"clearance_height_m": 0.05}, START, FAR, LIMITS)
    fine = m.resample(max_interp_error_m=5e-6, max_interp_error_rad=5e-5)
    assert len(fine.times_s) > 2 * len(m.times_s)
    t = np.linspace(0.0, m.duration_s, 20_001)
    P, _ = fine.sampled().sample_many(t)
    assert np.linalg.norm(P - m.evaluate(t)[0], axis=1).max() < 5e-6


def test_spiral_search_stays_within_radius_and_ends_on_axis():
    R = 0.003
    m = insertion(START, 0.015, LIMITS, search="spiral", search_radius_m=R, search_pitch_m=5e-4)
    P, _ = m.evaluate(np.linspace(0.0, m.duration_s, 20_001))
    r = np.linalg.norm(P[:, :2] - START.translation[:2], axis=1)
    assert r.max() <= R * (1 + 1e-9)
    assert r.max() > 0.99 * R  # it does search out to the radius
    assert np.all(np.diff(P[:, 2]) >= -1e-12)  # progress never reverses
    assert m.end.allclose(
        SE3(START.rotation, START.translation + np.array([0, 0, 0.015])), atol=1e-12
    )
    assert m.labels == ("spiral_search", "center")


def test_wiggle_rotates_within_amplitude_about_task_axes_and_ends_straight():
    A = 0.03
    m = insertion(START, 0.01, LIMITS, search="wiggle", wiggle_amplitude_rad=A, wiggle_cycles=3)
    _, Q = m.evaluate(np.linspace(0.0, m.duration_s, 5001))
    rel = qlog(qmul(Q, qconj(START.quat_wxyz)))  # rotation in I
    assert np.abs(rel[:, :2]).max() <= A * (1 + 1e-9) and np.abs(rel[:, :2]).max() > 0.9 * A
    assert np.abs(rel[:, 2]).max() < 1e-9  # no yaw
    assert m.end.allclose(
        SE3(START.rotation, START.translation + np.array([0, 0, 0.01])), atol=1e-12
    )


def _max_gap_to_path(path_xy: np.ndarray, region: tuple[float, float]) -> float:
    """Largest distance from a grid over the region to the polyline ``path_xy``."""
    lx, ly = region
    gx, gy = np.meshgrid(np.linspace(-lx / 2, lx / 2, 61), np.linspace(-ly / 2, ly / 2, 41))
    g = np.stack([gx.ravel(), gy.ravel()], axis=1)[:, None, :]
    a, b = path_xy[:-1][None], path_xy[1:][None]
    ab = b - a
    s = np.clip(np.sum((g - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-18), 0, 1)
    d = np.linalg.norm(a + s[:, :, None] * ab - g, axis=2).min(axis=1)
    return float(d.max())


@pytest.mark.parametrize(("pattern", "bound"), [("zigzag", 0.5), ("spiral", 2**-0.5)])
def test_coverage_covers_region_with_lane_spacing(pattern, bound):
    region, h = (0.12, 0.07), 0.015
    m = coverage(START, region, h, LIMITS, pattern=pattern, z_m=0.002)
    t = np.linspace(m.knots_s[1], m.duration_s, 40_001)  # after the approach
    P, Q = m.evaluate(t)
    assert np.allclose(P[:, 2], 0.002) and qangle(Q, START.quat_wxyz).max() < 1e-9
    assert np.all(np.abs(P[:, 0]) <= region[0] / 2 + 1e-12)
    assert np.all(np.abs(P[:, 1]) <= region[1] / 2 + 1e-12)
    k0 = int(np.searchsorted(m.times_s, m.knots_s[1]))
    assert _max_gap_to_path(m.pos[k0:, :2], region) <= bound * h + 1e-4
    # coarser spacing leaves larger gaps: the spacing is what sets coverage
    xy = coverage_waypoints_xy(region, 2 * h, pattern)
    assert len(xy) < len(coverage_waypoints_xy(region, h, pattern))


def test_guarded_descent_crosses_goal_slowly_and_overshoots():
    m = guarded_descent(START, GOAL, LIMITS, overshoot_m=0.01, max_contact_speed_mps=0.02)
    assert m.end.translation == pytest.approx(GOAL.translation + np.array([0, 0, 0.01]), abs=1e-12)
    t = np.linspace(0.0, m.duration_s, 20_001)
    P, _ = m.evaluate(t)
    k = int(np.argmin(np.abs(P[:, 2] - GOAL.translation[2])))
    v_goal = np.linalg.norm(P[k + 1] - P[k - 1]) / (t[k + 1] - t[k - 1])
    assert v_goal <= 0.02 * 1.01
    assert np.allclose(P[:, :2], 0.0, atol=1e-12)  # straight along task z
    with pytest.raises(ValueError, match="off the goal's z axis"):
        guarded_descent(SE3.from_translation([0.02, 0, 0]), GOAL, LIMITS)
    with pytest.raises(ValueError, match="behind"):
        guarded_descent(GOAL, START, LIMITS)


def test_press_hold_lift_transfer_release_geometry():
    m = build("press_and_hold", {"press_depth_m": 0.004, "hold_s": 0.5}, START, GOAL, LIMITS)
    assert m.labels == ("approach", "press", "hold")
    assert m.knots_s[-1] - m.knots_s[-2] == pytest.approx(0.5)
    pressed = SE3(GOAL.rotation, GOAL.translation + np.array([0, 0, 0.004]))
    assert m.sample(m.knots_s[-2]).allclose(pressed, atol=1e-12) and m.end.allclose(pressed)

    up = np.array([0.0, 0.6, -0.8])
    m = build("lift", {"height_m": 0.1, "axis_W_in_I": list(up)}, START, None, LIMITS)
    assert m.end.translation == pytest.approx(START.translation + 0.1 * up, abs=1e-12)

    m = build("transfer", {"clearance_height_m": 0.05}, START, FAR, LIMITS)
    P, _ = m.evaluate(np.linspace(0, m.duration_s, 5001))
    assert (-P[:, 2]).max() == pytest.approx(max(-START.translation[2], -FAR.translation[2]) + 0.05)
    assert m.end.allclose(FAR, atol=1e-12)

    m = build("release_retreat", {"retreat_m": 0.05, "dwell_s": 0.3}, START, None, LIMITS)
    assert m.sample(0.29).allclose(START, atol=1e-12)
    assert m.end.translation == pytest.approx(START.translation - np.array([0, 0, 0.05]), abs=1e-12)


def test_build_errors_name_the_problem():
    with pytest.raises(ValueError, match="valid: min_jerk_to, guarded_descent, insertion"):
        build("screw", {}, START, GOAL, LIMITS)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"missing parameter.*depth_m"):
        build("insertion", {}, START, None, LIMITS)
    with pytest.raises(ValueError, match=r"unknown parameter.*speed.*accepted: depth_m"):
        build("insertion", {"depth_m": 0.01, "speed": 2}, START, None, LIMITS)
    with pytest.raises(ValueError, match="needs a goal pose"):
        build("transfer", {"clearance_height_m": 0.05}, START, None, LIMITS)
    with pytest.raises(ValueError, match="unknown search pattern"):
        build("insertion", {"depth_m": 0.01, "search": "circle"}, START, None, LIMITS)
    assert "search_radius_m" in template_parameters("insertion")


# ---- samples, JSON, fast evaluator ----------------------------------------------------
def test_json_round_trip_is_stable_and_rounded():
    m = build("transfer", {"clearance_height_m": 0.05}, START, FAR, LIMITS)
    j = m.to_json()
    assert set(j) == {"t", "pos", "quat_wxyz"}
    assert all(round(v, 9) == v for v in j["t"])
    text = json.dumps(j)
    m2 = Motion.from_json(json.loads(text))
    j2 = m2.to_json()
    assert len(j2["t"]) == len(j["t"])
    for key in j:  # re-reading renormalises quaternions: equal to the last digit or so
        assert np.allclose(j2[key], j[key], atol=3e-9, rtol=0)
    assert m2.end.distance(FAR)[0] < 1e-8 and m2.duration_s == pytest.approx(m.duration_s)
    with pytest.raises(ValueError, match="misses key"):
        Motion.from_json({"t": [0.0]})


def test_sampled_trajectory_matches_vectorised_and_velocity():
    m = build("min_jerk_to", {}, START, FAR, LIMITS)
    traj = SampledTrajectory(m.times_s, m.pos, m.quat_wxyz)
    ts = np.linspace(-0.5, m.duration_s + 0.5, 997)
    P, Q = traj.sample_many(ts)
    for i in range(0, len(ts), 7):  # increasing, then a jump back (bisect path)
        p, q = traj.sample(float(ts[i]))
        assert np.allclose(p, P[i], atol=1e-12) and qangle(q, Q[i]) < 1e-9
    p, q = traj.sample(0.3)
    assert np.allclose(p, P[np.argmin(np.abs(ts - 0.3))], atol=1e-3)
    v, w = traj.velocity(0.5 * m.duration_s)
    p1, _ = traj.sample(0.5 * m.duration_s + 1e-4)
    p0, _ = traj.sample(0.5 * m.duration_s - 1e-4)
    assert np.allclose(v, (p1 - p0) / 2e-4, atol=1e-3)
    assert np.linalg.norm(w) > 0.0
    assert traj.sample_se3(-1.0).allclose(START, atol=1e-9)
    with pytest.raises(ValueError, match="increase strictly"):
        SampledTrajectory([0.0, 0.0], np.zeros((2, 3)), [[1, 0, 0, 0]] * 2)


def test_motion_figures():
    m = build("lift", {"height_m": 0.1}, START, None, LIMITS)
    assert m.path_length_m == pytest.approx(0.1, rel=1e-6)
    assert m.peak_linear_speed_mps <= LIMITS.v_max_mps * 1.001
    assert m.peak_angular_speed_radps < 1e-9
    assert len(m.poses) == len(m.times_s)


def test_compiler_motion_does_not_import_mujoco():
    code = (
        "import sys, costream_compiler.motion.templates, costream_compiler.motion.keypoint_tracks;"
        "assert 'mujoco' not in sys.modules and 'scipy' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ---- keypoint tracks ---------------------------------------------------------------
KEYPOINTS = np.array(
    [
        [0.05, 0, 0],
        [-0.05, 0, 0],
        [0, 0.04, 0],
        [0, -0.04, 0.02],
        [0, 0, 0.15],
        [0.03, 0.03, 0.08],
        [0.04, -0.02, 0.12],
        [-0.03, 0.03, 0.05],
    ]
)
T_W_OBJ0 = SE3.from_rpy_deg([0.5, 0.0, 0.3], [0.0, 0.0, 20.0])
T_W_I = SE3.from_rpy_deg([0.5, 0.0, 0.2], [180.0, 0.0, 0.0])
T_OBJ_TCP = SE3.from_translation([0.0, 0.0, 0.05])


def _known_motion(t: float) -> SE3:
    return SE3.exp([0.05 * t, 0.02 * t, -0.1 * t, 0.05 * t, 0.0, 0.3 * t])


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_track_lifting_recovers_known_motion_despite_occlusion_and_outliers(seed):
    noise = 0.001
    ts = np.linspace(0.0, 2.0, 41)
    tracks = synthesize_tracks(
        _known_motion,
        KEYPOINTS,
        T_W_OBJ0,
        ts,
        noise_m=noise,
        occlusion_fraction=0.3,
        outlier_fraction=0.1,
        seed=seed,
    )
    assert 0.6 < tracks.visible.mean() < 0.8
    m = lift_tracks(tracks, T_W_I, T_W_OBJ0, T_OBJ_TCP)
    err = np.array(
        [
            (T_W_I.inverse() @ _known_motion(t) @ T_W_OBJ0 @ T_OBJ_TCP).distance(m.sample(t))
            for t in ts
        ]
    )
    assert np.median(err[:, 0]) < 2 * noise and err[:, 0].max() < 3 * noise
    assert np.degrees(err[:, 1]).max() < 3.0
    # without robust fitting (threshold so large every point is an inlier) it fails
    bad = lift_tracks(tracks, T_W_I, T_W_OBJ0, T_OBJ_TCP, inlier_threshold_m=1.0)
    bad_err = max(
        (T_W_I.inverse() @ _known_motion(t) @ T_W_OBJ0 @ T_OBJ_TCP).distance(bad.sample(t))[0]
        for t in ts
    )
    assert bad_err > 3 * noise


def test_track_lifting_time_scaling_respects_speed_limit():
    ts = np.linspace(0.0, 1.0, 21)
    tracks = synthesize_tracks(_known_motion, KEYPOINTS, T_W_OBJ0, ts)
    slow = MotionLimits(0.02, 1.0, 0.1, 1.0)
    m = lift_tracks(tracks, T_W_I, T_W_OBJ0, limits=slow, half_window=0)
    v = np.linalg.norm(np.diff(m.pos, axis=0), axis=1) / np.diff(m.times_s)
    assert v.max() <= 0.02 * (1 + 1e-6) and m.duration_s > 1.0


def test_example_track_file_lifts_to_its_documented_motion():
    sys.path.insert(0, str(ROOT / "examples" / "tracks"))
    try:
        import make_tracks as mk
    finally:
        sys.path.pop(0)
    tracks = load_tracks(ROOT / "examples" / "tracks" / "drill_insert_tracks.json")
    assert tracks.n_frames <= 60 and tracks.n_points <= 6
    T_W_I_hole = SE3.from_rpy_deg([0.55, 0.05, 0.15], [180, 0, 0])
    m = lift_tracks(tracks, T_W_I_hole, mk.T_W_DRILL0)
    for t in mk.TIMES_S:
        d_m, d_rad = (T_W_I_hole.inverse() @ mk.drill_insert_motion(t) @ mk.T_W_DRILL0).distance(
            m.sample(t)
        )
        assert d_m < 1.5e-3 and d_rad < np.radians(2.0)
    assert m.end.translation == pytest.approx([0, 0, 0], abs=1.5e-3)


def _write(tmp_path: Path, doc: dict, name: str = "tracks.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def _good_doc() -> dict:
    ts = np.linspace(0, 1, 5)
    tr = synthesize_tracks(_known_motion, KEYPOINTS[:4], T_W_OBJ0, ts)
    return {
        "t_s": tr.t_s.tolist(),
        "points_m": tr.points_m.tolist(),
        "visible": tr.visible.tolist(),
    }


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["points_m"][0].__setitem__(0, [1.0, 2.0]), r"points_m must be a \(T, N, 3\)"),
        (
            lambda d: d.update(points_m=[f[:, :2].tolist() for f in np.array(d["points_m"])]),
            r"points_m has shape \(5, 4, 2\); expected \(T, N, 3\)",
        ),
        (
            lambda d: d["points_m"][2].__setitem__(1, [float("nan")] * 3),
            "NaN/inf at visible entry: frame 2, point 1",
        ),
        (
            lambda d: d["visible"][3].__setitem__(slice(0, 2), [False, False]),
            r"frame 3 \(t = 0.7500 s\) has 2 visible points; need at least 3",
        ),
        (
            lambda d: d["points_m"][1].__setitem__(2, [1e300, 0.0, 0.0]),
            r"points_m at frame 1, point 2 is \[1e\+300, 0.0, 0.0\] m; every coordinate",
        ),
        (lambda d: d["t_s"].__setitem__(2, d["t_s"][1]), r"t_s must increase strictly: t_s\[2\]"),
        (lambda d: d.pop("t_s"), "missing key.*t_s"),
        (lambda d: d.update(visible=[[True] * 3] * 5), r"visible has shape \(5, 3\)"),
    ],
)
def test_bad_track_files_give_clear_errors(tmp_path, mutate, message):
    doc = _good_doc()
    mutate(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(TrackFileError, match=message) as exc:
        load_tracks(path)
    assert str(path) in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_track_file_io_errors_and_npz_round_trip(tmp_path):
    with pytest.raises(TrackFileError, match="no such file"):
        load_tracks(tmp_path / "missing.json")
    (tmp_path / "t.csv").write_text("1,2,3")
    with pytest.raises(TrackFileError, match=r"valid: \.json, \.npz"):
        load_tracks(tmp_path / "t.csv")
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(TrackFileError, match="not valid JSON"):
        load_tracks(tmp_path / "broken.json")
    tr = KeypointTracks.from_arrays(**{k: np.array(v) for k, v in _good_doc().items()})
    save_tracks(tr, tmp_path / "t.npz")
    save_tracks(tr, tmp_path / "t.json")
    for name in ("t.npz", "t.json"):
        back = load_tracks(tmp_path / name)
        assert np.allclose(back.points_m, tr.points_m, atol=1e-6, equal_nan=True)
        assert np.array_equal(back.visible, tr.visible)
