"""The one exception hierarchy of CoStream.

Every user-facing error derives from :class:`CostreamError`. Errors about input files
carry a :class:`SourceLocation` (file, line, column, YAML path) so the CLI can print
``task.yaml:12:7: stages[2].guards.profile: unknown guard profile 'rigid'; valid: ...``
and exit with code 2, followed (as ruff does) by the offending source line with a caret
under the value and a "did you mean" for a near miss among the valid choices::

    error: task.yaml:41:27: stages[4].execution.controller_profile: invalid value ...
       |
    41 |       controller_profile: compliant_insertoin
       |                           ^^^^^^^^^^^^^^^^^^^
       = help: did you mean 'compliant_insertion'?
"""

from __future__ import annotations

import difflib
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
    """Where in an input file something is. Lines and columns are 1-based.

    ``end_column`` (exclusive) spans the value on its line, for the caret; ``source_line``
    is the text of line ``line`` when the file's text is known (for the snippet).
    """

    file: str
    line: int | None = None
    column: int | None = None
    yaml_path: str = ""
    end_column: int | None = field(default=None, compare=False)
    source_line: str | None = field(default=None, compare=False, repr=False)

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


def suggest(given: object, choices: Iterable[str]) -> str | None:
    """The valid choice a misspelt ``given`` probably meant, or None: the same but for case,
    else the closest by difflib's ratio (>= 0.6), else the one choice that contains it."""
    if not isinstance(given, str) or not given:
        return None
    pool = [str(c) for c in choices]
    if given in pool:
        return None
    folded = {c.lower(): c for c in pool}
    if given.lower() in folded:  # `Compliant_Insertion`
        return folded[given.lower()]
    best = difflib.get_close_matches(given, pool, n=1, cutoff=0.6)
    if best:
        return best[0]
    part = [c for c in pool if len(given) >= 3 and given.lower() in c.lower()]
    return part[0] if len(part) == 1 else None  # `rigid` -> `rigid_insertion`


#: Source lines longer than this many characters are shown as a window around the caret.
SNIPPET_WIDTH = 120


def source_snippet(loc: SourceLocation | None, help_text: str | None = None) -> str:
    """The ruff-style lines under a message: the source line, a caret under the value, and
    ``= help: ...``. Empty when neither the line's text nor a help text is known."""
    out: list[str] = []
    gutter = ""
    if loc is not None and loc.line is not None and loc.source_line is not None:
        gutter = " " * len(str(loc.line))
        text = loc.source_line.rstrip("\r\n").replace("\t", " ")  # a tab is one column
        col = max(1, loc.column or 1)
        end = min(loc.end_column or 0, len(text) + 1)
        if len(text) > SNIPPET_WIDTH:  # a window around the caret, not a megabyte line
            start = max(0, min(col - 1 - SNIPPET_WIDTH // 3, len(text) - SNIPPET_WIDTH))
            lead = "…" if start else ""
            tail = "…" if start + SNIPPET_WIDTH < len(text) else ""
            col, end = col - start + len(lead), min(end - start, SNIPPET_WIDTH + 1) + len(lead)
            text = lead + text[start : start + SNIPPET_WIDTH] + tail
        carets = "^" * max(1, end - col)
        out += [f"{gutter} |", f"{loc.line} | {text}", f"{gutter} | {' ' * (col - 1)}{carets}"]
    if help_text:
        out.append(f"{gutter} = help: {help_text}")
    return "\n".join(out)


@dataclass
class Diagnostic:
    """One problem found in an input: what, where, and what would have been valid.

    ``given`` is the offending value as written (a misspelt ID or key): when one of
    ``choices`` is close to it, :attr:`suggestion` names it ("did you mean").
    """

    message: str
    location: SourceLocation | None = None
    expected: str | None = None
    choices: Sequence[str] = field(default_factory=tuple)
    code: str = "invalid-input"
    given: str | None = None
    #: a suggestion worked out with more than the spelling (an affordance of the kind a
    #: name means); None: the closest of ``choices`` to ``given``
    suggested: str | None = None

    @property
    def suggestion(self) -> str | None:
        return self.suggested or suggest(self.given, self.choices)

    def render_full(self) -> str:
        """:meth:`render` plus the source line, the caret and the suggestion."""
        hint = f"did you mean '{self.suggestion}'?" if self.suggestion else None
        snippet = source_snippet(self.location, hint)
        return self.render() + ("\n" + snippet if snippet else "")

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
            "suggestion": self.suggestion,
        }


class InputError(CostreamError):
    """Invalid user input (task, scene, profile or plan file). Exit code 2."""

    exit_code = EXIT_INVALID_INPUT

    def __init__(self, diagnostics: Diagnostic | Sequence[Diagnostic]) -> None:
        self.diagnostics: list[Diagnostic] = (
            [diagnostics] if isinstance(diagnostics, Diagnostic) else list(diagnostics)
        )
        super().__init__("\n".join(d.render() for d in self.diagnostics))

    def render_full(self) -> str:
        """Every diagnostic with its source line, caret and suggestion (the CLI's text)."""
        return "\n".join(d.render_full() for d in self.diagnostics)


PlanVerificationError = PlanError  # the name earlier releases used
