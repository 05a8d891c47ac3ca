"""The composer against poses computed by hand with :class:`SE3`.

The reference used throughout (independent of the composer's own code path)::

    T_W_nom = T_W_I · T_I_traj(t)
    T_W_F   = (R_W_F, p_W_nom)                  the composition frame's axes, at the TCP
    C_F     = T_W_F⁻¹ · T_W_nom · ΔT · T_W_nom⁻¹ · T_W_F   the residual seen in F
    ξ_F     = [t(C_F), rotvec(R(C_F))]          how far the TCP moves, how it turns
    ξ_F'    = clamp(P ξ_F)                      owned axes, translation / rotation norms
    T_W_cmd = T_W_F · (Rot(ξ_F'_r), ξ_F'_t) · T_W_F⁻¹ · T_W_nom

with ``R_W_F = R_W_I`` (task), ``R_W_nom · R_tcp_tool`` (tool) or the identity (world).
With every axis owned and loose bounds this is exactly ``T_W_cmd = T_W_I · T_I_traj · ΔT``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from costream_plan.model import Stage
from costream_plan.se3 import SE3, so3_exp
from costream_runtime.composer import Composer, Stamped, owned_motion
from tests.plan_builders import axes_of, stage_dict, to_stage

ALL = [True] * 6
LATERAL = [True, True, False, False, False, False]  # x, y only
FRAMES = ("task", "tool", "world")


def _random_pose(rng: np.random.Generator, scale_m: float = 0.5) -> SE3:
    w = rng.normal(size=3)
    w *= rng.uniform(0.1, 2.5) / np.linalg.norm(w)
    return SE3(so3_exp(w), rng.uniform(-scale_m, scale_m, size=3))


def _small_pose(rng: np.random.Generator, t_m: float, r_rad: float) -> SE3:
    """A residual with translation norm ``t_m`` and rotation angle ``r_rad``."""
    u = rng.normal(size=3)
    w = rng.normal(size=3)
    return SE3(so3_exp(w / np.linalg.norm(w) * r_rad), u / np.linalg.norm(u) * t_m)


def make_stage(
    *,
    anchor: SE3,
    samples: list[SE3],
    times_s: list[float] | None = None,
    frame: str = "task",
    residual_axes: list[bool] | None = None,
    max_residual_m: float = 10.0,
    max_residual_rad: float = 3.0,
    fallback: dict[str, str] | None = None,
    staleness_s: dict[str, float] | None = None,
    T_tool_tcp: SE3 | None = None,
) -> Stage:
    """The compiled insert stage with this anchor, motion and composition (no residual
    slew: the residual is applied at once, so each tick shows the equation)."""
    times = times_s if times_s is not None else [float(i) for i in range(len(samples))]
    d = stage_dict("insert")
    d["anchor"] = anchor.as_dict(ndigits=15)
    d["T_tool_tcp"] = (T_tool_tcp or SE3.identity()).as_dict(ndigits=15)
    d["motion"] |= {
        "t": times,
        "pos": [list(T.translation) for T in samples],
        "quat_wxyz": [list(T.quat_wxyz) for T in samples],
    }
    d["composition"] |= {
        "frame": frame,
        "fallback": fallback or {"anchor": "hold_last", "motion": "hold_pose", "residual": "zero"},
        "staleness_s": staleness_s or {"anchor": 1e9, "motion": 0.05, "residual": 0.2},
        "residual_rate": None,
    }
    d["composition"]["owned"]["residual"] = axes_of(
        residual_axes if residual_axes is not None else ALL
    )
    d["bounds"] |= {
        "residual_translation_m": max_residual_m,
        "residual_rotation_rad": max_residual_rad,
    }
    return to_stage(d)


def _T_W_F(frame: str, T_W_I: SE3, T_W_nom: SE3, T_tool_tcp: SE3) -> SE3:
    """The composition frame: its axes, with the (nominal) TCP as origin."""
    if frame == "task":
        R = T_W_I.rotation
    elif frame == "tool":
        R = T_W_nom.rotation @ T_tool_tcp.inverse().rotation
    else:
        R = np.eye(3)
    return SE3(R, T_W_nom.translation)


def _xi_of(C: SE3) -> np.ndarray:
    return np.concatenate([C.translation, Rotation.from_matrix(C.rotation).as_rotvec()])


def _pose_of(xi: Any) -> SE3:
    """The correction ``ξ = [t, rotvec]``: turn about the origin, then move by ``t``."""
    xi = np.asarray(xi, dtype=float)
    return SE3(Rotation.from_rotvec(xi[3:]).as_matrix(), xi[:3])


def _clamp(xi: np.ndarray, max_m: float, max_rad: float) -> np.ndarray:
    xi = xi.copy()
    for sl, lim in ((slice(0, 3), max_m), (slice(3, 6), max_rad)):
        n = np.linalg.norm(xi[sl])
        if n > lim:
            xi[sl] *= lim / n
    return xi


def expected_cmd(stage: Stage, T_W_I: SE3, T_I_traj: SE3, residual: SE3) -> SE3:
    """The hand-computed command (see the module docstring)."""
    comp, b = stage.composition, stage.bounds
    T_tool_tcp = stage.T_tool_tcp.to_se3()
    T_W_nom = T_W_I @ T_I_traj
    T_W_F = _T_W_F(comp.frame, T_W_I, T_W_nom, T_tool_tcp)
    C_F = T_W_F.inverse() @ T_W_nom @ residual @ T_W_nom.inverse() @ T_W_F
    xi = _xi_of(C_F) * np.asarray(comp.owned.mask("residual"), float)
    xi = _clamp(xi, b.residual_translation_m, b.residual_rotation_rad)
    return T_W_F @ _pose_of(xi) @ T_W_F.inverse() @ T_W_nom


def _assert_pose(T: SE3, U: SE3, atol: float = 1e-9) -> None:
    dt, dr = T.distance(U)
    assert dt < atol and dr < atol, f"{T} != {U} (|dt|={dt:.3g} m, |dr|={dr:.3g} rad)"


# ---- the composition equation ----
@pytest.mark.parametrize("frame", FRAMES)
def test_all_axes_owned_gives_the_paper_equation(frame: str) -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        T_W_I, motion = _random_pose(rng), [_random_pose(rng, 0.1) for _ in range(3)]
        stage = make_stage(
            anchor=T_W_I, samples=motion, frame=frame, T_tool_tcp=_random_pose(rng, 0.1)
        )
        comp = Composer(stage)
        dT = _small_pose(rng, 0.004, 0.05)
        out = comp.compose(1.0, 0.0, Stamped(T_W_I, 0.0), Stamped(dT, 0.0))
        _assert_pose(out.T_W_cmd, T_W_I @ motion[1] @ dT)
        _assert_pose(out.T_W_nom, T_W_I @ motion[1])
        assert out.fallbacks == () and not out.safe_stop


@pytest.mark.parametrize("frame", FRAMES)
def test_projection_and_clamping_match_hand_computation(frame: str) -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        T_W_I, motion = _random_pose(rng), [_random_pose(rng, 0.1) for _ in range(2)]
        axes = [bool(b) for b in rng.integers(0, 2, size=6)]
        stage = make_stage(
            anchor=T_W_I,
            samples=motion,
            frame=frame,
            residual_axes=axes,
            max_residual_m=0.003,
            max_residual_rad=0.04,
            T_tool_tcp=_random_pose(rng, 0.1),
        )
        comp = Composer(stage)
        dT = _small_pose(rng, rng.uniform(0.0, 0.01), rng.uniform(0.0, 0.15))
        out = comp.compose(0.5, 0.0, Stamped(T_W_I, 0.0), Stamped(dT, 0.0))
        T_I_traj = motion[0].interpolate(motion[1], 0.5)
        _assert_pose(out.T_W_cmd, expected_cmd(stage, T_W_I, T_I_traj, dT))
        xi = out.residual_twist_F
        assert np.all(xi[~np.asarray(axes)] == 0.0)
        assert np.linalg.norm(xi[:3]) <= 0.003 + 1e-12
        assert np.linalg.norm(xi[3:]) <= 0.04 + 1e-12


@pytest.mark.parametrize("frame", FRAMES)
def test_residual_on_non_owned_axes_has_no_effect(frame: str) -> None:
    rng = np.random.default_rng(3)
    T_W_I = _random_pose(rng)
    motion = [_random_pose(rng, 0.1), _random_pose(rng, 0.1)]
    T_tool_tcp = _random_pose(rng, 0.1)
    stage = make_stage(
        anchor=T_W_I, samples=motion, frame=frame, residual_axes=LATERAL, T_tool_tcp=T_tool_tcp
    )
    T_W_nom = T_W_I @ motion[0]
    T_W_F = _T_W_F(frame, T_W_I, T_W_nom, T_tool_tcp)
    for twist_F in (
        [0, 0, 0.004, 0, 0, 0],
        [0, 0, 0, 0, 0, 0.1],
        [0, 0, 0, 0.05, 0, 0],
        [0, 0, -0.002, 0, 0.03, -0.08],
    ):
        # the TCP correction that is this pure twist when seen in F
        dT = T_W_nom.inverse() @ T_W_F @ _pose_of(twist_F) @ T_W_F.inverse() @ T_W_nom
        assert dT.distance(SE3.identity())[0] + dT.distance(SE3.identity())[1] > 1e-3
        out = Composer(stage).compose(0.0, 0.0, Stamped(T_W_I, 0.0), Stamped(dT, 0.0))
        _assert_pose(out.T_W_cmd, T_W_nom)
        np.testing.assert_allclose(out.residual_twist_F, 0.0, atol=1e-12)
    # and on an owned axis the same machinery moves the command by exactly that twist
    dT = (
        T_W_nom.inverse()
        @ T_W_F
        @ _pose_of([0.002, -0.001, 0, 0, 0, 0])
        @ T_W_F.inverse()
        @ T_W_nom
    )
    out = Composer(stage).compose(0.0, 0.0, Stamped(T_W_I, 0.0), Stamped(dT, 0.0))
    _assert_pose(out.T_W_cmd, T_W_nom @ dT)
    np.testing.assert_allclose(out.residual_twist_F, [0.002, -0.001, 0, 0, 0, 0], atol=1e-12)


def test_task_frame_lateral_residual_moves_along_task_axes() -> None:
    # anchor rotated 90 deg about z: task x is world y; a residual of +2 mm on task x must
    # move the command +2 mm along world y whatever the TCP orientation
    T_W_I = SE3.from_rpy_deg([0.5, 0.1, 0.2], [0, 0, 90])
    T_I_traj = SE3.from_rpy_deg([0.0, 0.0, -0.03], [30, -20, 10])
    stage = make_stage(
        anchor=T_W_I, samples=[T_I_traj], times_s=[0.0], frame="task", residual_axes=LATERAL
    )
    T_W_nom = T_W_I @ T_I_traj
    C_W = SE3.from_translation(T_W_I.rotation @ [0.002, 0.0, 0.0])
    dT = T_W_nom.inverse() @ C_W @ T_W_nom
    out = Composer(stage).compose(0.0, 0.0, Stamped(T_W_I, 0.0), Stamped(dT, 0.0))
    np.testing.assert_allclose(
        out.T_W_cmd.translation - T_W_nom.translation, [0.0, 0.002, 0.0], atol=1e-12
    )
    np.testing.assert_allclose(out.T_W_cmd.rotation, T_W_nom.rotation, atol=1e-12)


@pytest.mark.parametrize("frame", FRAMES)
def test_clamps_translation_and_rotation_norms(frame: str) -> None:
    rng = np.random.default_rng(4)
    T_W_I, T_I_traj, T_tool_tcp = _random_pose(rng), _random_pose(rng, 0.1), _random_pose(rng)
    stage = make_stage(
        anchor=T_W_I,
        samples=[T_I_traj],
        times_s=[0.0],
        frame=frame,
        max_residual_m=0.01,
        max_residual_rad=0.2,
        T_tool_tcp=T_tool_tcp,
    )
    T_W_nom = T_W_I @ T_I_traj
    T_W_F = _T_W_F(frame, T_W_I, T_W_nom, T_tool_tcp)

    def in_tcp(C_F: SE3) -> SE3:
        return T_W_nom.inverse() @ T_W_F @ C_F @ T_W_F.inverse() @ T_W_nom

    # pure translation of 50 mm along (3, 4, 0)/5 in F -> 10 mm along the same direction
    out = Composer(stage).compose(
        0.0, 0.0, Stamped(T_W_I, 0.0), Stamped(in_tcp(SE3.from_translation([0.03, 0.04, 0.0])), 0.0)
    )
    _assert_pose(
        out.T_W_cmd, T_W_F @ SE3.from_translation([0.006, 0.008, 0.0]) @ T_W_F.inverse() @ T_W_nom
    )
    # pure rotation of 0.6 rad about (0, 0.6, 0.8) in F -> 0.2 rad about the same axis
    axis = np.array([0.0, 0.6, 0.8])
    out = Composer(stage).compose(
        0.0, 0.0, Stamped(T_W_I, 0.0), Stamped(in_tcp(_pose_of([0, 0, 0, *(0.6 * axis)])), 0.0)
    )
    np.testing.assert_allclose(out.residual_twist_F, [0, 0, 0, *(0.2 * axis)], atol=1e-12)
    _assert_pose(
        out.T_W_cmd, T_W_F @ _pose_of([0, 0, 0, *(0.2 * axis)]) @ T_W_F.inverse() @ T_W_nom
    )
    # a residual within the bounds is not scaled
    small = _pose_of([0.001, 0.002, -0.003, 0.05, -0.02, 0.1])
    out = Composer(stage).compose(0.0, 0.0, Stamped(T_W_I, 0.0), Stamped(in_tcp(small), 0.0))
    np.testing.assert_allclose(out.residual_twist_F, _xi_of(small), atol=1e-12)


def test_motion_is_interpolated_between_samples() -> None:
    rng = np.random.default_rng(5)
    T_W_I = _random_pose(rng)
    motion = [_random_pose(rng, 0.1) for _ in range(3)]
    times = [0.0, 0.4, 1.4]
    stage = make_stage(anchor=T_W_I, samples=motion, times_s=times)
    comp = Composer(stage)
    assert comp.duration_s == pytest.approx(1.4)
    for t, (a, b, s) in [
        (0.1, (0, 1, 0.25)),
        (0.4, (0, 1, 1.0)),
        (0.9, (1, 2, 0.5)),
        (1.15, (1, 2, 0.75)),
    ]:
        out = comp.compose(t, t, Stamped(T_W_I, t), None)
        _assert_pose(out.T_W_cmd, T_W_I @ motion[a].interpolate(motion[b], s))
    # outside the samples the motion holds its ends
    _assert_pose(comp.compose(-0.5, 0.0, Stamped(T_W_I, 0.0), None).T_W_cmd, T_W_I @ motion[0])
    _assert_pose(comp.compose(5.0, 0.0, Stamped(T_W_I, 0.0), None).T_W_cmd, T_W_I @ motion[2])


# ---- fallbacks ----
def _fallback_stage(**fallback: str) -> tuple[dict[str, Any], SE3, list[SE3]]:
    rng = np.random.default_rng(6)
    T_W_I = _random_pose(rng)
    motion = [_random_pose(rng, 0.1) for _ in range(3)]
    fb = {"anchor": "hold_last", "motion": "hold_pose", "residual": "zero"} | fallback
    stage = make_stage(
        anchor=T_W_I,
        samples=motion,
        fallback=fb,
        staleness_s={"anchor": 0.1, "motion": 0.05, "residual": 0.2},
    )
    return stage, T_W_I, motion


@pytest.mark.parametrize("how", ["missing", "stale"])
def test_anchor_dropped_holds_the_last_valid_anchor(how: str) -> None:
    stage, T_plan, motion = _fallback_stage(anchor="hold_last")
    comp = Composer(stage)
    T_new = SE3.from_translation([0.01, 0.0, 0.0]) @ T_plan  # a fresh re-grounded anchor
    first = comp.compose(0.5, 1.0, Stamped(T_new, 1.0), None)
    assert first.fallbacks == ()
    _assert_pose(first.T_W_cmd, T_new @ motion[0].interpolate(motion[1], 0.5))
    bad = Stamped(None, 1.05) if how == "missing" else Stamped(SE3.identity(), 0.8)
    out = comp.compose(1.5, 1.1, bad, None)
    assert out.fallbacks == ("anchor_stale->hold_last",) and not out.safe_stop
    _assert_pose(out.T_W_cmd, T_new @ motion[1].interpolate(motion[2], 0.5))
    # the anchor within its staleness is used again
    ok = comp.compose(1.5, 1.1, Stamped(T_plan, 1.05), None)
    assert ok.fallbacks == ()
    _assert_pose(ok.T_W_cmd, T_plan @ motion[1].interpolate(motion[2], 0.5))


@pytest.mark.parametrize("how", ["missing", "stale"])
def test_anchor_dropped_with_safe_stop_holds_the_last_command(how: str) -> None:
    stage, T_W_I, _ = _fallback_stage(anchor="safe_stop")
    comp = Composer(stage)
    last = comp.compose(0.5, 1.0, Stamped(T_W_I, 1.0), None).T_W_cmd
    bad = Stamped(None, 1.0) if how == "missing" else Stamped(T_W_I, 0.0)
    out = comp.compose(1.5, 1.5, bad, Stamped(SE3.from_translation([0.003, 0, 0]), 1.5))
    assert out.safe_stop and "anchor_stale->safe_stop" in out.fallbacks
    _assert_pose(out.T_W_cmd, last)
    np.testing.assert_array_equal(out.residual_twist_F, 0.0)


def test_stale_residual_is_zeroed() -> None:
    stage, T_W_I, motion = _fallback_stage(residual="zero")
    comp = Composer(stage)
    dT = SE3.exp([0.002, -0.001, 0.001, 0.02, 0.0, -0.01])
    fresh = comp.compose(0.5, 1.0, Stamped(T_W_I, 1.0), Stamped(dT, 0.9))
    T_I = motion[0].interpolate(motion[1], 0.5)
    _assert_pose(fresh.T_W_cmd, T_W_I @ T_I @ dT)
    # 0.25 s old > staleness 0.2 s: no correction at all
    out = comp.compose(0.5, 1.15, Stamped(T_W_I, 1.15), Stamped(dT, 0.9))
    assert out.fallbacks == ("residual_stale->zero",)
    _assert_pose(out.T_W_cmd, T_W_I @ T_I)
    np.testing.assert_array_equal(out.residual_twist_F, 0.0)
    # a missing residual value is treated the same way
    out = comp.compose(0.5, 1.15, Stamped(T_W_I, 1.15), Stamped(None, 1.15))
    assert out.fallbacks == ("residual_stale->zero",)
    _assert_pose(out.T_W_cmd, T_W_I @ T_I)


def test_stale_residual_holds_the_last_fresh_one() -> None:
    stage, T_W_I, motion = _fallback_stage(residual="hold_last")
    comp = Composer(stage)
    dT = SE3.exp([0.002, -0.001, 0.001, 0.02, 0.0, -0.01])
    comp.compose(0.5, 1.0, Stamped(T_W_I, 1.0), Stamped(dT, 1.0))
    later = SE3.exp([-0.004, 0.0, 0.0, 0.0, 0.1, 0.0])  # arrives too old: must be ignored
    out = comp.compose(1.5, 2.0, Stamped(T_W_I, 2.0), Stamped(later, 1.5))
    assert out.fallbacks == ("residual_stale->hold_last",)
    T_I = motion[1].interpolate(motion[2], 0.5)
    # the held correction is the fresh residual's, in the (task) composition frame's axes
    T_nom0 = T_W_I @ motion[0].interpolate(motion[1], 0.5)
    T_W_F0 = _T_W_F("task", T_W_I, T_nom0, SE3.identity())
    xi_F = _xi_of(T_W_F0.inverse() @ T_nom0 @ dT @ T_nom0.inverse() @ T_W_F0)
    np.testing.assert_allclose(out.residual_twist_F, xi_F, atol=1e-12)
    T_W_nom = T_W_I @ T_I
    T_W_F = _T_W_F("task", T_W_I, T_W_nom, SE3.identity())
    _assert_pose(out.T_W_cmd, T_W_F @ _pose_of(xi_F) @ T_W_F.inverse() @ T_W_nom)


def test_missing_motion_holds_the_last_command() -> None:
    stage, T_W_I, motion = _fallback_stage(motion="hold_pose")
    comp = Composer(stage)
    last = comp.compose(0.5, 1.0, Stamped(T_W_I, 1.0), None).T_W_cmd
    # a NaN motion time yields a NaN sample: the motion is missing for this tick
    out = comp.compose(math.nan, 1.001, Stamped(T_W_I, 1.001), None)
    assert out.fallbacks == ("motion_missing->hold_pose",) and not out.safe_stop
    _assert_pose(out.T_W_cmd, last)
    # and the motion resumes when it is back
    out = comp.compose(1.0, 1.002, Stamped(T_W_I, 1.002), None)
    assert out.fallbacks == ()
    _assert_pose(out.T_W_cmd, T_W_I @ motion[1])


def test_missing_motion_hold_pose_does_not_drift_under_a_residual() -> None:
    stage, T_W_I, _ = _fallback_stage(motion="hold_pose")
    comp = Composer(stage)
    dT = SE3.from_translation([0.001, 0.0, 0.0])
    last = comp.compose(0.5, 1.0, Stamped(T_W_I, 1.0), Stamped(dT, 1.0)).T_W_cmd
    for k in range(1, 6):
        now = 1.0 + 0.001 * k
        out = comp.compose(math.nan, now, Stamped(T_W_I, now), Stamped(dT, now))
    _assert_pose(out.T_W_cmd, last, atol=1e-6)


def test_missing_motion_with_safe_stop() -> None:
    stage, T_W_I, _ = _fallback_stage(motion="safe_stop")
    comp = Composer(stage)
    last = comp.compose(0.5, 1.0, Stamped(T_W_I, 1.0), None).T_W_cmd
    out = comp.compose(
        math.nan, 1.001, Stamped(T_W_I, 1.001), Stamped(SE3.from_translation([0.002, 0, 0]), 1.001)
    )
    assert out.safe_stop and out.fallbacks == ("motion_missing->safe_stop",)
    _assert_pose(out.T_W_cmd, last)
    np.testing.assert_array_equal(out.residual_twist_F, 0.0)


def test_compiled_plan_packet_composes() -> None:
    """A stage packet as the compiler writes it (insert: task frame, residual on x y rx ry)."""
    from costream_compiler.compiler import compile_task
    from tests.conftest import EXAMPLES

    plan = compile_task(EXAMPLES / "drill_insertion" / "task.yaml")
    stage = next(s for s in plan.stages if s.kind == "insert")
    comp = Composer(stage)
    T_W_I = stage.anchor.to_se3()
    m = stage.motion
    T_I_end = SE3.from_pos_quat(m.pos[-1], m.quat_wxyz[-1])
    # a residual of 3 mm along task z (progress, not owned) and 3 mm along task x (owned)
    T_W_nom = T_W_I @ T_I_end
    C_W = SE3.from_translation(T_W_I.rotation @ [0.003, 0.0, 0.003])
    dT = T_W_nom.inverse() @ C_W @ T_W_nom
    # the compiled packet slews the residual in at the calibrated rate: after the first tick
    # only rate * dt of it is applied, after 0.2 s all of it
    rate_mps = stage.composition.residual_rate.translation_mps
    first = comp.compose(comp.duration_s, 0.0, Stamped(T_W_I, 0.0), Stamped(dT, 0.0))
    step = np.linalg.norm(first.T_W_cmd.translation - T_W_nom.translation)
    assert 0.0 < step <= rate_mps * 0.001 + 1e-12
    for k in range(1, 201):
        now = 0.001 * k
        out = comp.compose(comp.duration_s, now, Stamped(T_W_I, now), Stamped(dT, now))
    _assert_pose(out.T_W_nom, T_W_nom)
    np.testing.assert_allclose(
        out.T_W_cmd.translation - T_W_nom.translation,
        T_W_I.rotation @ [0.003, 0.0, 0.0],
        atol=1e-12,
    )
    _assert_pose(out.T_W_cmd, expected_cmd(stage, T_W_I, T_I_end, dT))


@pytest.mark.parametrize("frame", FRAMES)
def test_rotation_residual_turns_about_the_tcp(frame: str) -> None:
    """A pure rotation in F leaves the TCP where it is, however far I's origin is."""
    T_W_I = SE3.from_rpy_deg([0.5, 0.15, 0.05], [180, 0, 0])
    T_I_traj = SE3.from_rpy_deg([0.0, 0.0, -0.3], [0, 0, 0])  # TCP 0.3 m from I's origin
    stage = make_stage(anchor=T_W_I, samples=[T_I_traj], times_s=[0.0], frame=frame)
    T_W_nom = T_W_I @ T_I_traj
    T_W_F = _T_W_F(frame, T_W_I, T_W_nom, SE3.identity())
    C_F = _pose_of([0, 0, 0, 0.1, -0.05, 0.0])
    dT = T_W_nom.inverse() @ T_W_F @ C_F @ T_W_F.inverse() @ T_W_nom
    out = Composer(stage).compose(0.0, 0.0, Stamped(T_W_I, 0.0), Stamped(dT, 0.0))
    np.testing.assert_allclose(out.T_W_cmd.translation, T_W_nom.translation, atol=1e-12)
    R_W_F = T_W_F.rotation
    np.testing.assert_allclose(
        out.T_W_cmd.rotation @ T_W_nom.rotation.T,
        R_W_F @ Rotation.from_rotvec([0.1, -0.05, 0.0]).as_matrix() @ R_W_F.T,
        atol=1e-12,
    )


