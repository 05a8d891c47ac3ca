"""The tactile estimator beside the 1 kHz loop: its own process (or thread), a stated latency.

Frames are captured on the control tick at 25 Hz (the world state a frame shows is read
at that instant: the held object's pose in the pad and the grip force); rendering and
NormalFlow run on a worker. An estimate made from the frame captured at ``t`` becomes
visible to the tick at ``t + latency_s`` and carries the stamp ``t``, so the composer's
staleness rule (``staleness_s.residual``: ``now - stamp`` too large → the stage's
residual fallback) measures the age of what the sensor saw, latency included.

Why a modelled latency and not the wall clock: in simulation the world runs faster or
slower than real time, so "whenever the worker finishes" would make the run depend on
the machine's load. Tying visibility to simulated time keeps a seed's log identical on
every machine; the tick waits for the worker only when it has not finished by then
(counted in ``late``, its wall time in ``wait_s``). On hardware the same structure runs
with the wall clock. The default latency, 60 ms, is one 25 Hz frame interval (exposure
and USB transfer of a GelSight Mini frame) plus ~20 ms of rendering/tracking.

The worker is a **process** by default. A thread shares the interpreter lock with the
loop: the physics step releases it every tick and the frame's ~150 numpy operations each
release and re-take it, so the two threads hand the lock back and forth thousands of
times per frame (measured on the drill, ``benchmarks/bench_control_tick.py``: frames of
9-12 ms on a thread against 3.5-6 ms in a process, and the threaded run hardly faster
than the inline one). The process owns
the processing state (the renderer's noise generator, the tracker, its warm start)
between two synchronisation points, :meth:`AsyncTactileResidual.set_reference` and
:meth:`~AsyncTactileResidual.take_grasp_offset`, where it hands that state back; so a
seed gives the same estimates with either worker, and the same as the thread would.

A worker process that dies, or does not answer for ``STALL_TIMEOUT_S`` of wall time, is a
broken stream: no further estimate arrives, the residual goes stale and the stage's
fallback takes over (``broken`` says why); an exception inside the processing of a frame
is re-raised on the loop, as with a thread.
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import signal
import sys
import time
import traceback
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from costream_plan.se3 import SE3
from costream_runtime.reactive import SlipEstimate, TactileResidual

__all__ = ["DEFAULT_LATENCY_S", "WORKERS", "AsyncTactileResidual"]

DEFAULT_LATENCY_S = 0.060
WORKERS = ("process", "thread")
_JOIN_TIMEOUT_S = 5.0
#: wall time the loop waits for one frame before it declares the worker hung (a frame
#: takes milliseconds; only a broken worker gets near this)
STALL_TIMEOUT_S = 10.0


def _serve(conn: Any) -> None:
    """The worker process: processes frames with its copy of the estimator.

    Messages in: ``("load", residual)``, ``("frame", state, t_s)``, ``("dump",)``,
    ``("stop",)``. Out: ``("est", estimate, compute_s)`` per frame, ``("state",
    residual)`` per dump, ``("error", text)`` when processing raised.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the loop's: it stops us
    residual: TactileResidual | None = None
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the loop is gone
            return
        kind = msg[0]
        if kind == "stop":
            return
        try:
            if kind == "load":
                residual = msg[1]
            elif kind == "frame":
                assert residual is not None, "a frame before the reference was loaded"
                t0 = time.perf_counter()
                est = residual.process(msg[1], msg[2])
                conn.send(("est", est, time.perf_counter() - t0))
            elif kind == "dump":
                conn.send(("state", residual))
        except BaseException:  # reported to the loop, which re-raises it
            conn.send(("error", traceback.format_exc()))


def _start_method() -> str:
    """fork where it is safe: the child starts in ~10 ms with the modules imported (it
    only runs numpy on its own objects, never the simulator or a renderer). Python 3.12
    deprecates forking a process with threads (numpy's BLAS has one), so there the
    forkserver (or spawn) starts it: the first frame waits for its imports (~1 s)."""
    methods = multiprocessing.get_all_start_methods()
    if sys.version_info < (3, 12) and "fork" in methods:
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


