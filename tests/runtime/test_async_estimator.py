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


def _run(latency_s: float, until_s: float = 0.3):
    """Tick at 1 kHz; returns the consumed estimates ``(t_visible, est)`` and the
    composer's fallbacks on every tick after the first estimate."""
    world = SlidingFace()
    est = AsyncTactileResidual(TactileResidual(world), latency_s=latency_s)
    comp = Composer(make_stage(anchor=SE3.identity(), samples=[SE3.identity()] * 2))
    anchor = Stamped(SE3.identity(), 0.0)
    assert est.set_reference(0.0)
    seen, fallbacks, residual = [], [], None
    try:
        for k in range(round(until_s * 1000) + 1):
            now = k * 1e-3
            world.t_s = now  # the world moves on whatever the estimator is doing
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
