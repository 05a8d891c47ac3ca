"""``costream eval``'s progress display: done/total, rate, ETA and successes so far.

One status line on stderr, redrawn in place on a terminal (once a second, and at each
finished trial, with the trial's own line printed above it)::

    [7/30] 23% · 2.4 trials/min · elapsed 2m55s · ETA 9m35s · successes: drill_insertion full 3/4

When stderr is not a terminal (CI logs, a pipe) nothing is redrawn: each finished trial
is one plain line, ``[7/30] drill_insertion full seed 3: success``. ``costream eval
--quiet`` shows neither; ``--json`` keeps stdout to the JSON table (this display is on
stderr, and in a non-terminal ``--json`` run it is silent, as before).

:class:`EvalProgress` takes its clock, stream and terminal width as arguments, so a test
drives it with a fake clock and a ``StringIO`` (``live=True``) and reads what a terminal
would have shown.
"""

from __future__ import annotations

import re
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterable
from typing import IO, Any

from costream_compiler.evaluation.runner import Trial, record_key

_CLEAR = "\r\x1b[2K"  # carriage return, erase the line


def fmt_duration(seconds: float) -> str:
    """``45s``, ``9m35s``, ``1h02m``."""
    s = max(0, round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


class EvalProgress:
    """Counts of a sweep and their display.

    Args:
        work: every trial of the sweep (its keys give the totals per task and condition).
        done: records already on disk (``--resume``): counted as done, not in the rate.
        stream: where to write (stderr).
        live: redraw a status line in place; None: when ``stream`` is a terminal.
        log: print a line per finished trial (above the status line when live).
        clock: seconds, monotonic.
        width: terminal columns for the status line; None: ask the terminal.
        refresh_s: redraw period while live (elapsed time and ETA tick); None: only at
            each finished trial.
    """

    def __init__(
        self,
        work: Iterable[Trial],
        done: Iterable[dict[str, Any]] = (),
        *,
        stream: IO[str] | None = None,
        live: bool | None = None,
        log: bool = True,
        clock: Callable[[], float] = time.monotonic,
        width: int | None = None,
        refresh_s: float | None = 1.0,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.live = is_terminal(self.stream) if live is None else live
        self.log = log
        self.clock = clock
        self.width = width
        self.refresh_s = refresh_s
        self.total_by: dict[tuple[str, str], int] = {}
        for t in work:
            cell = (t.key[0], t.key[1])
            self.total_by[cell] = self.total_by.get(cell, 0) + 1
        self.total = sum(self.total_by.values())
        self.done_by: dict[tuple[str, str], int] = dict.fromkeys(self.total_by, 0)
        self.ok_by: dict[tuple[str, str], int] = dict.fromkeys(self.total_by, 0)
        self.done = 0
        self.new = 0  # finished in this run (the rate's numerator)
        for rec in done:
            self._count(rec)
        self.new = 0
        self.t0 = clock()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- counting ------------------------------------------------------------------------

    def _count(self, rec: dict[str, Any]) -> None:
        task, cond = record_key(rec)[:2]
        if (task, cond) not in self.total_by:
            return
        self.done_by[(task, cond)] += 1
        self.ok_by[(task, cond)] += bool(rec.get("success"))
        self.done += 1
        self.new += 1

    def rate_per_min(self, now: float | None = None) -> float | None:
        elapsed = (self.clock() if now is None else now) - self.t0
        return 60.0 * self.new / elapsed if self.new and elapsed > 0 else None

    def eta_s(self, now: float | None = None) -> float | None:
        rate = self.rate_per_min(now)
        return 60.0 * (self.total - self.done) / rate if rate else None

    def successes(self) -> str:
        """``drill_insertion full 3/4, ablate-reactive 0/3; press_button full 2/2``
        (successes / finished trials, per task and condition)."""
        tasks: dict[str, list[str]] = {}
        for (task, cond), n in self.done_by.items():
            tasks.setdefault(task, []).append(f"{cond} {self.ok_by[(task, cond)]}/{n}")
        return "; ".join(f"{t} {', '.join(cells)}" for t, cells in tasks.items())

    def status(self, now: float | None = None) -> str:
        now = self.clock() if now is None else now
        pct = 100 * self.done // self.total if self.total else 100
        rate, eta = self.rate_per_min(now), self.eta_s(now)
        parts = [
            f"[{self.done}/{self.total}] {pct}%",
            f"{rate:.1f} trials/min" if rate else "-- trials/min",
            f"elapsed {fmt_duration(now - self.t0)}",
            f"ETA {fmt_duration(eta)}" if eta is not None else "ETA --",
            f"successes: {self.successes()}",
        ]
        return " · ".join(parts)

    # --- display -------------------------------------------------------------------------

    def __enter__(self) -> EvalProgress:
        if self.live:
            self._draw()
            if self.refresh_s:
                self._thread = threading.Thread(target=self._tick, daemon=True)
                self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.live:
            with self._lock:
                self.stream.write(_CLEAR + self._fit(self.status()) + "\n")  # the last state stays
                self.stream.flush()

    def result(self, rec: dict[str, Any]) -> None:
        """Count one finished trial and show it."""
        with self._lock:
            self._count(rec)
            if self.log:
                verdict = "success" if rec.get("success") else failure_text(rec)
                line = f"[{self.done}/{self.total}] {rec['task']} {rec['condition']} seed "
                self.stream.write(
                    (_CLEAR if self.live else "") + line + f"{rec['seed']}: {verdict}\n"
                )
        self._draw()

    def _draw(self) -> None:
        if not self.live:
            self.stream.flush()
            return
        with self._lock:
            self.stream.write(_CLEAR + self._fit(self.status()))
            self.stream.flush()

    def _fit(self, text: str) -> str:
        """``text`` cut to the terminal's width (a wrapped line could not be redrawn)."""
        width = self.width or shutil.get_terminal_size((100, 24)).columns
        return text if len(text) < width else text[: max(1, width - 2)] + "…"

    def _tick(self) -> None:
        assert self.refresh_s is not None
        while not self._stop.wait(self.refresh_s):
            self._draw()


def failure_text(rec: dict[str, Any]) -> str:
    """``failed at retreat: excess_force guard 10.03 N`` of a trial record: the stage and
    the reason (a guard's value or the world judge's first reason), not the stage only."""
    stage, why = rec.get("failed_stage"), rec.get("failure_reason")
    if why and stage and str(why).startswith(f"{stage}: "):
        why = str(why)[len(stage) + 2 :]
    if why:
        m = re.match(r"^(safe_stop|failure): (\w+) = (\S+)$", str(why))
        if m:
            unit = {"excess_force": " N", "excess_torque": " Nm", "no_progress": " s"}.get(
                m.group(2), ""
            )
            why = f"{m.group(2)} guard {m.group(3)}{unit}" + (
                " (safe stop)" if m.group(1) == "safe_stop" else ""
            )
    at = f" at {stage}" if stage else ""
    return f"failed{at}: {why}" if why else f"failed{at}"


def is_terminal(stream: IO[str]) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