class _ProcessWorker:
    """A persistent worker process fed through a pipe."""

    def __init__(self) -> None:
        self._conn: Any = None
        self._proc: Any = None

    def start(self) -> None:
        if self._proc is not None:
            return
        ctx = multiprocessing.get_context(_start_method())
        if ctx.get_start_method() == "forkserver":
            ctx.set_forkserver_preload([__name__])
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_serve, args=(child,), name="tactile", daemon=True)
        self._proc.start()
        child.close()

    def send(self, msg: tuple) -> None:
        self._conn.send(msg)

    def recv(self) -> tuple:
        return self._conn.recv()

    def ready(self, timeout_s: float = 0.0) -> bool:
        return self._conn.poll(timeout_s)

    def kill(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join(_JOIN_TIMEOUT_S)

    def exit_reason(self) -> str:
        code = None if self._proc is None else self._proc.exitcode
        return f"the tactile worker process ended (exit code {code})"

    def stop(self) -> None:
        if self._proc is None:
            return
        with contextlib.suppress(OSError, ValueError):  # already gone
            self._conn.send(("stop",))
        self._proc.join(_JOIN_TIMEOUT_S)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(_JOIN_TIMEOUT_S)
        self._conn.close()
        self._proc = None


class AsyncTactileResidual:
    """:class:`TactileResidual` on a worker, with results visible after a latency.

    It has the executor's interface of the inline estimator: :meth:`due` is called every
    tick (it captures the frames that are due and says whether an estimate has become
    visible), :meth:`update` hands the oldest visible one over (stamped with its capture
    time), :meth:`set_reference` takes a new reference (synchronously, once per grasp).

    Args:
        inner: the estimator whose :meth:`TactileResidual.process` runs on the worker.
        latency_s: capture-to-visibility delay, in simulated seconds (>= 0).
        worker: ``"process"`` (default; see the module docstring) or ``"thread"``.
    """

    def __init__(
        self, inner: TactileResidual, latency_s: float = DEFAULT_LATENCY_S, worker: str = "process"
    ) -> None:
        if not latency_s >= 0.0:
            raise ValueError(f"latency_s must be >= 0, got {latency_s!r}")
        if worker not in WORKERS:
            raise ValueError(f"worker must be one of {', '.join(WORKERS)}, got {worker!r}")
        self.inner = inner
        self.latency_s = float(latency_s)
        self.period_s = inner.period_s
        self.next_t_s = 0.0
        self.late = 0  # estimates the tick had to wait for (worker slower than latency)
        self.wait_s = 0.0  # wall time spent waiting for them
        self.compute_s: list[float] = []  # wall time of each frame on the worker
        #: why the stream stopped ("" while it runs): the worker process ended or hung
        self.broken = ""
        #: (visible at, thread future or None for the process) of the frames in flight
        self._pending: deque[tuple[float, Future[SlipEstimate] | None]] = deque()
        # The worker starts with the estimator (as a sensor's would), not at the first
        # grasp: forking a process mid-run costs ~10 ms of the loop.
        self._pool: ThreadPoolExecutor | None = None
        self._proc: _ProcessWorker | None = None
        if worker == "thread":
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tactile")
        else:
            self._proc = _ProcessWorker()
            self._proc.start()
        self._loaded = False  # the process holds the current processing state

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
        if self.inner.T_tcp_s is None or self.broken:
            return False
        while t_s + 1e-9 >= self.next_t_s:
            state = self.inner.source.capture()
            self._submit(state, t_s)
            self.next_t_s += self.period_s
        return bool(self._pending) and t_s + 1e-9 >= self._pending[0][0]

    def update(self, t_s: float) -> SlipEstimate:
        """The oldest visible estimate (waits for the worker if it is not done yet).

        If the worker process has ended, the last estimate is returned again (its stamp
        ages, so the staleness rule hands the stage to its fallback) and ``broken`` says
        why; no further frame is captured.
        """
        _, job = self._pending.popleft()
        if job is not None:
            if not job.done():
                self._count_wait(job.result)
            est = job.result()
        else:
            reply = self._reply(count_wait=True)
            if reply is None:  # the stream broke: no new estimate
                return self.inner.last
            est = reply
        self.inner.last = est
        return est

    def close(self) -> None:
        """Finish the frames in flight and stop the worker."""
        self._drain()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._proc is not None:
            self._proc.stop()
            self._proc = None

    # ---- the workers ---------------------------------------------------------------
    def _submit(self, state: tuple[SE3, float], t_s: float) -> None:
        visible = t_s + self.latency_s
        if self._pool is not None:
            self._pending.append((visible, self._pool.submit(self._process, state, t_s)))
            return
        if self._proc is None:
            raise RuntimeError("the tactile estimator was closed")
        try:
            if not self._loaded:  # hand the processing state over (once per reference)
                self._proc.send(("load", self.inner))
                self._loaded = True
            self._proc.send(("frame", state, t_s))
        except (OSError, ValueError):
            self._break()
            return
        self._pending.append((visible, None))

    def _process(self, state: tuple[SE3, float], t_s: float) -> SlipEstimate:
        t0 = time.perf_counter()
        est = self.inner.process(state, t_s)
        self.compute_s.append(time.perf_counter() - t0)
        return est

    def _count_wait(self, wait) -> Any:
        self.late += 1
        w0 = time.perf_counter()
        out = wait()
        self.wait_s += time.perf_counter() - w0
        return out

    def _reply(self, count_wait: bool) -> SlipEstimate | None:
        """The process's next frame result (None once the stream has broken); a wait for
        it is counted in ``late`` / ``wait_s`` when ``count_wait``."""
        reply = self._receive(count_wait)
        if reply is None:
            return None
        if reply[0] == "error":
            raise RuntimeError(f"the tactile worker failed on a frame:\n{reply[1]}")
        _, est, compute_s = reply
        self.compute_s.append(compute_s)
        return est

    def _receive(self, count_wait: bool = False) -> tuple | None:
        """The process's next message, or None (the stream broken) if it has ended or
        does not answer within ``STALL_TIMEOUT_S``."""
        assert self._proc is not None
        try:
            if not self._proc.ready():
                wait = functools.partial(self._proc.ready, STALL_TIMEOUT_S)
                if not (self._count_wait(wait) if count_wait else wait()):
                    self._proc.kill()  # hung: a stale stream, handled as a dead one
                    self._break(f"the tactile worker did not answer in {STALL_TIMEOUT_S:g} s")
                    return None
            return self._proc.recv()
        except (EOFError, OSError):
            self._break()
            return None

    def _break(self, why: str = "") -> None:
        if not why:
            why = self._proc.exit_reason() if self._proc is not None else "no worker"
        self.broken = why
        self._pending.clear()

    def _drain(self) -> None:
        """Finish the frames in flight (their results, errors included, are dropped) and,
        from a process, take its processing state back."""
        while self._pending:
            _, job = self._pending.popleft()
            if job is not None:
                job.exception()  # waits; a dropped frame's error is dropped with it
                continue
            try:
                if self._reply(count_wait=False) is None:
                    break
            except RuntimeError:  # a dropped frame's error (the next ones still come)
                pass
        if self._proc is not None and self._loaded and not self.broken:
            self._loaded = False
            try:
                self._proc.send(("dump",))
            except (OSError, ValueError):
                self._break()
                return
            reply = self._receive()
            if reply is None:
                return
            if reply[0] == "error":
                raise RuntimeError(f"the tactile worker failed:\n{reply[1]}")
            self.inner.adopt_processing_state(reply[1])