# ---- motion ownership: the nominal motion drives only the axes it owns ---------------------
def _moving_stage(owned: list[str], frame: str = "task", T_tool_tcp: SE3 | None = None) -> Stage:
    samples = [
        SE3.from_rpy_deg([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
        SE3.from_rpy_deg([0.01, 0.02, 0.03], [5.0, 0.0, 10.0]),
        SE3.from_rpy_deg([0.02, 0.04, 0.06], [10.0, 0.0, 20.0]),
    ]
    stage = make_stage(anchor=SE3.identity(), samples=samples, frame=frame, T_tool_tcp=T_tool_tcp)
    d = stage.model_dump(mode="json")
    d["composition"]["owned"]["motion"] = owned
    return to_stage(d)


def test_motion_owning_every_axis_is_the_compiled_motion() -> None:
    st = _moving_stage(["x", "y", "z", "rx", "ry", "rz"])
    pos, quat = owned_motion(st)
    np.testing.assert_array_equal(pos, np.asarray(st.motion.pos))
    np.testing.assert_array_equal(quat, np.asarray(st.motion.quat_wxyz))


def test_axes_the_motion_does_not_own_hold_the_start() -> None:
    """Without z and rz the TCP keeps its start height and yaw; x, y, roll move as planned."""
    st = _moving_stage(["x", "y", "rx", "ry"])
    pos, quat = owned_motion(st)
    np.testing.assert_allclose(pos[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(pos[:, :2], np.asarray(st.motion.pos)[:, :2], atol=1e-12)
    for q, q_in in zip(quat, st.motion.quat_wxyz, strict=True):
        w = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_rotvec()
        w_in = Rotation.from_quat([q_in[1], q_in[2], q_in[3], q_in[0]]).as_rotvec()
        assert abs(w[2]) < 1e-12  # yaw held
        assert w[0] == pytest.approx(w_in[0], abs=0.02)  # roll still moves (about 5-10 deg)
    # the composer runs on the projected motion
    comp = Composer(st)
    assert comp.nominal_I(2.0).translation[2] == pytest.approx(0.0, abs=1e-12)


def test_ownership_is_of_the_tool_in_the_composition_frame() -> None:
    """With a tool 0.1 m beyond the TCP, holding z holds the *tool's* z (the TCP may move)."""
    T_tool_tcp = SE3.from_translation([0.0, 0.0, -0.1])  # the tool tip 0.1 m along TCP z
    st = _moving_stage(["x", "y", "rx", "ry", "rz"], T_tool_tcp=T_tool_tcp)
    pos, quat = owned_motion(st)
    T_tcp_tool = T_tool_tcp.inverse()
    for p, q in zip(pos, quat, strict=True):
        tool = SE3.from_pos_quat(p, q) @ T_tcp_tool
        assert tool.translation[2] == pytest.approx(0.1, abs=1e-12)  # the tool's start z
    # in the world frame (anchor turned 90 deg about x: task z = world -y), holding world z
    st_w = _moving_stage(["x", "y", "rx", "ry", "rz"], frame="world")
    d = st_w.model_dump(mode="json")
    d["anchor"] = SE3.from_rpy_deg([0, 0, 0], [90.0, 0, 0]).as_dict(ndigits=15)
    st_w = to_stage(d)
    pos, _ = owned_motion(st_w)
    R = st_w.anchor.to_se3().rotation
    np.testing.assert_allclose((pos @ R.T)[:, 2], 0.0, atol=1e-12)  # world z fixed


def test_a_tool_correction_makes_the_estimated_tool_follow_the_planned_tool_motion() -> None:
    """A part held elsewhere than planned (``T_tcp_tool`` estimated at the grasp): after
    ``set_tool_correction`` the nominal TCP carries the *estimated* tool along exactly the
    path the planned tool had; the anchor and residual composition are unchanged."""
    rng = np.random.default_rng(7)
    T_W_I, motion = _random_pose(rng), [_random_pose(rng, 0.1) for _ in range(3)]
    T_tool_tcp = _random_pose(rng, 0.1)
    stage = make_stage(anchor=T_W_I, samples=motion, T_tool_tcp=T_tool_tcp)
    comp = Composer(stage)
    planned_tool = [T_W_I @ M @ T_tool_tcp.inverse() for M in motion]
    T_tcp_tool_est = T_tool_tcp.inverse() @ _small_pose(rng, 0.002, 0.03)
    comp.set_tool_correction(T_tool_tcp.inverse() @ T_tcp_tool_est.inverse(), T_tcp_tool_est)
    for k in range(3):
        out = comp.compose(float(k), 0.0, Stamped(T_W_I, 0.0), None)
        _assert_pose(out.T_W_nom @ T_tcp_tool_est, planned_tool[k])
