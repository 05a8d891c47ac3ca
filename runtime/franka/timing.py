"""The 1 kHz loop's own clock: periods, the runtime's work per cycle, and overruns.

The robot sends a state every millisecond of wall-clock time and expects each answer
within it; after 20 consecutive cycles without one it stops the arm
(``communication_constraints_violation``). libfranka's ``readOnce`` returns the newest
state, so the client cannot see the cycles it missed, except by its own clock: a gap of
``g`` ms between two states it received means about ``round(g) - 1`` cycles went
unanswered in a row. franka-sim counts lost packets by cycle instead (it waits for a late
answer), so only this count shows what a real arm would have judged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

CYCLE_S = 1e-3
#: a gap this much longer than a cycle counts as an overrun (cycles were missed)
OVERRUN_TOLERANCE_S = 0.5e-3
#: libfranka's limit of consecutive lost cycles, and the run at which we warn
REFLEX_MISSED_CYCLES = 20
WARN_MISSED_CYCLES = 10


class LoopTimer:
    """Wall-clock periods between states, work per cycle (state in -> command out),
    overruns and the longest run of missed cycles."""

    def __init__(self, capacity: int = 600_000) -> None:
        self._periods = np.zeros(capacity)
        self._n_periods = 0
        self._work = np.zeros(capacity)
        self._n_work = 0
        self._t_last_ns = 0
        self._t_state_ns = 0
        self.overruns = 0
        self.missed_total = 0
        self.missed_max_run = 0
        self.missed_max_run_at_s = 0.0

    def state_in(self, now_ns: int, t_robot_s: float, in_motion: bool) -> None:
        """A state arrived (``now_ns``: ``perf_counter_ns``)."""
        if self._t_last_ns and in_motion:
            p = (now_ns - self._t_last_ns) * 1e-9
            if self._n_periods < len(self._periods):
                self._periods[self._n_periods] = p
                self._n_periods += 1
            if p > CYCLE_S + OVERRUN_TOLERANCE_S:
                self.overruns += 1
                missed = round(p / CYCLE_S) - 1
                self.missed_total += missed
                if missed > self.missed_max_run:
                    self.missed_max_run, self.missed_max_run_at_s = missed, t_robot_s
        self._t_last_ns = now_ns if in_motion else 0  # (after a fault: no more periods)
        self._t_state_ns = now_ns

    def command_out(self, now_ns: int) -> None:
        if self._t_state_ns and self._n_work < len(self._work):
            self._work[self._n_work] = (now_ns - self._t_state_ns) * 1e-9
            self._n_work += 1

    def pause(self) -> None:
        """A deliberate gap (between two motions): not a period, not an overrun."""
        self._t_last_ns = 0

    @property
    def ticks(self) -> int:
        return self._n_periods

    def warning(self) -> str | None:
        if self.missed_max_run < WARN_MISSED_CYCLES:
            return None
        return (
            f"warning: the loop went {self.missed_max_run * CYCLE_S * 1e3:.0f} ms without "
            f"answering the robot at t = {self.missed_max_run_at_s:.3f} s "
            f"({self.missed_max_run} cycles in a row by the wall clock; a real arm stops at "
            f"{REFLEX_MISSED_CYCLES}: communication_constraints_violation): check the "
            "real-time setup (PREEMPT_RT, SCHED_FIFO, no other load)"
        )

    def stats(self) -> dict[str, Any]:
        p = self._periods[: self._n_periods] * 1e3
        out: dict[str, Any] = {
            "ticks": int(self._n_periods),
            "overruns": self.overruns,
            "missed_cycles_total": self.missed_total,
            "missed_cycles_max_run": self.missed_max_run,
        }
        if len(p):
            out.update(
                period_median_ms=round(float(np.median(p)), 4),
                period_p99_ms=round(float(np.percentile(p, 99)), 4),
                period_p999_ms=round(float(np.percentile(p, 99.9)), 4),
                period_max_ms=round(float(p.max()), 4),
                late_ticks=int((p > 1.5).sum()),
            )
        w = self._work[: self._n_work] * 1e3
        if len(w):
            out.update(
                work_median_ms=round(float(np.median(w)), 4),
                work_p99_ms=round(float(np.percentile(w, 99)), 4),
                work_p999_ms=round(float(np.percentile(w, 99.9)), 4),
                work_over_1ms=int((w > 1.0).sum()),
            )
        return out
