"""Issue #30, defect 3: libfranka's command low-pass filter, ported
(:mod:`costream_runtime.franka.lowpass`), against libfranka's own ``lowpassFilter`` and
``cartesianLowpassFilter`` compiled from its sources, on commands recorded from a
franka-sim run (``data/lowpass_reference.npz``, made by ``make_lowpass_reference.py``);
and the backend's limiter applies it before ``limitRate``, as ``Robot::control`` does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from costream_runtime.franka.lowpass import (
    DEFAULT_CUTOFF_FREQUENCY,
    cartesian_lowpass_filter,
    lowpass_filter,
)

REF = np.load(Path(__file__).with_name("data") / "lowpass_reference.npz")


def test_the_cartesian_filter_matches_libfranka_on_recorded_poses():
    out = np.array(
        [
            cartesian_lowpass_filter(1e-3, y, yl, fc)
            for y, yl, fc in zip(REF["pose_y"], REF["pose_y_last"], REF["pose_fc"], strict=True)
        ]
    )
    assert np.abs(out - REF["pose_out"]).max() < 1e-12
    moved = np.abs(REF["pose_y"] - REF["pose_y_last"]).max(axis=(1, 2))
    assert (moved > 1e-4).sum() > 50  # the recording holds real steps, not only still poses


def test_the_scalar_filter_matches_libfranka_on_recorded_torques():
    out = np.array(
        [
            lowpass_filter(1e-3, y, yl, fc)
            for y, yl, fc in zip(REF["tau_y"], REF["tau_y_last"], REF["tau_fc"], strict=True)
        ]
    )
    assert np.abs(out - REF["tau_out"]).max() < 1e-12


def test_bad_filter_input_is_refused_as_libfranka_does():
    with pytest.raises(ValueError, match="cutoff_frequency"):
        lowpass_filter(1e-3, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="infinite or NaN"):
        cartesian_lowpass_filter(1e-3, np.full((4, 4), np.nan), np.eye(4), 100.0)


def test_the_pose_limiter_filters_each_request_as_libfranka_does():
    """The limiter tracks libfranka's filtered request: cartesianLowpassFilter at 100 Hz
    of each requested pose against the previous filtered one (the first passes as it is,
    as libfranka's first command)."""
    from costream_runtime.franka.limits import CartesianRateLimiter, _rodrigues

    lim = CartesianRateLimiter(np.eye(4), cutoff_frequency=DEFAULT_CUTOFF_FREQUENCY)
    rng = np.random.default_rng(1)
    for k in range(300):
        T = np.eye(4)
        T[:3, 3] = [0.05 * np.sin(k / 50.0), 0.0, 0.02 * k / 300.0]
        w = np.array([0.0, 0.0, 0.2 * np.sin(k / 40.0)]) + rng.normal(size=3) * 1e-4
        T[:3, :3] = _rodrigues(w)
        prev = None if lim.filtered is None else lim.filtered.copy()
        lim(T)
        ref = T if prev is None else cartesian_lowpass_filter(1e-3, T, prev, 100.0)
        assert np.abs(lim.filtered - ref).max() < 1e-12
    off = CartesianRateLimiter(np.eye(4))  # kMaxCutoffFrequency: no filter
    assert off.filter_gain == 1.0 and off.filtered is None


def test_the_torque_limiter_filters_against_the_robots_last_torque():
    from costream_runtime.franka.limits import TorqueRateLimiter
    from costream_runtime.franka.lowpass import gain

    lim = TorqueRateLimiter([87.0] * 7, cutoff_frequency=DEFAULT_CUTOFF_FREQUENCY)
    out = lim(np.full(7, 0.5), last=np.zeros(7))
    assert out == pytest.approx([gain(1e-3, 100.0) * 0.5] * 7)


def test_the_limiters_twist_form_is_libfrankas_cartesian_filter():
    """The limiter scales the step's twist by the gain; libfranka filters the pose. The
    two agree (the step from the last command T to a desired pose T_des)."""
    from costream_runtime.franka.limits import _rodrigues
    from costream_runtime.franka.lowpass import gain

    rng = np.random.default_rng(3)
    g = gain(1e-3, 100.0)
    for _ in range(50):
        T = np.eye(4)
        T[:3, :3] = _rodrigues(rng.normal(size=3))
        T[:3, 3] = rng.normal(size=3)
        v, w = rng.normal(size=3) * 1e-3, rng.normal(size=3) * 1e-2
        T_des = np.eye(4)
        T_des[:3, 3] = T[:3, 3] + v
        T_des[:3, :3] = _rodrigues(w) @ T[:3, :3]
        ours = np.eye(4)
        ours[:3, 3] = T[:3, 3] + g * v
        ours[:3, :3] = _rodrigues(g * w) @ T[:3, :3]
        assert np.abs(ours - cartesian_lowpass_filter(1e-3, T_des, T, 100.0)).max() < 1e-12
