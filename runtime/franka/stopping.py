"""Stopping a robot run from outside: Ctrl-C (SIGINT), SIGTERM, SIGHUP.

All three are handled alike: the first raises :class:`RunInterrupted` (a
``KeyboardInterrupt``, naming the signal) in the main thread, between two ticks or inside
a blocking libfranka call once it returns (within the 1 ms cycle). The run then brakes the
motion (the backend's ``stop``), ends its helper processes and writes the logs of what
ran, with the cause. Signals that arrive while it stops are noted and otherwise ignored,
so that a second Ctrl-C cannot cut the braking short.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class RunInterrupted(KeyboardInterrupt):
    def __init__(self, cause: str) -> None:
        super().__init__(cause)
        self.cause = cause


class StopSignals:
    """What arrived: ``cause`` (the first signal's name) and ``later`` (any after it)."""

    def __init__(self) -> None:
        self.cause: str | None = None
        self.later: list[str] = []
        #: the run is stopping already (braking, writing its logs): note, do not raise
        self.stopping = False

    def handler(self, signum: int, _frame: Any) -> None:
        name = signal.Signals(signum).name
        if self.cause is None:
            self.cause = name
            if not self.stopping:
                raise RunInterrupted(name)
            return
        self.later.append(name)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopSignals]:
    """Within the block, SIGINT / SIGTERM / SIGHUP raise :class:`RunInterrupted` once;
    the previous handlers are restored after. Outside the main thread (where Python
    cannot install handlers) only Ctrl-C's default ``KeyboardInterrupt`` applies."""
    got = StopSignals()
    if threading.current_thread() is not threading.main_thread():
        yield got
        return
    old = {s: signal.signal(s, got.handler) for s in STOP_SIGNALS}
    try:
        yield got
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def safe_echo(echo: Callable[[str], None]) -> Callable[[str], None]:
    """``echo`` that survives a terminal gone away (SIGHUP: writes fail with EIO/EPIPE)."""

    def say(msg: str) -> None:
        with contextlib.suppress(OSError, ValueError):
            echo(msg)

    return say


def interrupted_stage(ex: Any, t_now_s: float, cause: str) -> Any:
    """The stage that was running when the run was interrupted, as a result
    (``outcome = "interrupted"``), and an ``interrupted`` event naming the cause; None when
    no stage had started."""
    from costream_runtime.executor import StageResult
    from costream_runtime.supervisor import Event

    done = {s.name for s in ex.result.stages}
    starts = [e for e in ex.result.events if e.kind == "stage_start"]
    if not starts or (starts[-1].stage in done and len(done) == len(starts)):
        return None
    st = starts[-1]
    ex.result.events.append(Event(t_now_s, st.stage, "interrupted", "", 0.0, cause))
    return StageResult(st.stage, "interrupted", st.t_s, t_now_s, 0, 0.0)
