"""The asynchronous tactile estimator: latency and staleness as the tick sees them.

A scripted world (a knurled face sliding over the gel at 5 mm/s) is rendered by the real
simulated GelSight and tracked by the real NormalFlow on the estimator's worker thread;
the tick loop below runs at 1 kHz in simulated time, as the executor's does, and feeds
the residual to the real composer.
"""

from __future__ import annotations

import numpy as np
import pytest

from costream_plan.se3 import SE3
from costream_runtime.async_estimator import AsyncTactileResidual
from costream_runtime.composer import Composer, Stamped
from costream_runtime.reactive import TactileResidual
from costream_runtime.tactile.gelsight_sim import BoxShape, Knurl, render
from tests.runtime.test_composer import make_stage

SPEED_MPS = 0.005
T0 = SE3.from_translation([0.0, 0.0, 0.01])


class SlidingFace:
    """A tactile source over a scripted world: the face slides along the pad's x."""

    def __init__(self) -> None:
        self.shape = BoxShape((0.012, 0.009, 0.02), Knurl())
        self.t_s = 0.0
        self.rng = np.random.default_rng(0)

    def capture(self):
        return SE3.from_translation([SPEED_MPS * self.t_s, 0.0, 0.0]) @ T0, 60.0

    def draw(self, state, t_s):
        T, force = state
        return render(self.shape, T, grip_force_n=force, noise_std=0.01, rng=self.rng, t_s=t_s)

    def frame(self, t_s):
        return self.draw(self.capture(), t_s)

    def T_tcp_sensor(self) -> SE3:
        return SE3.identity()


def _run(latency_s: float, until_s: float = 0.3, worker: str = "process", on_tick=None):
    """Tick at 1 kHz; returns the consumed estimates ``(t_visible, est)`` and the
    composer's fallbacks on every tick after the first estimate. ``on_tick(est, now)``
    runs first on every tick."""
    world = SlidingFace()
    est = AsyncTactileResidual(TactileResidual(world), latency_s=latency_s, worker=worker)
    comp = Composer(make_stage(anchor=SE3.identity(), samples=[SE3.identity()] * 2))
    anchor = Stamped(SE3.identity(), 0.0)
    assert est.set_reference(0.0)
    seen, fallbacks, residual = [], [], None
    try:
        for k in range(round(until_s * 1000) + 1):
            now = k * 1e-3
            world.t_s = now  # the world moves on whatever the estimator is doing
            if on_tick is not None:
                on_tick(est, now)
            if est.due(now):
                e = est.update(now)
                seen.append((now, e))
                residual = Stamped(e.residual_tcp if e.ok else None, e.t_s)
            if residual is not None:
                fallbacks.append(comp.compose(0.0, now, anchor, residual).fallbacks)
    finally:
        est.close()
    return seen, fallbacks


def test_an_estimate_becomes_visible_at_capture_time_plus_latency():
    seen, _ = _run(latency_s=0.06)
    visible = np.array([t for t, _ in seen])
    captured = np.array([e.t_s for _, e in seen])
    np.testing.assert_allclose(captured, 0.04 * np.arange(1, len(seen) + 1), atol=1e-9)
    np.testing.assert_allclose(visible - captured, 0.06, atol=1.5e-3)
    assert len(seen) == 6  # frames captured by 0.24 s are visible by 0.3 s
    for t_vis, e in seen:
        assert e.ok, e
        slid_m = e.D.translation[0]
        # The estimate shows the world at capture, not at the tick that consumes it.
        assert slid_m == pytest.approx(SPEED_MPS * e.t_s, abs=0.02e-3)
        assert abs(slid_m - SPEED_MPS * t_vis) > 0.25e-3


def test_the_tick_applies_a_fresh_residual_and_drops_a_stale_one():
    # 60 ms latency + one 40 ms frame interval < the 0.2 s residual staleness: never stale.
    _, fresh = _run(latency_s=0.06)
    assert fresh and not any("residual_stale" in f for fb in fresh for f in fb)
    # A 250 ms latency makes every estimate older than 0.2 s when it arrives: the
    # composer applies the stage's residual fallback (zero) on every tick.
    seen, late = _run(latency_s=0.25, until_s=0.45)
    assert seen and all(e.ok for _, e in seen)
    assert late and all(fb == ("residual_stale->zero",) for fb in late)


def test_latency_must_be_non_negative():
    with pytest.raises(ValueError, match="latency_s"):
        AsyncTactileResidual(TactileResidual(SlidingFace()), latency_s=-0.01)


def test_the_process_and_the_thread_worker_give_the_same_estimates_across_references():
    """The process owns the noise generator and the warm start between references and
    hands them back: a second reference continues the same random stream either way."""
    runs = {}
    for worker in ("process", "thread"):
        world = SlidingFace()
        est = AsyncTactileResidual(TactileResidual(world), worker=worker)
        out = []
        try:
            for ref_t in (0.0, 0.2):  # two grasps, the second after frames in flight
                world.t_s = ref_t
                assert est.set_reference(ref_t)
                for k in range(round(ref_t * 1000), round(ref_t * 1000) + 200):
                    world.t_s = now = k * 1e-3
                    if est.due(now):
                        e = est.update(now)
                        out.append((now, e.t_s, e.D.matrix(), e.ok))
        finally:
            est.close()
        runs[worker] = out
    assert len(runs["process"]) == len(runs["thread"]) >= 6
    for (tp, sp, Dp, okp), (tt, st, Dt, okt) in zip(runs["process"], runs["thread"], strict=True):
        assert (tp, sp, okp) == (tt, st, okt)
        np.testing.assert_array_equal(Dp, Dt)  # bit for bit: the same noise, the same fit


