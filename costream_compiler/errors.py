"""The one exception hierarchy of CoStream.

Every user-facing error derives from :class:`CostreamError`. Errors about input files
carry a :class:`SourceLocation` (file, line, column, YAML path) so the CLI can print
``task.yaml:12:7: stages[2].guards.profile: unknown guard profile 'rigid'; valid: ...``
and exit with code 2.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from costream_plan.errors import (  # noqa: F401  (re-exported: the one root)
    EXIT_FAILED,
    EXIT_INVALID_INPUT,
    EXIT_OK,
    CostreamError,
    PlanError,
)


@dataclass(frozen=True)
class SourceLocation:
    """Where in an input file something is. Lines and columns are 1-based."""

    file: str
    line: int | None = None
    column: int | None = None
    yaml_path: str = ""

    def __str__(self) -> str:
        s = self.file
        if self.line is not None:
            s += f":{self.line}"
            if self.column is not None:
                s += f":{self.column}"
        return s


def format_yaml_path(parts: Iterable[str | int]) -> str:
    """``["stages", 2, "guards", "profile"]`` -> ``stages[2].guards.profile``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


@dataclass
class Diagnostic:
    """One problem found in an input: what, where, and what would have been valid."""

    message: str
    location: SourceLocation | None = None
    expected: str | None = None
    choices: Sequence[str] = field(default_factory=tuple)
    code: str = "invalid-input"

    def render(self) -> str:
        where = f"{self.location}: " if self.location else ""
        path = f"{self.location.yaml_path}: " if self.location and self.location.yaml_path else ""
        s = f"{where}{path}{self.message}"
        if self.expected:
            s += f" (expected {self.expected})"
        if self.choices:
            s += "; valid choices: " + ", ".join(self.choices)
        return s

    def as_json(self) -> dict[str, object]:
        loc = self.location
        return {
            "code": self.code,
            "message": self.message,
            "file": loc.file if loc else None,
            "line": loc.line if loc else None,
            "column": loc.column if loc else None,
            "path": loc.yaml_path if loc else None,
            "expected": self.expected,
            "choices": list(self.choices),
        }


class InputError(CostreamError):
    """Invalid user input (task, scene, profile or plan file). Exit code 2."""

    exit_code = EXIT_INVALID_INPUT

    def __init__(self, diagnostics: Diagnostic | Sequence[Diagnostic]) -> None:
        self.diagnostics: list[Diagnostic] = (
            [diagnostics] if isinstance(diagnostics, Diagnostic) else list(diagnostics)
        )
        super().__init__("\n".join(d.render() for d in self.diagnostics))


PlanVerificationError = PlanError  # the name earlier releases used
