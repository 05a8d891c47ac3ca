"""The tactile estimator beside the 1 kHz loop: its own thread, a stated latency.

Frames are captured on the control tick at 25 Hz (the world state a frame shows is read
at that instant: the held object's pose in the pad and the grip force); rendering and
NormalFlow run on a worker thread. An estimate made from the frame captured at ``t``
becomes visible to the tick at ``t + latency_s`` and carries the stamp ``t``, so the
composer's staleness rule (``staleness_s.residual``: ``now - stamp`` too large → the
stage's residual fallback) measures the age of what the sensor saw, latency included.

Why a modelled latency and not the wall clock: in simulation the world runs faster or
slower than real time, so "whenever the thread finishes" would make the run depend on
the machine's load. Tying visibility to simulated time keeps a seed's log identical on
every machine; the tick waits for the worker only when it has not finished by then
(counted in ``late``, its wall time in ``wait_s``). On hardware the same structure runs
with the wall clock. The default latency, 60 ms, is one 25 Hz frame interval (exposure
and USB transfer of a GelSight Mini frame) plus ~20 ms of rendering/tracking measured
here on one core (``benchmarks/bench_tactile_render.py``, ``bench_normalflow.py``).
"""

from __future__ import annotations

import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor

from costream_plan.se3 import SE3
from costream_runtime.reactive import SlipEstimate, TactileResidual

__all__ = ["DEFAULT_LATENCY_S", "AsyncTactileResidual"]

DEFAULT_LATENCY_S = 0.060


class AsyncTactileResidual:
    """:class:`TactileResidual` on a worker thread, with results visible after a latency.

    It has the executor's interface of the inline estimator: :meth:`due` is called every
    tick (it captures the frames that are due and says whether an estimate has become
    visible), :meth:`update` hands the oldest visible one over (stamped with its capture
    time), :meth:`set_reference` takes a new reference (synchronously, once per grasp).

    Args:
        inner: the estimator whose :meth:`TactileResidual.process` runs on the worker.
        latency_s: capture-to-visibility delay, in simulated seconds (>= 0).
    """

    def __init__(self, inner: TactileResidual, latency_s: float = DEFAULT_LATENCY_S) -> None:
        if not latency_s >= 0.0:
            raise ValueError(f"latency_s must be >= 0, got {latency_s!r}")
        self.inner = inner
        self.latency_s = float(latency_s)
        self.period_s = inner.period_s
        self.next_t_s = 0.0
        self.late = 0  # estimates the tick had to wait for (worker slower than latency)
        self.wait_s = 0.0  # wall time spent waiting for them
        self.compute_s: list[float] = []  # wall time of each frame on the worker
        self._pending: deque[tuple[float, Future[SlipEstimate]]] = deque()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tactile")

    # The executor reads these as it does on the inline estimator.
    @property
    def T_tcp_s(self) -> SE3 | None:
        return self.inner.T_tcp_s

    @property
    def last(self) -> SlipEstimate | None:
        return self.inner.last

    @property
    def unavailable(self) -> str:
        return self.inner.unavailable

    @property
    def grasp_note(self) -> str:
        return self.inner.grasp_note

    def set_reference(self, t_s: float, T_tcp_obj_nominal: SE3 | None = None) -> bool:
        """Drop the frames in flight (they track the old reference) and take a new one."""
        self._drain()
        ok = self.inner.set_reference(t_s, T_tcp_obj_nominal)
        self.next_t_s = t_s + self.period_s
        return ok

    def take_grasp_offset(self) -> SE3 | None:
        """See :meth:`TactileResidual.take_grasp_offset` (no frame is in flight: the
        reference was just taken)."""
        self._drain()
        return self.inner.take_grasp_offset()

    def due(self, t_s: float) -> bool:
        """Capture the frames due by ``t_s``; True when an estimate is visible at ``t_s``."""
        if self.inner.T_tcp_s is None:
            return False
        while t_s + 1e-9 >= self.next_t_s:
            state = self.inner.source.capture()
            job = self._pool.submit(self._process, state, t_s)
            self._pending.append((t_s + self.latency_s, job))
            self.next_t_s += self.period_s
        return bool(self._pending) and t_s + 1e-9 >= self._pending[0][0]

    def update(self, t_s: float) -> SlipEstimate:
        """The oldest visible estimate (waits for the worker if it is not done yet)."""
        _, job = self._pending.popleft()
        if not job.done():
            self.late += 1
            w0 = time.perf_counter()
            job.result()
            self.wait_s += time.perf_counter() - w0
        est = job.result()
        self.inner.last = est
        return est

    def close(self) -> None:
        """Finish the frames in flight and stop the worker thread."""
        self._drain()
        self._pool.shutdown(wait=True)

    def _process(self, state: tuple[SE3, float], t_s: float) -> SlipEstimate:
        t0 = time.perf_counter()
        est = self.inner.process(state, t_s)
        self.compute_s.append(time.perf_counter() - t0)
        return est

    def _drain(self) -> None:
        while self._pending:
            self._pending.popleft()[1].result()