def test_a_dead_worker_process_is_a_broken_stream_and_the_stage_falls_back():
    def kill_at_100ms(est, now):
        if abs(now - 0.1) < 1e-9:
            est._proc._proc.kill()
            est._proc._proc.join()

    seen, fallbacks = _run(latency_s=0.06, until_s=0.5, on_tick=kill_at_100ms)
    # Estimates captured before the kill may still arrive; none captured after it.
    assert all(e.t_s <= 0.1 + 1e-9 for _, e in seen)
    # The last residual ages past the 0.2 s staleness: the fallback (zero) takes over.
    assert fallbacks[-1] == ("residual_stale->zero",)


def test_a_dead_worker_names_itself_and_captures_no_more_frames():
    world = SlidingFace()
    est = AsyncTactileResidual(TactileResidual(world))
    try:
        assert est.set_reference(0.0)
        assert not est.due(0.04) and est.broken == ""  # captured, not yet visible
        est._proc._proc.kill()
        est._proc._proc.join()
        last = est.last
        # The next capture (0.08 s) finds the pipe closed: the stream is broken, the
        # frame in flight is dropped, nothing becomes visible any more.
        assert not est.due(0.1)
        assert "tactile worker process ended" in est.broken and "exit code -9" in est.broken
        assert not est.due(0.2) and not est.due(1.0)
        assert est.last is last
    finally:
        est.close()


class _Exploding(SlidingFace):
    def draw(self, state, t_s):
        if t_s > 0.0:
            raise ZeroDivisionError("a bug in the renderer")
        return super().draw(state, t_s)


def test_an_error_on_the_worker_is_raised_on_the_loop():
    est = AsyncTactileResidual(TactileResidual(_Exploding()))
    try:
        assert est.set_reference(0.0)
        est.due(0.04)
        assert est.due(0.1)
        with pytest.raises(RuntimeError, match="ZeroDivisionError: a bug in the renderer"):
            est.update(0.1)
    finally:
        est.close()


def test_the_worker_must_be_a_process_or_a_thread():
    with pytest.raises(ValueError, match="process, thread"):
        AsyncTactileResidual(TactileResidual(SlidingFace()), worker="gpu")


@pytest.mark.parametrize("method", ["forkserver", "spawn"])
def test_a_worker_started_without_fork_gives_the_same_estimates(monkeypatch, method):
    """Python >= 3.12 does not fork the worker (see ``_start_method``): the state handed
    to a freshly started interpreter gives the estimates a forked worker gives."""
    import multiprocessing

    from costream_runtime import async_estimator

    if method not in multiprocessing.get_all_start_methods():
        pytest.skip(f"no {method} start method here")
    forked, _ = _run(latency_s=0.06, until_s=0.2)
    monkeypatch.setattr(async_estimator, "_start_method", lambda: method)
    other, _ = _run(latency_s=0.06, until_s=0.2)
    assert len(other) == len(forked) >= 3
    for (tf, ef), (to, eo) in zip(forked, other, strict=True):
        assert (tf, ef.t_s, ef.ok) == (to, eo.t_s, eo.ok)
        np.testing.assert_array_equal(ef.D.matrix(), eo.D.matrix())


class _Hanging(SlidingFace):
    def draw(self, state, t_s):
        if t_s > 0.0:
            import time

            time.sleep(3.0)
        return super().draw(state, t_s)


def test_a_hung_worker_is_a_broken_stream(monkeypatch):
    from costream_runtime import async_estimator

    monkeypatch.setattr(async_estimator, "STALL_TIMEOUT_S", 0.3)
    est = AsyncTactileResidual(TactileResidual(_Hanging()))
    try:
        assert est.set_reference(0.0)
        last = est.last
        est.due(0.04)
        assert est.due(0.1)
        assert est.update(0.1) is last  # nothing new: the residual will go stale
        assert est.broken == "the tactile worker did not answer in 0.3 s"
        assert not est._proc._proc.is_alive()  # killed, not left running
        assert not est.due(0.2)
    finally:
        est.close()


def test_ctrl_c_is_the_loops_not_the_workers():
    import os
    import signal

    est = AsyncTactileResidual(TactileResidual(SlidingFace()))
    try:
        assert est.set_reference(0.0)
        est.due(0.04)
        assert est.due(0.1) and est.update(0.1).ok  # the worker is up and serving
        os.kill(est._proc._proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C reaches it
        assert est.due(0.16) and est.update(0.16).ok  # the frame captured at 0.1 s
        assert est.broken == "" and est._proc._proc.is_alive()
    finally:
        est.close()
