"""The supervisor: evaluates a stage's guards each tick and decides what happens next.

Decisions: ``continue``; ``advance`` (every success predicate holds); ``recover`` (a
failure guard fired and a recovery rule with budget left handles it: ``back_off_retry``
or ``reground``); ``safe_stop`` (a failure with no rule, an exhausted budget, or a
``safe_stop`` rule). Every decision other than ``continue`` is an :class:`Event` carrying
the time, the stage, the guard and the value that fired it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from costream_plan.model import RecoveryRule, Stage
from costream_runtime.guards import FAILURE, SUCCESS, GuardState, Observation


@dataclass(frozen=True)
class Event:
    t_s: float
    stage: str
    kind: str  # "stage_start" | "success" | "failure" | "recovery" | "safe_stop" | ...
    guard: str
    value: float
    detail: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "t_s": round(self.t_s, 6),
            "stage": self.stage,
            "kind": self.kind,
            "guard": self.guard,
            "value": round(float(self.value), 6),
            "detail": self.detail,
        }


@dataclass(frozen=True)
class Decision:
    action: str  # "continue" | "advance" | "recover" | "safe_stop"
    rule: RecoveryRule | None = None
    events: tuple[Event, ...] = ()


CONTINUE = Decision("continue")


class Supervisor:
    """Guards and recovery of one stage (a new one per stage)."""

    def __init__(self, stage: Stage) -> None:
        self.name = stage.name
        self.success = stage.guards.success
        self.failure = stage.guards.failure
        self.rules: dict[str, RecoveryRule] = {r.on: r for r in stage.recovery}
        self.retries_used: dict[str, int] = {}
        self.state = GuardState()
        self.last_values: dict[str, float] = {}
        #: guards held off while a recovery is under way (set by the executor): a condition
        #: that persists through the back-off, such as a slip, must not spend the whole
        #: retry budget on consecutive ticks
        self.suppressed: set[str] = set()
        # (name, guard function, thresholds), resolved once per stage for the 1 kHz loop
        self._failure_fns = [(g.type, FAILURE[g.type], g) for g in self.failure]
        self._success_fns = [(g.type, SUCCESS[g.type], g) for g in self.success]

    def restart(self, t_stage_s: float) -> None:
        """After a recovery: forget progress memory so no_progress measures afresh."""
        self.state = GuardState(t_best_s=t_stage_s)

    def evaluate(self, obs: Observation, now_s: float) -> Decision:
        values, state = self.last_values, self.state
        for name, fn, g in self._failure_fns:
            if name in self.suppressed:
                continue
            fired, value = fn(obs, g, state)
            values[name] = value
            if fired:
                return self._on_failure(name, value, now_s)
        ok = True
        for name, fn, g in self._success_fns:
            fired, value = fn(obs, g, state)
            values[name] = value
            ok = ok and fired
        if ok:
            ev = Event(
                now_s,
                self.name,
                "success",
                "+".join(g.type for g in self.success),
                values[self.success[-1].type],
            )
            return Decision("advance", events=(ev,))
        return CONTINUE

    def fallback_stop(self, stream: str, now_s: float) -> Decision:
        """The composer's fallback for a missing ``stream`` is a safe stop."""
        why = f"{stream} stream stale or missing; its fallback is safe_stop"
        ev = Event(now_s, self.name, "safe_stop", f"{stream}_fallback", 0.0, why)
        return Decision("safe_stop", None, (ev,))

    def envelope_stop(self, limit: str, ratio: float, now_s: float) -> Decision:
        """A limit of the runtime's safety envelope was exceeded (``ratio`` > 1 of it)."""
        why = f"beyond the runtime safety envelope ({ratio:.2f}x its {limit} limit)"
        ev = Event(now_s, self.name, "safe_stop", limit, ratio, why)
        return Decision("safe_stop", None, (ev,))

    def robot_error(self, error: str, now_s: float, force: bool = False) -> Decision:
        """The robot reported an error (libfranka's reflexes and violations). A force reflex
        (``force``) is this stage's ``excess_force`` failure, with its rule; any other error
        stops safely."""
        if force:
            note = Event(now_s, self.name, "robot_error", "", 0.0, error)
            d = self._on_failure("excess_force", 0.0, now_s)
            return Decision(d.action, d.rule, (note, *d.events))
        ev = Event(now_s, self.name, "safe_stop", "robot_error", 0.0, error)
        return Decision("safe_stop", None, (ev,))

    def _on_failure(self, guard: str, value: float, now_s: float) -> Decision:
        fail = Event(now_s, self.name, "failure", guard, value)
        rule = self.rules.get(guard)
        if rule is None or rule.action == "safe_stop":
            why = "no recovery rule" if rule is None else "rule says safe_stop"
            return Decision(
                "safe_stop", rule, (fail, Event(now_s, self.name, "safe_stop", guard, value, why))
            )
        used = self.retries_used.get(guard, 0)
        if used >= rule.max_retries:
            return Decision(
                "safe_stop",
                rule,
                (
                    fail,
                    Event(
                        now_s,
                        self.name,
                        "safe_stop",
                        guard,
                        value,
                        f"recovery budget exhausted ({used} retries)",
                    ),
                ),
            )
        self.retries_used[guard] = used + 1
        return Decision(
            "recover",
            rule,
            (
                fail,
                Event(
                    now_s,
                    self.name,
                    "recovery",
                    guard,
                    value,
                    f"{rule.action} (attempt {used + 1}/{rule.max_retries})",
                ),
            ),
        )
